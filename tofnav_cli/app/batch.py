"""Many recordings through the chain: one execution layer on ``dask.distributed``.

``run_batch`` runs every task serially (one job, the reference), on an in-process ``LocalCluster``
(``jobs`` workers) or on a running cluster (``scheduler``); the last two share one code path. Inputs
and outputs are paths on a filesystem every worker sees; that is checked before any work. A task's
failure becomes its summary's ``error``; a worker that dies costs a retry elsewhere (dask reschedules
its task), and the atomic writers keep a half-written output from ever looking finished.
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import json
import logging
import os
import sys
import tempfile
import threading
import uuid
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tofnav_cli import __version__
from tofnav_cli.app.process import Window, Wrap, process_recording, run_output_paths
from tofnav_cli.chain.outputs import RunFiles
from tofnav_cli.chain.run_summary import RunSummary
from tofnav_cli.config import Config
from tofnav_cli.errors import InputError, TofnavError
from tofnav_cli.io.damage import strict as reading_strict
from tofnav_cli.io.damage import strict_reading
from tofnav_cli.io.output_guard import Output, output, remove_stale_temporaries, report_outputs
from tofnav_cli.io.reader import Event
from tofnav_cli.io.run_metadata import tofnav_metadata

Summary = dict[str, Any]
OnDone = Callable[[Summary], None]
IndexedDone = Callable[[int, Summary], None]  # a task's position in the batch and its summary

# how often a running task asks whether the batch was cancelled (a round trip to the scheduler)
CANCEL_POLL_S = 0.5


class BatchCancelled(Exception):
    """Raised inside a running task when the batch was cancelled: the writers discard their temporaries."""


@dataclass
class Task:
    """One input's run; picklable so that it can go to a worker."""

    path: Path
    output: Path
    kind: str
    report: Path | None
    csv_path: Path | None
    calib: Path | None
    config: Config
    max_frames: int | None
    topics: Any
    strict: bool = field(default_factory=reading_strict)
    written: RunFiles = RunFiles()
    # the command line the outputs' metadata records: a worker's own is that of the worker
    argv: list[str] = field(default_factory=lambda: sys.argv[1:])
    split_s: float | None = None  # ``--split``: run in windows of this many seconds (app/split.py)
    split_warmup_s: float = 10.0  # a window's stream starts this much before its first frame
    window: Window | None = None  # one window of a split run

    def outputs(self) -> list[Output]:
        """Every path the run writes (io/output_guard.py checks them before any work)."""
        mcap, csv_file, summary_csv, page = run_output_paths(self.output, self.csv_path, self.report)
        items = [output(mcap, "-o")]
        if csv_file is not None and summary_csv is not None:
            items += [output(csv_file, "--csv"), output(summary_csv, "--csv summary")]
        if self.report is not None and page is not None:
            items += report_outputs(self.report, page.name)
        return items

    def run_options(self) -> dict[str, Any]:
        """Every setting besides the input and the configuration that changes the outputs (``--resume``
        compares them)."""
        from tofnav_cli.io.writer import input_digest

        flags = getattr(self.topics, "flags", None)
        given = (
            {k: v for k, v in flags().items() if v is not None} if callable(flags) and self.kind != "capture" else {}
        )
        return {
            "kind": self.kind,
            "max_frames": self.max_frames,
            "calibration_digest": input_digest(self.calib) if self.calib is not None else None,
            "topics": given or None,  # the topic flags given; none given: found by type
            "split_s": self.split_s,
            "compression": self.written.compression,
            "inputs": self.written.inputs,
        }

    def run(self, wrap: Wrap | None = None) -> RunSummary:
        from tofnav_cli.io.calibration_files import load_calibration
        from tofnav_cli.io.camcube import is_capture
        from tofnav_cli.io.reader import open_recording

        if self.kind == "capture" and not is_capture(self.path):
            raise InputError(f"{self.path}: not a CamCube capture directory (expected capture.toml and frames/)")
        calibration = load_calibration(self.calib) if self.calib is not None else None
        topics = None if self.kind == "capture" else self.topics
        # a worker does not share the parent's policy: the task carries it
        with strict_reading(self.strict), _argv(self.argv), open_recording(self.path, topics) as recording:
            return process_recording(
                recording,
                self.output,
                self.config,
                report_dir=self.report,
                csv_path=self.csv_path,
                max_frames=self.max_frames,
                calibration=calibration,
                wrap=wrap,
                written=self.written,
                run_options=self.run_options(),
                window=self.window,
            )

    def __call__(self, wrap: Wrap | None = None) -> Summary:
        """The run's summary, or a summary holding its one-line ``error`` and exit code."""
        try:
            return self.run(wrap).to_json()
        except TofnavError as error:
            return self.failed(str(error), error.exit_code)
        except BatchCancelled:
            return self.failed("cancelled", 130)
        except OSError as error:
            from tofnav_cli.io.output_guard import describe_os_error

            return self.failed(describe_os_error(error), 1)

    def failed(self, message: str, code: int) -> Summary:
        named = message if str(self.path) in message else f"{self.path}: {message}"
        return {"input": str(self.path), "output": str(self.output), "error": named, "exit_code": code}


@contextlib.contextmanager
def _argv(args: list[str]) -> Iterator[None]:
    saved = sys.argv[1:]
    sys.argv[1:] = args
    try:
        yield
    finally:
        sys.argv[1:] = saved


def output_name(path: Path) -> str:
    """``DIR/<name>.mcap``: the input's name without its recording suffix."""
    return path.name.removesuffix(".bag").removesuffix(".mcap").removesuffix(".db3") or path.name


def batch_tasks(
    runs: list[tuple[Path, Path | None, Config, Any]],
    outdir: Path,
    kind: str,
    report: Path | None,
    max_frames: int | None,
) -> list[Task]:
    """One task per (input, calibration directory, configuration, topics), writing into ``outdir``."""
    names = [output_name(run[0]) for run in runs]
    if len(set(names)) != len(names):
        raise InputError("several inputs have the same name; the outputs DIR/<name>.mcap would collide")
    return [
        Task(path, outdir / f"{n}.mcap", kind, report, outdir / f"{n}.csv", calib, config, max_frames, topics)
        for (path, calib, config, topics), n in zip(runs, names, strict=True)
    ]


# --- the manifest ------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ManifestRow:
    """One recording of a manifest: paths resolved against the manifest's directory."""

    path: Path
    calib: Path | None
    config: Path | None
    overrides: dict[str, Any]
    topics: dict[str, str | None]


def _value(text: str) -> Any:
    import tomllib

    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text  # a bare word: a string


def read_manifest(manifest: Path, roles: tuple[str, ...]) -> list[ManifestRow]:
    """CSV with a header: ``path`` (required), ``calib``, ``config`` (a TOML file), ``set``
    (``section.key=value`` separated by spaces) and ``<role>_topic`` columns; empty cells are unset."""
    columns = {"path", "calib", "config", "set", *(f"{role}_topic" for role in roles)}
    try:
        text = manifest.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as error:
        raise InputError(f"{manifest}: cannot read the manifest ({error})") from None
    reader = csv.DictReader(text.splitlines())
    header = reader.fieldnames or []
    unknown = sorted(set(header) - columns)
    if "path" not in header or unknown:
        problem = f"unknown columns {', '.join(unknown)}" if unknown else "no 'path' column"
        raise InputError(f"{manifest}: {problem} (columns: {', '.join(sorted(columns))})")
    base = manifest.parent

    def resolved(cell: str | None) -> Path | None:
        return base / cell.strip() if cell and cell.strip() else None

    rows = []
    for line, row in enumerate(reader, start=2):
        path = resolved(row.get("path"))
        if path is None:
            raise InputError(f"{manifest}: line {line}: empty path")
        overrides = {}
        for item in (row.get("set") or "").split():
            key, sep, value = item.partition("=")
            if not sep or not key:
                raise InputError(f"{manifest}: line {line}: {item!r}: expected section.key=value")
            overrides[key] = _value(value)
        topics = {role: (row.get(f"{role}_topic") or "").strip() or None for role in roles}
        rows.append(ManifestRow(path, resolved(row.get("calib")), resolved(row.get("config")), overrides, topics))
    if not rows:
        raise InputError(f"{manifest}: no recordings")
    return rows


# --- resuming ----------------------------------------------------------------------------------------


def configuration_digest(config: dict[str, Any]) -> str:
    return "sha256:" + hashlib.sha256(json.dumps(config, sort_keys=True).encode()).hexdigest()


def up_to_date(task: Task) -> bool:
    """The output exists, and its ``tofnav`` record holds this input, this configuration, these run options
    (``--max-frames``, the calibration directory's digest, the topic flags) and this version."""
    from tofnav_cli.io.writer import input_digest

    _, _, _, page = run_output_paths(task.output, task.csv_path, task.report)
    wanted = [task.output, *(p for p in (task.csv_path, page) if p is not None)]
    if not all(path.is_file() for path in wanted):
        return False
    meta = tofnav_metadata(task.output)
    if meta is None or "configuration" not in meta or "run_options" not in meta:
        return False
    return (  # the input's digest last: it reads the whole input
        meta.get("tofnav_version") == __version__
        and configuration_digest(json.loads(meta["configuration"])) == configuration_digest(task.config.to_dict())
        and json.loads(meta["run_options"]) == json.loads(json.dumps(task.run_options()))
        and meta.get("input_digest") == input_digest(task.path)
    )


def skipped_summary(task: Task) -> Summary:
    """The summary of an up-to-date run, from its own summary CSV: the batch's table keeps its row."""
    _, _, summary_csv, _ = run_output_paths(task.output, task.csv_path, task.report)
    row: dict[str, str] = {}
    if summary_csv is not None and summary_csv.is_file():
        with summary_csv.open(newline="") as handle:
            row = next(csv.DictReader(handle), {})
    calibration = {key: row.pop(key, "") for key in ("intrinsics", "camera_transform")}
    skipped_stages = row.pop("skipped_stages", "").split()
    return {
        **row,
        "input": str(task.path),
        "output": str(task.output),
        "calibration": calibration,
        "skipped_stages": skipped_stages,
        "skipped": True,
    }


# --- running -----------------------------------------------------------------------------------------


def _cancel_checker(event_name: str) -> Wrap:
    """A wrap for a task's stream that raises ``BatchCancelled`` soon after the batch's event is set.

    The task asks the scheduler once, as it starts (a task queued before the cancel ends at once);
    then a thread of its own waits on the event at the scheduler, so that the run's own thread never
    waits for a round trip (one every half second held it 1.5 % of its time on a loaded machine)."""

    def wrap(items: Iterator[Event]) -> Iterator[Event]:
        event = _distributed().Event(event_name)
        if event.is_set():
            raise BatchCancelled
        cancelled, ended = threading.Event(), threading.Event()

        def watch() -> None:
            with contextlib.suppress(Exception):  # the worker closing ends the wait too
                while not ended.is_set():
                    if event.wait(timeout=CANCEL_POLL_S):
                        cancelled.set()
                        return

        threading.Thread(target=watch, name="tofnav-cancel-watch", daemon=True).start()
        try:
            for item in items:
                if cancelled.is_set():
                    raise BatchCancelled
                yield item
        finally:
            ended.set()

    return wrap


def _run_on_worker(task: Task, event_name: str) -> Summary:
    return task(_cancel_checker(event_name))


def _missing_inputs(paths: list[str]) -> list[str]:
    return [p for p in paths if not os.path.exists(p)]  # noqa: PTH110 (runs on the worker, on plain strings)


def check_visible(client: Any, tasks: list[Task]) -> None:
    """Every worker sees every input: the shared-filesystem requirement, checked before any work."""
    paths = [str(task.path.resolve()) for task in tasks]
    for worker, missing in sorted(client.run(_missing_inputs, paths).items()):
        if missing:
            raise InputError(f"{missing[0]}: not visible on worker {worker} (inputs must be on a shared filesystem)")


def _quiet_dask() -> None:
    # the cluster's own log lines (workers starting, closing, restarting) are not the command's output
    for name in ("distributed", "tornado", "asyncio"):
        logging.getLogger(name).setLevel(logging.CRITICAL)


def _distributed() -> Any:
    """dask.distributed, imported when a batch needs it (its calls are untyped)."""
    import distributed

    return distributed


def worker_threads(jobs: int, cores: int | None = None) -> dict[str, str]:
    """The compiled kernels' threads of each local worker: the machine's cores shared out, so that
    ``jobs`` workers do not each start a thread per core and take the cores from one another."""
    if any(name in os.environ for name in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS")):
        return {}  # the user's choice
    share = max(1, (cores or os.cpu_count() or 1) // jobs)
    return {"NUMBA_NUM_THREADS": str(share), "OMP_NUM_THREADS": str(share)}


# dask's own sampling, slowed down for the local cluster: by default each worker's profiler takes the
# GIL from the run 100 times a second, and the event loops' health checks and the system and memory
# monitors add the rest; idle, they cost a 2-worker cluster's processes about 135 ms of CPU per second,
# with these 23 (docs/benchmarks.md). They serve dask's dashboard, which a batch does not show.
QUIET_CLUSTER = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.admin.system-monitor.disk": False,
    "distributed.worker.memory.monitor-interval": "1s",
}


def _local_cluster(jobs: int, processes: bool, local_directory: str | None = None) -> Any:
    import dask

    distributed = _distributed()  # first: its defaults join dask's configuration as it is imported
    # the scheduler's workspace follows the configuration, the workers' the argument; a worker is
    # given its next run when it finishes one (not one ahead), so that the longest runs go first and
    # no run waits behind another on a busy worker while one is idle
    config: dict[str, Any] = {"distributed.scheduler.worker-saturation": 1.0, **QUIET_CLUSTER}
    if local_directory is not None:
        config["temporary-directory"] = local_directory
    with dask.config.set(config):
        # a worker process takes its own environment (an in-process worker has none of its own)
        own_env = {"env": worker_threads(jobs)} if processes else {}
        return distributed.LocalCluster(
            n_workers=jobs,
            threads_per_worker=1,
            processes=processes,
            **own_env,
            dashboard_address=":0",
            silence_logs=logging.CRITICAL,
            local_directory=local_directory,
        )


@contextlib.contextmanager
def local_client(jobs: int, processes: bool = True) -> Iterator[Any]:
    """A client of an in-process ``LocalCluster``: ``jobs`` single-threaded workers, each with its share of
    the cores for the compiled kernels (``worker_threads``), quiet."""
    _quiet_dask()
    # the workers' scratch space (dask's lock files and spill directories) in a directory of the
    # cluster's own, removed with it, also after Ctrl-C
    with (
        tempfile.TemporaryDirectory(prefix="tofnav-dask-") as scratch,
        _local_cluster(jobs, processes, local_directory=scratch) as cluster,
        _distributed().Client(cluster) as client,
    ):
        yield client


def run_batch(
    tasks: list[Task],
    jobs: int | None = None,
    scheduler: str | None = None,
    *,
    processes: bool = True,
    on_done: OnDone | None = None,
    serial_wrap: Callable[[Task], Wrap | None] | None = None,
) -> list[Summary]:
    """Every task's summary, in the order of ``tasks``; ``on_done`` is called as each one ends.

    A task with ``split_s`` runs as its windows (app/split.py), stitched when the last one ends.
    ``processes`` is for the in-process cluster only: False runs its workers as threads (same results).
    """
    from tofnav_cli.app.split import Stitcher, split_task

    if not tasks:
        return []
    splits = {i: split_task(t, t.split_s, t.split_warmup_s) for i, t in enumerate(tasks) if t.split_s is not None}
    stitcher = Stitcher(len(tasks), splits, on_done)
    flat = [window for i, task in enumerate(tasks) for window in (splits[i].windows if i in splits else [task])]
    workers = min(len(flat), jobs or os.cpu_count() or 1)
    try:
        if scheduler is None and workers <= 1:
            _run_serially(flat, stitcher.finished, serial_wrap)
        elif scheduler is not None:
            _quiet_dask()
            try:
                client = _distributed().Client(scheduler, timeout=10)
            except (OSError, TimeoutError) as error:
                raise InputError(f"--scheduler {scheduler}: cannot connect ({_one_line(error)})") from None
            with client:
                _run_on(client, flat, stitcher.finished)
        else:
            with local_client(workers, processes) as client:
                _run_on(client, flat, stitcher.finished)
    finally:
        stitcher.discard()
        # a worker killed during a run leaves its temporaries; its retry wrote the output elsewhere
        for task in tasks:
            for item in task.outputs():
                remove_stale_temporaries(Path(item.path))
    return stitcher.results()


def _run_serially(tasks: list[Task], on_done: IndexedDone, serial_wrap: Callable[[Task], Wrap | None] | None) -> None:
    for i, task in enumerate(tasks):
        on_done(i, task(serial_wrap(task) if serial_wrap is not None else None))


def _run_on(client: Any, tasks: list[Task], on_done: IndexedDone) -> None:
    dask = _distributed()
    check_visible(client, tasks)
    event_name = f"tofnav-batch-{uuid.uuid4().hex}"
    event = dask.Event(event_name, client=client)
    # the largest inputs first, submitted (a free worker starts the first one it is given) and queued
    sizes = [_input_bytes(task.path) for task in tasks]
    order = sorted(range(len(tasks)), key=lambda i: -sizes[i])
    futures = [
        client.submit(
            _run_on_worker, tasks[i], event_name, pure=False, key=f"tofnav-{i}-{uuid.uuid4().hex}", priority=sizes[i]
        )
        for i in order
    ]
    index = {future.key: i for i, future in zip(order, futures, strict=True)}
    try:
        for future in dask.as_completed(futures):
            i = index[future.key]
            if future.status == "finished":
                summary: Summary = future.result()
            else:
                summary = tasks[i].failed(f"failed on the cluster: {_one_line(future.exception())}", 1)
            on_done(i, summary)
    except BaseException:
        _cancel(client, event, futures)
        raise


def _input_bytes(path: Path) -> int:
    """The size of an input, a file or a directory: how long its run takes, roughly."""
    with contextlib.suppress(OSError):
        if path.is_dir():
            return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())
        return path.stat().st_size
    return 0


def _cancel(client: Any, event: Any, futures: list[Any], grace_s: float = 10.0) -> None:
    """Running tasks stop at their next check and discard their outputs; queued ones stop as they start."""
    dask = _distributed()
    event.set()
    # a task still running after the grace period ends with its worker
    with contextlib.suppress(Exception):
        dask.wait(futures, timeout=grace_s)
    client.cancel(futures)


def _one_line(error: BaseException | None) -> str:
    text = f"{type(error).__name__}: {error}" if error is not None else "unknown error"
    return text.splitlines()[0] if text else text

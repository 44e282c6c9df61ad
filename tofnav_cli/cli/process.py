"""``tofnav process bag|capture``: recordings through the filter and traversability chain.

One input: ``-o OUT.mcap``. Several inputs (or ``-o DIR/``): one ``DIR/<name>.mcap`` and per-frame
``DIR/<name>.csv`` per input, run by app/batch.py on an in-process Dask cluster (``--jobs``) or on a
running one (``--scheduler``), and ``DIR/summary.csv`` with one row per run.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from tofnav_cli.cli.common import (
    MaxFrames,
    echo,
    group,
    guarded,
    output_option,
    print_error,
    print_json,
    progress,
    recording_output,
)
from tofnav_cli.cli.flag_groups import Shared, with_options, with_shared
from tofnav_cli.cli.topic_options import ROLES, with_topics

if TYPE_CHECKING:
    from tofnav_cli.chain.outputs import RunFiles
    from tofnav_cli.io.reader import TopicSelection

Output = Annotated[str, output_option("OUT.mcap, or a directory (ending in '/') for several inputs.", "PATH")]
BagInputs = Annotated[
    list[Path], typer.Argument(metavar="PATH...", help="ROS 1 .bag, rosbag2 directory, .db3 or .mcap files.")
]
CaptureInputs = Annotated[list[Path], typer.Argument(metavar="DIR...", help="Raw CamCube capture directories.")]
ManifestFile = Annotated[
    Path,
    typer.Argument(
        metavar="FILE",
        help="CSV, one row per recording: path, optional calib, config, set (key=value ...), <role>_topic.",
    ),
]
OutputDir = Annotated[str, output_option("The output directory DIR/.", "DIR")]
CsvFile = Annotated[
    Path | None,
    typer.Option("--csv", metavar="FILE", help="Per-frame CSV (one input) or the batch summary CSV (several)."),
]
CalibDir = Annotated[
    Path | None,
    typer.Option("--calib", metavar="DIR", help="Calibration directory (intrinsics / extrinsics YAML)."),
]
Jobs = Annotated[
    int | None,
    typer.Option("--jobs", metavar="N", min=1, help="Workers of the in-process Dask cluster (default: one per core)."),
]
Scheduler = Annotated[
    str | None,
    typer.Option(
        "--scheduler",
        metavar="ADDRESS",
        help="Address of a running Dask scheduler (inputs on a filesystem all workers share).",
    ),
]


class CompressionChoice(StrEnum):
    lz4 = "lz4"
    zstd = "zstd"
    none = "none"


class InputsChoice(StrEnum):
    copy = "copy"
    none = "none"


Compression = Annotated[
    CompressionChoice, typer.Option("--compression", help="MCAP chunk compression (docs/formats.md).")
]
Inputs = Annotated[
    InputsChoice,
    typer.Option("--inputs", help="copy: the camera's input messages into the run; none: leave them out."),
]
Resume = Annotated[
    bool,
    typer.Option("--resume", help="Skip inputs whose output holds the same input, configuration and tofnav version."),
]
Split = Annotated[
    float | None,
    typer.Option(
        "--split",
        metavar="SECONDS",
        min=1.0,
        help="Run each recording in time windows of this many seconds on several workers (docs/batch.md).",
    ),
]


@dataclass(frozen=True)
class BatchFlags:
    """Where a batch runs, and whether it skips the inputs that are up to date."""

    jobs: int | None = None
    scheduler: str | None = None
    resume: bool = False


with_batch = with_options(
    "batch", {"jobs": (Jobs, None), "scheduler": (Scheduler, None), "resume": (Resume, False)}, BatchFlags
)


def _chain_command(kind: str, inputs_argument: Any, roles: tuple[str, ...], doc: str) -> Callable[..., None]:
    """``process bag`` and ``process capture``: the same flags over other inputs (captures have no topics)."""

    @with_topics(*roles)
    @with_batch
    @with_shared("report", "config", "json", "force", "strict")
    def command(
        inputs: list[Path],
        *,
        topics: TopicSelection,
        shared: Shared,
        output: Output,
        csv_path: CsvFile = None,
        calib: CalibDir = None,
        max_frames: MaxFrames = None,
        compression: Compression = CompressionChoice.lz4,
        inputs_copy: Inputs = InputsChoice.none,
        split: Split = None,
        batch: BatchFlags,
    ) -> None:
        selected = topics if roles else None
        written = run_files(compression, inputs_copy)
        run(inputs, output, kind, csv_path, calib, max_frames, batch, shared, selected, written, split)

    command.__annotations__["inputs"] = inputs_argument
    command.__doc__ = doc
    chain_command: Callable[..., None] = guarded(command)
    return chain_command


def register(app: typer.Typer) -> None:
    process = group("Run the filter and traversability chain over recordings.")
    app.add_typer(process, name="process")
    bag_doc = "Filter, classify, detect holes and build the costmap, frame by frame; write the MCAP."
    process.command("bag")(_chain_command("bag", BagInputs, ROLES, bag_doc))
    capture_doc = "The chain over raw CamCube captures (camera transform from the configuration's tf_chain)."
    process.command("capture")(_chain_command("capture", CaptureInputs, (), capture_doc))

    @process.command("manifest")
    @guarded
    @with_batch
    @with_shared("report", "json", "force", "strict")
    def manifest(
        manifest_file: ManifestFile,
        *,
        output: OutputDir,
        shared: Shared,
        max_frames: MaxFrames = None,
        compression: Compression = CompressionChoice.lz4,
        inputs_copy: Inputs = InputsChoice.none,
        batch: BatchFlags,
    ) -> None:
        """The chain over every recording of a manifest, each with its calibration, topics and configuration."""
        from tofnav_cli.app.batch import batch_tasks, read_manifest
        from tofnav_cli.cli.topic_options import selection
        from tofnav_cli.config import load_config
        from tofnav_cli.errors import InputError

        rows = read_manifest(manifest_file, ROLES)
        for row in rows:
            for path in (row.path, row.calib, row.config):
                if path is not None and not path.exists():
                    raise InputError(f"{manifest_file}: {path}: no such file or directory")
        runs = [(r.path, r.calib, load_config(r.config, r.overrides), selection(**r.topics)) for r in rows]
        for method in sorted({config.normals.method for _, _, config, _ in runs}):
            say_if_baseline(method)
        outdir = Path(output)
        tasks = batch_tasks(runs, outdir, "bag", shared.report, max_frames)
        for task in tasks:
            task.written = run_files(compression, inputs_copy)
        given = [manifest_file, *(p for r in rows for p in (r.path, r.calib, r.config) if p is not None)]
        check_batch_outputs(tasks, outdir, None, given, shared.force)
        run_many(tasks, outdir / "summary.csv", outdir / "index.html", batch, shared.json_out)


def run(
    inputs: list[Path],
    output: str,
    kind: str,
    csv_path: Path | None,
    calib: Path | None,
    max_frames: int | None,
    batch_flags: BatchFlags,
    shared: Shared,
    topics: TopicSelection | None,
    written: RunFiles,
    split: float | None = None,
) -> None:
    from tofnav_cli.app.batch import Task, batch_tasks
    from tofnav_cli.config import load_config
    from tofnav_cli.errors import InputError
    from tofnav_cli.io.output_guard import check_outputs

    config_file, report = shared.config, shared.report
    config = load_config(config_file)
    say_if_baseline(config.normals.method)
    for path in inputs:
        if not path.exists():
            raise InputError(f"{path}: no such file or directory")
        if kind == "bag":
            refuse_own_run(path, topics)
    output = recording_output(output, several=len(inputs) > 1)
    batch = output.endswith(("/", os.sep))
    given = [*inputs, *(p for p in (calib, config_file) if p is not None)]
    if not batch:
        task = Task(inputs[0], Path(output), kind, report, csv_path, calib, config, max_frames, topics, split_s=split)
        task.written = written
        check_outputs(task.outputs(), given, shared.force)
        summary = (
            task.run(lambda items: progress(items, f"process {task.path.name}")).to_json()
            if split is None
            else _split_run(task, batch_flags.jobs, batch_flags.scheduler)
        )
        if shared.json_out:
            print_json(summary)
        else:
            _print_summary(summary)
        return
    outdir = Path(output)
    tasks = batch_tasks([(p, calib, config, topics) for p in inputs], outdir, kind, report, max_frames)
    for batch_task in tasks:
        batch_task.written = written
        batch_task.split_s = split
    check_batch_outputs(tasks, outdir, csv_path, given, shared.force)
    run_many(tasks, csv_path or outdir / "summary.csv", outdir / "index.html", batch_flags, shared.json_out)


def say_if_baseline(normals_method: str) -> None:
    """The naive Open3D chain is a baseline: it finds (almost) no obstacles, which must not look like a result."""
    if normals_method == "open3d":
        echo(
            'tofnav: note: normals.method = "open3d" is the thesis chain called naively through Open3D, kept as a '
            "baseline; it finds almost no obstacles on this camera's mounting (docs/quality.md)",
            err=True,
        )


def refuse_own_run(path: Path, topics: TopicSelection | None) -> None:
    """A processed run given as input: said in one line, unless --cloud-topic names the frames to use."""
    from tofnav_cli.errors import InputError
    from tofnav_cli.io.tofnav_outputs import tofnav_output

    written = tofnav_output(path)
    if written is not None and written.kind == "run" and (topics is None or topics.cloud is None):
        raise InputError(
            f"{path}: {written.describe()}; process the input instead (a run written with --inputs copy holds "
            "its frames: give --cloud-topic to run the chain over them)"
        )


def run_files(compression: CompressionChoice, inputs: InputsChoice) -> RunFiles:
    """The run's files as --compression and --inputs ask."""
    from tofnav_cli.chain.outputs import RunFiles

    return RunFiles(compression.value, inputs.value)


def _split_run(task: Any, jobs: int | None, scheduler: str | None) -> dict[str, Any]:
    """One recording in windows on the cluster; its failure as the command's error."""
    from tofnav_cli.app.batch import run_batch
    from tofnav_cli.errors import InputError, WorkFailed

    summary = run_batch([task], jobs, scheduler)[0]
    if summary.get("error"):
        error = InputError if int(summary.get("exit_code", 1)) == 2 else WorkFailed
        raise error(str(summary["error"]))
    return summary


def check_batch_outputs(tasks: list[Any], outdir: Path, csv_path: Path | None, given: list[Path], force: bool) -> None:
    from tofnav_cli.io import output_guard
    from tofnav_cli.io.output_guard import check_outputs

    summary_csv = csv_path or outdir / "summary.csv"
    index = outdir / "index.html"
    planned = [
        output_guard.output(outdir, "-o", "into"),
        output_guard.output(summary_csv, "--csv"),
        output_guard.output(index, "-o index"),
    ]
    check_outputs(planned + [item for task in tasks for item in task.outputs()], given, force)


def run_many(tasks: list[Any], summary_csv: Path, index: Path, batch: BatchFlags, json_out: bool) -> None:
    """A batch through app/batch.py: the summary CSV, the index page, one line per run, the worst exit code."""
    from tofnav_cli.app.batch import run_batch, skipped_summary, up_to_date
    from tofnav_cli.errors import WorkFailed
    from tofnav_cli.io.run_tables import summary_row, write_summary_csv
    from tofnav_cli.io.writer import AtomicFile
    from tofnav_cli.report.batch_index import render_batch_index

    skipped = [task for task in tasks if batch.resume and up_to_date(task)]
    todo = [task for task in tasks if task not in skipped]
    with batch_progress(len(todo)) as on_done:
        summaries = run_batch(todo, batch.jobs, batch.scheduler, on_done=on_done)
    with AtomicFile(summary_csv) as handle:
        write_summary_csv(handle, [summary_row(s) for s in [*map(skipped_summary, skipped), *summaries]])
    skipped_inputs = [str(task.path) for task in skipped]
    with AtomicFile(index) as handle:
        handle.write(render_batch_index(summaries, index.parent, skipped_inputs))
    failed = [s for s in summaries if s.get("error")]
    batch_summary = {
        "runs": summaries,
        "summary_csv": str(summary_csv),
        "index": str(index),
        "failed": len(failed),
        "skipped": skipped_inputs,
    }
    if json_out:
        print_json(batch_summary)
    else:
        for s in summaries:
            if s.get("error"):
                print_error(s["error"])
            else:
                _print_summary(s)
        echo(f"{summary_csv}: {len(summaries)} runs, {len(failed)} failed, {len(skipped)} skipped (up to date)")
    if failed:
        code = max(int(s.get("exit_code", 1)) for s in failed)
        if code == 2:
            raise typer.Exit(2)
        raise WorkFailed(f"{len(failed)} of {len(summaries)} runs failed")


@contextmanager
def batch_progress(total: int) -> Iterator[Callable[[dict[str, Any]], None]]:
    """Recordings done and frames/s over the batch, on stderr when it is a terminal."""
    import sys
    import time

    if not sys.stderr.isatty():
        yield lambda summary: None
        return
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    started = time.monotonic()
    frames = 0
    with Progress(
        TextColumn("[bold]batch"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[rate]}"),
        TimeElapsedColumn(),
        console=Console(stderr=True),
        transient=True,
    ) as bar:
        task = bar.add_task("batch", total=total, rate="")

        def done(summary: dict[str, Any]) -> None:
            nonlocal frames
            frames += int(summary.get("frames") or 0)
            rate = frames / max(time.monotonic() - started, 1e-9)
            bar.update(task, advance=1, rate=f"{rate:.1f} frames/s")

        yield done


def _print_summary(summary: dict[str, Any]) -> None:
    """A run's JSON object as the lines a terminal shows."""
    calib = summary["calibration"]
    skipped = ", ".join(summary["skipped_stages"])
    echo(
        f"{summary['output']}: {summary['frames']} frames, {summary['frames_per_s']} frames/s, "
        f"{summary['obstacle_points']} obstacle points, {summary['hole_frames']} frames with holes, "
        f"{summary['lethal_cells_seen']} lethal cells ({summary['lethal_cells_from_holes']} of them from holes)"
    )
    echo(
        f"  intrinsics: {calib['intrinsics']}; camera transform: {calib['camera_transform']}; "
        f"odometry: {calib['odometry']}"
    )
    if skipped:
        echo(f"  skipped (unorganized frames): {skipped}")
    for label, key in (("csv", "csv"), ("summary csv", "summary_csv"), ("report", "report")):
        path = summary.get(key)
        if path is not None:
            echo(f"  {label}: {path}")

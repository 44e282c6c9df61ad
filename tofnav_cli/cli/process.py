"""``tofnav process bag|capture``: recordings through the filter and traversability chain.

One input: ``-o OUT.mcap``. Several inputs (or ``-o DIR/``): one ``DIR/<name>.mcap`` and per-frame
``DIR/<name>.csv`` per input, run in parallel by a local process pool (``--jobs``) or on a Dask cluster
(``--scheduler``, only when dask.distributed is installed), and ``DIR/summary.csv`` with one row per run.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any

import typer

from tofnav_cli.cli.common import (
    ConfigOption,
    ReportDir,
    echo,
    guarded,
    output_option,
    print_error,
    print_json,
    progress,
)
from tofnav_cli.cli.topic_options import (
    AmplitudeTopic,
    CameraInfoTopic,
    CloudTopic,
    DepthTopic,
    ForceFlag,
    IntensityTopic,
    JsonFlag,
    LaserTopic,
    OdomTopic,
    StrictFlag,
    selection_of,
)
from tofnav_cli.io.damage import strict as reading_strict
from tofnav_cli.io.damage import strict_reading

Output = Annotated[str, output_option("OUT.mcap, or a directory (ending in '/') for several inputs.")]
CsvFile = Annotated[
    Path | None, typer.Option("--csv", help="Per-frame CSV (one input) or the batch summary CSV (several).")
]
CalibDir = Annotated[
    Path | None, typer.Option("--calib", help="Calibration directory (intrinsics / extrinsics YAML).")
]
MaxFrames = Annotated[int | None, typer.Option("--max-frames", min=1, help="Stop after N frames.")]
Jobs = Annotated[int | None, typer.Option("--jobs", min=1, help="Parallel processes for several inputs.")]
Scheduler = Annotated[
    str | None, typer.Option("--scheduler", help="Dask scheduler address (needs dask.distributed installed).")
]


def register(app: typer.Typer) -> None:
    group = typer.Typer(help="Run the filter and traversability chain over recordings.", no_args_is_help=True)
    app.add_typer(group, name="process")

    @group.command("bag")
    @guarded
    def bag(
        inputs: Annotated[
            list[Path], typer.Argument(help="ROS 1 .bag, rosbag2 directory, .db3 or .mcap files.")
        ],
        *,
        output: Output,
        report: ReportDir = None,
        csv_path: CsvFile = None,
        calib: CalibDir = None,
        config: ConfigOption = None,
        max_frames: MaxFrames = None,
        jobs: Jobs = None,
        scheduler: Scheduler = None,
        json_out: JsonFlag = False,
        force: ForceFlag = False,
        strict: StrictFlag = False,
        cloud_topic: CloudTopic = None,
        depth_topic: DepthTopic = None,
        amplitude_topic: AmplitudeTopic = None,
        intensity_topic: IntensityTopic = None,
        camera_info_topic: CameraInfoTopic = None,
        laser_topic: LaserTopic = None,
        odom_topic: OdomTopic = None,
    ) -> None:
        """Filter, classify, detect holes and build the costmap, frame by frame; write the MCAP."""
        topics = selection_of(locals())
        run(
            inputs,
            output,
            "bag",
            report,
            csv_path,
            calib,
            config,
            max_frames,
            jobs,
            scheduler,
            json_out,
            topics,
            force,
        )

    @group.command("capture")
    @guarded
    def capture(
        inputs: Annotated[list[Path], typer.Argument(help="Raw CamCube capture directories.")],
        *,
        output: Output,
        report: ReportDir = None,
        csv_path: CsvFile = None,
        calib: CalibDir = None,
        config: ConfigOption = None,
        max_frames: MaxFrames = None,
        jobs: Jobs = None,
        scheduler: Scheduler = None,
        json_out: JsonFlag = False,
        force: ForceFlag = False,
        strict: StrictFlag = False,
    ) -> None:
        """The chain over raw CamCube captures (camera transform from the configuration's tf_chain)."""
        run(
            inputs,
            output,
            "capture",
            report,
            csv_path,
            calib,
            config,
            max_frames,
            jobs,
            scheduler,
            json_out,
            None,
            force,
        )


def run(
    inputs: list[Path],
    output: str,
    kind: str,
    report: Path | None,
    csv_path: Path | None,
    calib: Path | None,
    config_file: Path | None,
    max_frames: int | None,
    jobs: int | None,
    scheduler: str | None,
    json_out: bool,
    topics: Any,
    force: bool = False,
) -> None:
    from tofnav_cli.config import load_config
    from tofnav_cli.errors import InputError, WorkFailed
    from tofnav_cli.io import output_guard
    from tofnav_cli.io.output_guard import check_outputs

    if scheduler is not None:
        try:
            import dask.distributed  # noqa: F401
        except ImportError:
            raise InputError(
                f"--scheduler {scheduler}: dask.distributed is not installed; run locally with --jobs N"
            ) from None
    config = load_config(config_file)
    for path in inputs:
        if not path.exists():
            raise InputError(f"{path}: no such file or directory")
    batch = len(inputs) > 1 or output.endswith(("/", os.sep))
    given = [*inputs, *(p for p in (calib, config_file) if p is not None)]
    if not batch:
        task = Task(inputs[0], Path(output), kind, report, csv_path, calib, config, max_frames, topics)
        check_outputs(task.outputs(), given, force)
        summary = task.run(show_progress=True)
        if json_out:
            print_json(summary)
        else:
            _print_summary(summary)
        return
    outdir = Path(output)
    names = [p.name.removesuffix(".bag").removesuffix(".mcap").removesuffix(".db3") or p.name for p in inputs]
    if len(set(names)) != len(names):
        raise InputError("several inputs have the same name; the outputs DIR/<name>.mcap would collide")
    tasks = [
        Task(p, outdir / f"{n}.mcap", kind, report, outdir / f"{n}.csv", calib, config, max_frames, topics)
        for p, n in zip(inputs, names, strict=True)
    ]
    summary_csv = csv_path or outdir / "summary.csv"
    planned = [output_guard.output(outdir, "-o", "into"), output_guard.output(summary_csv, "--csv")]
    check_outputs(planned + [item for task in tasks for item in task.outputs()], given, force)
    summaries = _run_batch(tasks, jobs, scheduler)
    from tofnav_cli.io.run_tables import write_summary_csv
    from tofnav_cli.io.writer import AtomicFile

    with AtomicFile(summary_csv) as handle:
        write_summary_csv(handle, summaries)
    failed = [s for s in summaries if s.get("error")]
    batch_summary = {"runs": summaries, "summary_csv": str(summary_csv), "failed": len(failed)}
    if json_out:
        print_json(batch_summary)
    else:
        for s in summaries:
            if s.get("error"):
                print_error(s["error"])
            else:
                _print_summary(s)
        echo(f"{summary_csv}: {len(summaries)} runs, {len(failed)} failed")
    if failed:
        code = max(int(s.get("exit_code", 1)) for s in failed)
        if code == 2:
            raise typer.Exit(2)
        raise WorkFailed(f"{len(failed)} of {len(summaries)} runs failed")


@dataclass
class Task:
    """One input's run; picklable so that it can go to a worker process."""

    path: Path
    output: Path
    kind: str
    report: Path | None
    csv_path: Path | None
    calib: Path | None
    config: Any
    max_frames: int | None
    topics: Any
    strict: bool = field(default_factory=reading_strict)

    def outputs(self) -> list[Any]:
        """Every path the run writes (io/output_guard.py checks them before any work)."""
        from tofnav_cli.app.process import run_output_paths
        from tofnav_cli.io.output_guard import output, report_outputs

        mcap, csv_file, summary_csv, page = run_output_paths(self.output, self.csv_path, self.report)
        items = [output(mcap, "-o")]
        if csv_file is not None and summary_csv is not None:
            items += [output(csv_file, "--csv"), output(summary_csv, "--csv summary")]
        if self.report is not None and page is not None:
            items += report_outputs(self.report, page.name)
        return items

    def run(self, show_progress: bool = False) -> dict[str, Any]:
        from tofnav_cli.app.process import process_recording
        from tofnav_cli.errors import InputError
        from tofnav_cli.io.calibration_files import load_calibration
        from tofnav_cli.io.camcube import is_capture
        from tofnav_cli.io.reader import open_recording

        if self.kind == "capture" and not is_capture(self.path):
            raise InputError(
                f"{self.path}: not a CamCube capture directory (expected capture.toml and frames/)"
            )
        calibration = load_calibration(self.calib) if self.calib is not None else None
        topics = None if self.kind == "capture" else self.topics
        # a worker process does not share the parent's policy: the task carries it
        with strict_reading(self.strict), open_recording(self.path, topics) as recording:
            return process_recording(
                recording,
                self.output,
                self.config,
                report_dir=self.report,
                csv_path=self.csv_path,
                max_frames=self.max_frames,
                calibration=calibration,
                wrap=(lambda items: progress(items, f"process {self.path.name}")) if show_progress else None,
            )

    def __call__(self) -> dict[str, Any]:
        from tofnav_cli.errors import TofnavError

        try:
            return self.run()
        except TofnavError as error:
            return {
                "input": str(self.path),
                "output": str(self.output),
                "error": str(error),
                "exit_code": error.exit_code,
            }


def _call(task: Task) -> dict[str, Any]:
    return task()


_stopped: Any = None  # in a worker: the parent's event, set when the batch was interrupted


def _worker_init(stopped: Any) -> None:
    """Workers ignore Ctrl-C while idle; the parent passes it on to those that run a task."""
    import signal

    global _stopped  # noqa: PLW0603 (one per worker process)
    _stopped = stopped
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _call_in_worker(task: Task) -> dict[str, Any]:
    import signal

    if _stopped is not None and _stopped.is_set():
        raise KeyboardInterrupt  # queued before the interruption: not started

    def interrupt_once(signum: int, frame: Any) -> None:
        # the terminal's Ctrl-C and the parent's both arrive: the second must not interrupt the clean-up
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        raise KeyboardInterrupt

    signal.signal(signal.SIGINT, interrupt_once)
    try:
        return task()
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)


def _stop_workers(pool: Any, stopped: Any, grace_s: float = 10.0) -> None:
    """Interrupt the workers' tasks (they remove their temporaries), then end those still running."""
    import signal
    import time

    stopped.set()
    processes = list(pool._processes.values())
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        if process.is_alive() and process.pid is not None:
            os.kill(process.pid, signal.SIGINT)
    deadline = time.monotonic() + grace_s
    for process in processes:
        process.join(max(0.0, deadline - time.monotonic()))
        if process.is_alive():
            process.terminate()
            process.join(1.0)


def _run_batch(tasks: list[Task], jobs: int | None, scheduler: str | None) -> list[dict[str, Any]]:
    if scheduler is not None:
        from dask.distributed import Client

        with Client(scheduler) as client:
            futures = client.map(_call, tasks, pure=False)
            return list(client.gather(futures))
    workers = min(len(tasks), jobs or os.cpu_count() or 1)
    if workers <= 1:
        return [task() for task in tasks]
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    # spawned: a forked child of a process that already ran the OpenMP kernels may hang
    context = multiprocessing.get_context("spawn")
    stopped = context.Event()
    with ProcessPoolExecutor(workers, context, initializer=_worker_init, initargs=(stopped,)) as pool:
        try:
            return list(pool.map(_call_in_worker, tasks))
        except KeyboardInterrupt:
            _stop_workers(pool, stopped)
            raise


def _print_summary(summary: dict[str, Any]) -> None:
    calib = summary["calibration"]
    skipped = ", ".join(summary["skipped_stages"])
    echo(
        f"{summary['output']}: {summary['frames']} frames, {summary['frames_per_s']} frames/s, "
        f"{summary['obstacle_points']} obstacle points, {summary['hole_frames']} frames with holes, "
        f"{summary['lethal_cells_seen']} lethal cells"
    )
    echo(
        f"  intrinsics: {calib['intrinsics']}; camera transform: {calib['camera_transform']}; "
        f"odometry: {calib['odometry']}"
    )
    if skipped:
        echo(f"  skipped (unorganized frames): {skipped}")
    for key in ("csv", "summary_csv", "report"):
        if key in summary:
            echo(f"  {key.replace('_', ' ')}: {summary[key]}")

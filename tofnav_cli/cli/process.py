"""``tofnav process bag|capture``: recordings through the filter and traversability chain.

One input: ``-o OUT.mcap``. Several inputs (or ``-o DIR/``): one ``DIR/<name>.mcap`` and per-frame
``DIR/<name>.csv`` per input, run by app/batch.py on an in-process Dask cluster (``--jobs``) or on a
running one (``--scheduler``), and ``DIR/summary.csv`` with one row per run.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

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

if TYPE_CHECKING:
    pass

Output = Annotated[str, output_option("OUT.mcap, or a directory (ending in '/') for several inputs.")]
CsvFile = Annotated[
    Path | None, typer.Option("--csv", help="Per-frame CSV (one input) or the batch summary CSV (several).")
]
CalibDir = Annotated[Path | None, typer.Option("--calib", help="Calibration directory (intrinsics / extrinsics YAML).")]
MaxFrames = Annotated[int | None, typer.Option("--max-frames", min=1, help="Stop after N frames.")]
Jobs = Annotated[
    int | None, typer.Option("--jobs", min=1, help="Workers of the in-process Dask cluster (default: one per core).")
]
Scheduler = Annotated[
    str | None,
    typer.Option("--scheduler", help="Address of a running Dask scheduler (inputs on a filesystem all workers share)."),
]
Resume = Annotated[
    bool,
    typer.Option("--resume", help="Skip inputs whose output holds the same input, configuration and tofnav version."),
]
Split = Annotated[
    float | None,
    typer.Option(
        "--split",
        min=1.0,
        help="Run each recording in time windows of this many seconds on several workers (docs/batch.md).",
    ),
]


def register(app: typer.Typer) -> None:
    group = typer.Typer(help="Run the filter and traversability chain over recordings.", no_args_is_help=True)
    app.add_typer(group, name="process")

    @group.command("bag")
    @guarded
    def bag(
        inputs: Annotated[list[Path], typer.Argument(help="ROS 1 .bag, rosbag2 directory, .db3 or .mcap files.")],
        *,
        output: Output,
        report: ReportDir = None,
        csv_path: CsvFile = None,
        calib: CalibDir = None,
        config: ConfigOption = None,
        max_frames: MaxFrames = None,
        jobs: Jobs = None,
        scheduler: Scheduler = None,
        resume: Resume = False,
        split: Split = None,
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
            resume,
            split,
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
        resume: Resume = False,
        split: Split = None,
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
            resume,
            split,
        )

    @group.command("manifest")
    @guarded
    def manifest(
        manifest_file: Annotated[
            Path,
            typer.Argument(
                help="CSV, one row per recording: path, optional calib, config, set (key=value ...), <role>_topic."
            ),
        ],
        *,
        output: Annotated[str, typer.Option("-o", "--output", help="The output directory DIR/.")],
        report: ReportDir = None,
        max_frames: MaxFrames = None,
        jobs: Jobs = None,
        scheduler: Scheduler = None,
        resume: Resume = False,
        json_out: JsonFlag = False,
        force: ForceFlag = False,
        strict: StrictFlag = False,
    ) -> None:
        """The chain over every recording of a manifest, each with its calibration, topics and configuration."""
        from tofnav_cli.app.batch import batch_tasks, read_manifest
        from tofnav_cli.cli.topic_options import ROLES, selection
        from tofnav_cli.config import load_config
        from tofnav_cli.errors import InputError

        rows = read_manifest(manifest_file, ROLES)
        for row in rows:
            for path in (row.path, row.calib, row.config):
                if path is not None and not path.exists():
                    raise InputError(f"{manifest_file}: {path}: no such file or directory")
        runs = [(r.path, r.calib, load_config(r.config, r.overrides), selection(**r.topics)) for r in rows]
        outdir = Path(output)
        tasks = batch_tasks(runs, outdir, "bag", report, max_frames)
        given = [manifest_file, *(p for r in rows for p in (r.path, r.calib, r.config) if p is not None)]
        check_batch_outputs(tasks, outdir, None, given, force)
        run_many(tasks, outdir / "summary.csv", outdir / "index.html", jobs, scheduler, json_out, resume)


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
    resume: bool = False,
    split: float | None = None,
) -> None:
    from tofnav_cli.app.batch import Task, batch_tasks
    from tofnav_cli.config import load_config
    from tofnav_cli.errors import InputError
    from tofnav_cli.io.output_guard import check_outputs

    config = load_config(config_file)
    for path in inputs:
        if not path.exists():
            raise InputError(f"{path}: no such file or directory")
    batch = len(inputs) > 1 or output.endswith(("/", os.sep))
    given = [*inputs, *(p for p in (calib, config_file) if p is not None)]
    if not batch:
        task = Task(inputs[0], Path(output), kind, report, csv_path, calib, config, max_frames, topics, split_s=split)
        check_outputs(task.outputs(), given, force)
        summary = (
            task.run(lambda items: progress(items, f"process {task.path.name}")).to_json()
            if split is None
            else _split_run(task, jobs, scheduler)
        )
        if json_out:
            print_json(summary)
        else:
            _print_summary(summary)
        return
    outdir = Path(output)
    tasks = batch_tasks([(p, calib, config, topics) for p in inputs], outdir, kind, report, max_frames)
    for task in tasks:
        task.split_s = split
    check_batch_outputs(tasks, outdir, csv_path, given, force)
    run_many(tasks, csv_path or outdir / "summary.csv", outdir / "index.html", jobs, scheduler, json_out, resume)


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


def run_many(
    tasks: list[Any],
    summary_csv: Path,
    index: Path,
    jobs: int | None,
    scheduler: str | None,
    json_out: bool,
    resume: bool,
) -> None:
    """A batch through app/batch.py: the summary CSV, the index page, one line per run, the worst exit code."""
    from tofnav_cli.app.batch import run_batch, skipped_summary, up_to_date
    from tofnav_cli.errors import WorkFailed
    from tofnav_cli.io.run_tables import summary_row, write_summary_csv
    from tofnav_cli.io.writer import AtomicFile
    from tofnav_cli.report.batch_index import render_batch_index

    skipped = [task for task in tasks if resume and up_to_date(task)]
    todo = [task for task in tasks if task not in skipped]
    with batch_progress(len(todo)) as on_done:
        summaries = run_batch(todo, jobs, scheduler, on_done=on_done)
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
        f"{summary['lethal_cells_seen']} lethal cells"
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

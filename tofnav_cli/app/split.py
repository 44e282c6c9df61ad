"""One long recording in time windows on several workers (``--split SECONDS``), stitched into one run.

The windows are planned from one pass over the recording's frames (their log times and stamps):
window k holds the frames logged from ``first + k * SECONDS`` on, and starts its stream ``warmup_s``
earlier (at least the average filter's buffer) so that the temporal filter is full and the rolling
costmap rebuilt when its first frame is written. Each window is a task of the batch writing into a
hidden directory beside the output; the windows' MCAPs (messages copied as bytes, in window order,
which is log-time order) and CSVs (rows in order, one header) are then stitched into the output, with
the metadata record of the first window. docs/batch.md says which messages differ from a serial run,
and by how much.
"""

from __future__ import annotations

import csv
import math
import shutil
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from tofnav_cli.app.process import Window, run_output_paths
from tofnav_cli.errors import InputError
from tofnav_cli.io.output_guard import temporary_path

Summary = dict[str, Any]
WINDOWS_SUFFIX = ".windows"


@dataclass
class SplitRun:
    """A task cut into window tasks, and the directory they write into."""

    whole: Any  # the Task of the whole recording (app/batch.py)
    windows: list[Any]  # one Task per window, in time order
    workdir: Path


class Stitcher:
    """Collects the summaries of a batch's tasks by their position among the windows and whole runs;
    stitches a split run when its last window ends, then passes each run's summary to ``on_done``."""

    def __init__(self, runs: int, splits: dict[int, SplitRun], on_done: Callable[[Summary], None] | None) -> None:
        self.splits = splits
        self.on_done = on_done
        self.owner = [i for i in range(runs) for _ in (splits[i].windows if i in splits else [None])]
        self.windows: dict[int, dict[int, Summary]] = {i: {} for i in splits}
        self.done: dict[int, Summary] = {}

    def finished(self, position: int, summary: Summary) -> None:
        i = self.owner[position]
        if i in self.splits:
            self.windows[i][position] = summary
            if len(self.windows[i]) < len(self.splits[i].windows):
                return
            summary = stitch(self.splits[i], [self.windows[i][k] for k in sorted(self.windows[i])])
        self.done[i] = summary
        if self.on_done is not None:
            self.on_done(summary)

    def results(self) -> list[Summary]:
        return [self.done[i] for i in sorted(self.done)]

    def discard(self) -> None:
        """Remove the window directories (after the batch, stitched or not)."""
        for split in self.splits.values():
            shutil.rmtree(split.workdir, ignore_errors=True)


def frame_times(task: Any) -> list[tuple[int, int]]:
    """(log time, stamp) of every frame the run would process, in order (one pass over the frames)."""
    from tofnav_cli.io.reader import FrameEvent, open_recording

    topics = None if task.kind == "capture" else task.topics
    with open_recording(task.path, topics) as recording:
        frames = recording.stream(("frame",), max_frames=task.max_frames)
        return [(event.log_ns, event.frame.stamp_ns) for event in frames if isinstance(event, FrameEvent)]


def plan_windows(times: list[tuple[int, int]], seconds: float, warmup_frames: int, to_end: bool = True) -> list[Window]:
    """Windows of ``seconds`` of frames (by log time); each starts ``warmup_frames`` frames early.

    ``to_end``: the last window reads the side messages after the last frame too (a run without
    ``--max-frames`` writes them; one with it stops at its last frame)."""
    if not times:
        return []
    first = times[0][0]
    step = round(seconds * 1e9)
    starts = [0]
    for i, (logged, _) in enumerate(times):
        if logged - first >= step * len(starts):
            starts.append(i)
    windows = []
    for k, begin in enumerate(starts):
        end = starts[k + 1] if k + 1 < len(starts) else len(times)
        warm = max(0, begin - warmup_frames)
        windows.append(
            Window(
                start_ns=None if warm == 0 else _after(times, warm),
                end_ns=times[end][0] - 1 if end < len(times) else None if to_end else times[-1][0],
                keep_ns=None if k == 0 else times[begin][0],
                indices={times[i][1]: i for i in range(warm, end)},
                keep_from=begin,
                last=end == len(times),
            )
        )
    return windows


def _after(times: list[tuple[int, int]], i: int) -> int:
    """The stream's start for frame ``i``: just after the frame before it was complete, so that every
    message of frame ``i`` is read."""
    return times[i - 1][0] + 1


def warmup_frames(times: list[tuple[int, int]], warmup_s: float, buffer_frames: int) -> int:
    """The frames of ``warmup_s`` at the recording's mean frame rate, at least the average filter's buffer."""
    if len(times) < 2:
        return buffer_frames
    rate = (len(times) - 1) / max((times[-1][0] - times[0][0]) / 1e9, 1e-9)
    return max(buffer_frames, math.ceil(warmup_s * rate))


def split_task(task: Any, seconds: float, warmup_s: float) -> SplitRun:
    """The task's windows as tasks of their own, writing into a hidden directory beside the output."""
    if task.report is not None:
        raise InputError(f"{task.path}: --split writes no report; leave out --report")
    times = frame_times(task)
    if not times:
        raise InputError(f"{task.path}: no ToF frames to process")
    warm = warmup_frames(times, warmup_s, task.config.average_filter.buffer_frames)
    windows = plan_windows(times, seconds, warm, to_end=task.max_frames is None)
    workdir = temporary_path(task.output.with_name(task.output.name + WINDOWS_SUFFIX))
    tasks = [
        replace(
            task,
            output=workdir / f"window-{k}.mcap",
            csv_path=None if task.csv_path is None else workdir / f"window-{k}.csv",
            window=window,
            split_s=None,
        )
        for k, window in enumerate(windows)
    ]
    return SplitRun(task, tasks, workdir)


def stitch(split: SplitRun, summaries: list[Summary]) -> Summary:
    """The windows' outputs as the whole run's (MCAP, CSV, summary CSV) and its summary; the
    window directory removed. A failed window fails the run."""
    try:
        failed = [s for s in summaries if s.get("error")]
        if failed:
            failure: Summary = split.whole.failed(str(failed[0]["error"]), int(failed[0].get("exit_code", 1)))
            return failure
        whole = split.whole
        stitch_mcap([t.output for t in split.windows], whole.output, whole.run_options())
        summary = merged_summary(summaries, whole)
        if whole.csv_path is not None:
            from tofnav_cli.io.run_tables import summary_row, write_summary_csv
            from tofnav_cli.io.writer import AtomicFile

            stitch_csv([t.csv_path for t in split.windows], whole.csv_path)
            _, _, summary_csv, _ = run_output_paths(whole.output, whole.csv_path, None)
            assert summary_csv is not None
            summary["csv"], summary["summary_csv"] = str(whole.csv_path), str(summary_csv)
            with AtomicFile(summary_csv) as handle:
                write_summary_csv(handle, [summary_row(summary)])
        return summary
    finally:
        shutil.rmtree(split.workdir, ignore_errors=True)


def stitch_mcap(parts: list[Path], output: Path, run_options: dict[str, Any]) -> None:
    """The parts' messages, as bytes and in order, in one MCAP written as RecordingWriter writes one;
    the first part's ``tofnav`` metadata record with the whole run's options."""
    import json

    from mcap.reader import make_reader
    from mcap.writer import CompressionType
    from mcap.writer import Writer as McapWriter

    from tofnav_cli import __version__
    from tofnav_cli.io.run_metadata import tofnav_metadata
    from tofnav_cli.io.writer import AtomicFile

    metadata = {**(tofnav_metadata(parts[0]) or {}), "run_options": json.dumps(run_options, sort_keys=True)}
    with AtomicFile(output, "wb") as handle:
        writer = McapWriter(handle, compression=CompressionType.ZSTD, chunk_size=4 * 1024 * 1024)
        writer.start(profile="ros2", library=f"tofnav {__version__}")
        schemas: dict[str, int] = {}
        channels: dict[str, int] = {}
        for part in parts:
            with part.open("rb") as source:
                for schema, channel, message in make_reader(source).iter_messages(log_time_order=False):
                    if channel.topic not in channels:
                        assert schema is not None
                        if schema.name not in schemas:
                            schemas[schema.name] = writer.register_schema(schema.name, schema.encoding, schema.data)
                        channels[channel.topic] = writer.register_channel(
                            channel.topic, channel.message_encoding, schemas[schema.name], dict(channel.metadata)
                        )
                    writer.add_message(channels[channel.topic], message.log_time, message.data, message.publish_time)
        writer.add_metadata("tofnav", metadata)
        writer.finish()  # type: ignore[no-untyped-call]


def stitch_csv(parts: list[Path | None], output: Path) -> None:
    """The parts' rows in order under the first part's header."""
    from tofnav_cli.io.writer import AtomicFile

    with AtomicFile(output) as handle:
        table = csv.writer(handle)
        for k, part in enumerate(parts):
            assert part is not None
            with part.open(newline="") as source:
                rows = csv.reader(source)
                header = next(rows)
                if k == 0:
                    table.writerow(header)
                table.writerows(rows)


def merged_summary(summaries: list[Summary], whole: Any) -> Summary:
    """The whole run's summary from its windows': counts added, lethal cells united, frames/s over the
    windows' own time."""
    first = summaries[0]
    frames = sum(int(s["frames"]) for s in summaries)
    seconds = sum(float(s["seconds"]) for s in summaries)
    cells = {tuple(cell) for s in summaries for cell in s.get("window_lethal_cells") or []}
    topics: dict[str, int] = {}
    for s in summaries:
        for topic, count in (s.get("topics") or {}).items():
            topics[topic] = topics.get(topic, 0) + int(count)
    out = {key: value for key, value in first.items() if key not in ("window_lethal_cells", "csv", "summary_csv")}
    out.update(
        {
            "output": str(whole.output),
            "frames": frames,
            "seconds": round(seconds, 3),
            "frames_per_s": round(frames / seconds, 2) if seconds > 0 else None,
            "obstacle_points": sum(int(s["obstacle_points"]) for s in summaries),
            "hole_frames": sum(int(s["hole_frames"]) for s in summaries),
            "hole_zone_frames": {
                zone: sum(int(s["hole_zone_frames"][zone]) for s in summaries) for zone in first["hole_zone_frames"]
            },
            "lethal_cells_seen": len(cells),
            "topics": topics,
            "mean_ms": _weighted(summaries, "mean_ms", frames),
            "mean_points": _weighted(summaries, "mean_points", frames),
            "split": {"windows": len(summaries), "frames": [int(s["frames"]) for s in summaries]},
        }
    )
    out["mean_ms_total"] = float(sum(out["mean_ms"].values()))
    return out


def _weighted(summaries: list[Summary], key: str, frames: int) -> dict[str, float]:
    """Per-frame means over the whole run from the windows' means."""
    return {name: sum(float(s[key][name]) * int(s["frames"]) for s in summaries) / frames for name in summaries[0][key]}

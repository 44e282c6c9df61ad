"""``tofnav ingest PATH -o OUT``: any input tofnav reads into the normalized MCAP (docs/formats.md)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from tofnav_cli.cli.common import (
    MaxFrames,
    echo,
    guarded,
    load_config_option,
    output_option,
    print_json,
    progress,
    recording_output,
)
from tofnav_cli.cli.flag_groups import Shared, with_shared
from tofnav_cli.cli.topic_options import ROLES, InputPath, with_topics

if TYPE_CHECKING:
    from tofnav_cli.core.recording_time import TimeArg
    from tofnav_cli.io.reader import TopicSelection

Output = Annotated[str, output_option("The normalized recording (.mcap; '/' rosbag2).", "PATH")]
_TIME = "seconds since the start of the recording, or @SECONDS since the epoch"
Start = Annotated[str | None, typer.Option("--start", metavar="SECONDS", help=f"First message to copy: {_TIME}.")]
End = Annotated[str | None, typer.Option("--end", metavar="SECONDS", help=f"Last message to copy: {_TIME}.")]

if TYPE_CHECKING:
    from tofnav_cli.io.reader import Recording


def register(app: typer.Typer) -> None:
    @app.command("ingest")
    @guarded
    @with_topics(*ROLES)
    @with_shared("config", "json", "force", "strict")
    def ingest(
        path: InputPath,
        *,
        output: Output,
        topics: TopicSelection,
        shared: Shared,
        start: Start = None,
        end: End = None,
        max_frames: MaxFrames = None,
    ) -> None:
        """Write /tof/points (x y z amplitude intensity), /tof/camera_info, laser, odometry and TF."""
        from tofnav_cli.core.recording_time import parse_time
        from tofnav_cli.errors import InputError
        from tofnav_cli.io.output_guard import check_outputs, recording_outputs
        from tofnav_cli.io.reader import open_recording

        start_at = parse_time(start, "--start") if start is not None else None
        end_at = parse_time(end, "--end") if end is not None else None
        if not path.exists():
            raise InputError(f"{path}: no such file or directory")
        config = shared.config
        output = recording_output(output)
        check_outputs(recording_outputs(output), [path, *([config] if config else [])], shared.force)
        resolved = load_config_option(config)
        with open_recording(path, topics) as recording:
            summary = ingest_recording(
                recording, output, resolved.to_dict(), start=start_at, end=end_at, max_frames=max_frames
            )
        if shared.json_out:
            print_json(summary)
        else:
            counts = ", ".join(f"{topic} {count}" for topic, count in sorted(summary["topics"].items()))
            echo(f"{summary['output']}: {summary['frames']} frames ({counts})")


def ingest_recording(
    recording: Recording,
    output: Path | str,
    config: dict[str, Any],
    *,
    start: TimeArg | None = None,
    end: TimeArg | None = None,
    max_frames: int | None = None,
) -> dict[str, Any]:
    """Copy a recording's frames, camera, laser, odometry and TF into a normalized output; atomic."""
    from tofnav_cli.errors import InputError
    from tofnav_cli.io import normalized
    from tofnav_cli.io.reader import FrameEvent, OdomEvent, ScanEvent, TransformEvent
    from tofnav_cli.io.writer import RecordingWriter, provenance

    first = recording.start_ns
    start_ns = None if start is None else start.stamp_ns(first)
    end_ns = None if end is None else end.stamp_ns(first)
    if start is not None and end is not None and end_ns is not None and start_ns is not None and end_ns < start_ns:
        raise InputError(f"{end.describe(first)} is before {start.describe(first)}")
    camera = recording.camera
    frames = 0
    with RecordingWriter(output, metadata=provenance(config, recording.path)) as out:
        for static in recording.stream(("tf_static",)):
            if isinstance(static, TransformEvent):
                normalized.write_tf_message(out, static.transforms, static.log_ns, static=True)
        items = recording.stream(("frame", "scan", "odom", "tf"), start_ns, end_ns, max_frames)
        for event in progress(items, "ingest"):
            match event:
                case FrameEvent(logged, frame):
                    normalized.write_frame(out, frame, log_ns=logged)
                    frame_camera = frame.camera or (camera if frame.organized else None)
                    if frame_camera is not None:
                        normalized.write_camera_info(out, frame_camera, frame.stamp_ns, frame.frame_id, log_ns=logged)
                    frames += 1
                case ScanEvent(logged, scan):
                    normalized.write_scan(out, scan, log_ns=logged)
                case OdomEvent(logged, odometry):
                    normalized.write_odometry(out, odometry, log_ns=logged)
                case TransformEvent(logged, transforms=edges):
                    normalized.write_tf_message(out, edges, logged, static=False)
        if frames == 0:
            between = " and ".join(t.describe(first) for t in (start, end) if t is not None) or "the whole recording"
            duration = float(recording.info().get("duration_s") or 0.0)
            raise InputError(
                f"{recording.path}: no frames in {between} (the recording spans 0.000 .. {duration:.3f} s"
                f"{_frame_span(recording)})"
            )
        counts = out.counts
    return {
        "input": str(recording.path),
        "format": recording.format,
        "output": str(output),
        "frames": frames,
        "topics": counts,
    }


def _frame_span(recording: Recording) -> str:
    """Where the frames lie, for a window that missed them: one pass over the frames, on the error path only."""
    first = recording.start_ns
    logged = [event.log_ns for event in recording.stream(("frame",))]
    if not logged:
        return ", no frames at all"
    return f", its frames {(min(logged) - first) / 1e9:.3f} .. {(max(logged) - first) / 1e9:.3f} s"

"""``tofnav ingest PATH -o OUT``: any input tofnav reads into the normalized MCAP (docs/formats.md)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from tofnav_cli.cli.common import ConfigOption, echo, guarded, load_config_option, output_option, print_json, progress
from tofnav_cli.cli.topic_options import (
    AmplitudeTopic,
    CameraInfoTopic,
    CloudTopic,
    DepthTopic,
    ForceFlag,
    InputPath,
    IntensityTopic,
    JsonFlag,
    LaserTopic,
    OdomTopic,
    StrictFlag,
    selection_of,
)

if TYPE_CHECKING:
    from tofnav_cli.io.reader import Recording


def register(app: typer.Typer) -> None:
    @app.command("ingest")
    @guarded
    def ingest(
        path: InputPath,
        *,
        output: Annotated[str, output_option("The normalized recording (.mcap; '/' rosbag2).")],
        start: Annotated[
            float | None, typer.Option("--start", min=0.0, help="Seconds after the first message.")
        ] = None,
        end: Annotated[float | None, typer.Option("--end", min=0.0, help="Seconds after the first message.")] = None,
        max_frames: Annotated[int | None, typer.Option("--max-frames", min=1, help="Stop after N frames.")] = None,
        config: ConfigOption = None,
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
        """Write /tof/points (x y z amplitude intensity), /tof/camera_info, laser, odometry and TF."""
        from tofnav_cli.errors import InputError
        from tofnav_cli.io.output_guard import check_outputs, recording_outputs
        from tofnav_cli.io.reader import open_recording

        if start is not None and end is not None and end < start:
            raise InputError(f"--end {end} is before --start {start}")
        if not path.exists():
            raise InputError(f"{path}: no such file or directory")
        check_outputs(recording_outputs(output), [path, *([config] if config else [])], force)
        resolved = load_config_option(config)
        topics = selection_of(locals())
        with open_recording(path, topics) as recording:
            summary = ingest_recording(
                recording, output, resolved.to_dict(), start_s=start, end_s=end, max_frames=max_frames
            )
        if json_out:
            print_json(summary)
        else:
            counts = ", ".join(f"{topic} {count}" for topic, count in sorted(summary["topics"].items()))
            echo(f"{summary['output']}: {summary['frames']} frames ({counts})")


def ingest_recording(
    recording: Recording,
    output: Path | str,
    config: dict[str, Any],
    *,
    start_s: float | None = None,
    end_s: float | None = None,
    max_frames: int | None = None,
) -> dict[str, Any]:
    """Copy a recording's frames, camera, laser, odometry and TF into a normalized output; atomic."""
    from tofnav_cli.errors import InputError
    from tofnav_cli.io import normalized
    from tofnav_cli.io.reader import FrameEvent, OdomEvent, ScanEvent, TransformEvent
    from tofnav_cli.io.writer import RecordingWriter, provenance

    first = recording.start_ns
    start_ns = None if start_s is None else first + round(start_s * 1e9)
    end_ns = None if end_s is None else first + round(end_s * 1e9)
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
            raise InputError(f"{recording.path}: no frames between --start and --end")
        counts = out.counts
    return {
        "input": str(recording.path),
        "format": recording.format,
        "output": str(output),
        "frames": frames,
        "topics": counts,
    }

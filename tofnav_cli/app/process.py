"""One recording through the chain into an MCAP (plus CSV and report): ``process_recording``.

Streams the recording once: side messages (laser, odometry, /tf) are passed through as they come,
every frame goes through the chain and its results are written at once. Only small things are kept
across frames: per-frame numbers (a few float columns), the lethal cells seen in the odometry frame,
the trajectory and at most four frames for the report. The costmap is written every
``costmap.publish_every_frames`` frames and always for the last frame.
"""

from __future__ import annotations

import csv
import json
import time
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import ExitStack
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import numpy.typing as npt

from tofnav_cli.app.amplitude import AmplitudeSetting, resolve_amplitude
from tofnav_cli.app.calib_inputs import correct_depth, reproject
from tofnav_cli.app.warmup import warm_chain
from tofnav_cli.chain import outputs
from tofnav_cli.chain.outputs import RunFiles
from tofnav_cli.chain.pipeline import Chain, frame_transforms
from tofnav_cli.chain.run_record import RunRecord
from tofnav_cli.chain.run_summary import CalibrationSources, RunSummary
from tofnav_cli.config import Config
from tofnav_cli.core.camera import CameraModel
from tofnav_cli.core.frames import StampedTransform, ToFFrame
from tofnav_cli.core.transforms import TransformBuffer, matrix_from_rpy, quaternion_from_matrix
from tofnav_cli.errors import InputError
from tofnav_cli.io.calibration_files import Calibration
from tofnav_cli.io.damage import warn
from tofnav_cli.io.reader import Event, FrameEvent, InputEvent, OdomEvent, Recording, ScanEvent, TransformEvent
from tofnav_cli.io.run_tables import write_summary_csv
from tofnav_cli.mapping.costmap import CostmapGrid
from tofnav_cli.text import printable

Wrap = Callable[[Iterator[Event]], Iterator[Event]]


@dataclass
class TransformPlan:
    """The resolved transforms and where each part came from."""

    buffer: TransformBuffer
    static: list[StampedTransform]
    odom_from_frames: bool  # write odom -> base on /tf at every frame (the recording's /tf lacks it)
    sources: dict[str, str]


@dataclass(frozen=True)
class Window:
    """A time window of a recording run on its own (``--split``, app/split.py).

    The stream runs from ``start_ns`` (the warm-up's first frame) to ``end_ns`` (inclusive). Frames are
    known by their stamp: ``indices`` gives each one's index in the whole recording, and only frames
    from ``keep_from`` on are written; the warm-up's frames fill the average filter and the rolling
    costmap. Side messages (laser, odometry, /tf) logged from ``keep_ns`` on are the window's.
    """

    start_ns: int | None
    end_ns: int | None
    keep_ns: int | None
    indices: dict[int, int]
    keep_from: int
    last: bool

    def keeps(self, logged: int) -> bool:
        return self.keep_ns is None or logged >= self.keep_ns


def plan_transforms(
    recording: Recording,
    config: Config,
    *,
    camera_frame: str,
    calibration: Calibration | None,
    allow_defaults: bool,
    tf_children: set[str],
) -> TransformPlan:
    """Camera -> base from the calibration, the recording or (captures, a static sensor) the configured chain."""
    tf = recording.transforms()
    base, odom = config.frames.base_frame, config.frames.odom_frame
    sources = {"camera_transform": "recording /tf_static", "odometry": "recording /tf"}
    added: list[tuple[str, str, npt.NDArray[np.float64]]] = []
    if calibration is not None and calibration.extrinsics is not None:
        e = calibration.extrinsics
        added.append((e.parent_frame, e.child_frame, e.matrix))
        tf.add_static_matrix(e.parent_frame, e.child_frame, e.matrix)
        sources["camera_transform"] = f"calibration {e.source}"
    if not tf.can_lookup(base, camera_frame) and allow_defaults:
        for t in config.frames.tf_chain:
            if not tf.can_lookup(base, camera_frame):
                m = matrix_from_rpy(t.translation, t.rpy)
                tf.add_static_matrix(t.parent, t.child, m)
                added.append((t.parent, t.child, m))
        sources["camera_transform"] = "configuration frames.tf_chain"
    if not tf.can_lookup(odom, base) and allow_defaults:
        tf.add_static_matrix(odom, base, np.eye(4))
        why = "frames.static_sensor" if config.frames.static_sensor else "a capture has no odometry"
        sources["odometry"] = f"none: {odom} = {base} ({why})"
    elif odom == base:
        sources["odometry"] = f"none: the odometry frame is {base}"
    elif base not in tf_children:
        sources["odometry"] = "recording odometry"
    static = [StampedTransform(0, p, c, m[:3, 3].copy(), quaternion_from_matrix(m), True) for p, c, m in added]
    from tofnav_cli.io.normalized import static_transforms

    known = {(s.parent, s.child) for s in static}
    static += [s for s in static_transforms(tf) if (s.parent, s.child) not in known]
    odom_from_frames = (
        odom != base
        and tf.can_lookup(odom, base)
        and base not in tf_children
        and not any(s.child == base for s in static)
    )
    return TransformPlan(tf, static, odom_from_frames, sources)


def default_camera(config: Config, frame: ToFFrame) -> CameraModel | None:
    """The configured (thesis) intrinsics, when the frame has the configured size."""
    c, i = config.camera, config.intrinsics
    if not frame.organized or (frame.height, frame.width) != (c.height, c.width):
        return None
    return CameraModel(c.width, c.height, i.fx, i.fy, i.cx, i.cy, tuple(i.distortion))


def process_recording(
    recording: Recording,
    output: Path | str,
    config: Config,
    *,
    report_dir: Path | None = None,
    csv_path: Path | None = None,
    max_frames: int | None = None,
    calibration: Calibration | None = None,
    wrap: Wrap | None = None,
    written: RunFiles = RunFiles(),
    run_options: dict[str, object] | None = None,
    window: Window | None = None,
) -> RunSummary:
    """Run the chain over a recording; write the MCAP (and CSV, report); return the run summary.

    ``written`` chooses the MCAP's compression and whether the camera's input messages are copied.
    ``run_options``: the settings besides the configuration that shape the outputs, kept in the
    metadata record (``--resume`` compares them). ``window``: only that part of the recording is
    written (app/split.py stitches the windows). Nothing is left at ``output``, ``csv_path`` or in
    ``report_dir`` when it fails.
    """
    from tofnav_cli.io import normalized
    from tofnav_cli.io.writer import AtomicFile, RecordingWriter, input_digest, provenance

    output = Path(output)
    capture = recording.format == "camcube"
    allow_defaults = capture or config.frames.static_sensor
    zdepth = recording.frame_source() == "depth"
    # from the transforms' own pass: a separate pass over /tf would decompress every chunk once more
    tf_children: set[str] = set() if capture else recording.tf_children()
    chain: Chain | None = None
    plan: TransformPlan | None = None
    record: RunRecord | None = None
    amplitude_setting: AmplitudeSetting | None = None
    every = max(1, int(config.costmap.publish_every_frames))
    base, odom = config.frames.base_frame, config.frames.odom_frame
    calib_text = calibration.describe() if calibration is not None else None
    meta = provenance(config.to_dict(), recording.path, digest=False)
    if run_options is not None:
        meta["run_options"] = json.dumps(run_options, sort_keys=True)
    started = time.perf_counter()
    warm_s = 0.0
    kernels_warm = False
    frames = 0
    camera_source = "none"
    with ExitStack() as stack:
        # the input's digest for the metadata, hashed beside the run (the pool closes after the writer)
        hashing = stack.enter_context(ThreadPoolExecutor(1, thread_name_prefix="tofnav-digest"))
        digest = hashing.submit(input_digest, Path(recording.path))
        out = stack.enter_context(RecordingWriter(output, "mcap", meta, written.compression))
        rows = None
        if csv_path is not None:
            rows = csv.writer(stack.enter_context(AtomicFile(csv_path)))
        pending: tuple[CostmapGrid, int, int] | None = None
        kinds = written.stream_kinds()
        if window is None:
            items = recording.stream(kinds, max_frames=max_frames)
        else:
            items = recording.stream(kinds, window.start_ns, window.end_ns)
        for event in wrap(items) if wrap is not None else items:
            if not isinstance(event, FrameEvent) and window is not None and not window.keeps(event.log_ns):
                continue
            match event:
                case InputEvent(logged, topic, msgtype, message):
                    out.write(topic, msgtype, message, logged)
                    continue
                case ScanEvent(logged, scan):
                    normalized.write_scan(out, scan, log_ns=logged)
                    continue
                case OdomEvent(logged, odometry):
                    normalized.write_odometry(out, odometry, log_ns=logged)
                    continue
                case TransformEvent(logged, transforms=edges):
                    normalized.write_tf_message(out, edges, logged, static=False)
                    continue
                case FrameEvent(logged, frame):
                    pass
            position = frames
            if window is not None:
                if frame.stamp_ns not in window.indices:
                    continue  # a frame cut at the warm-up's start
                position = frame.index = window.indices[frame.stamp_ns]
            warm_up = window is not None and position < window.keep_from
            if not frame.frame_id:
                frame = replace(frame, frame_id=config.camera.frame_id)
            if calibration is not None and calibration.camera is not None and frame.points.size:
                frame = reproject(frame, calibration.camera, zdepth)
            if calibration is not None and calibration.depth is not None and frame.points.size:
                frame = correct_depth(frame, calibration)
            if plan is None:
                plan = plan_transforms(
                    recording,
                    config,
                    camera_frame=frame.frame_id,
                    calibration=calibration,
                    allow_defaults=allow_defaults,
                    tf_children=tf_children,
                )
                if window is None or window.keep_ns is None:
                    normalized.write_transforms(out, plan.static, stamp_ns=min(logged, frame.stamp_ns))
                camera = recording.camera
                camera_source = "recording camera info" if camera is not None else "none"
                if calibration is not None and calibration.camera is not None:
                    camera, camera_source = calibration.camera, f"calibration {calibration.camera_file}"
                elif camera is None:
                    camera = default_camera(config, frame)
                    camera_source = "configuration intrinsics (thesis)" if camera else "none (unorganized frames)"
                fit_frames = config.amplitude_filter.noise_frames
                amplitude_setting = resolve_amplitude(
                    config,
                    frame,
                    recording.frames(max_frames=fit_frames if max_frames is None else min(fit_frames, max_frames)),
                    calibration=calibration,
                    where=str(recording.path),
                )
                config = amplitude_setting.config
                # the filter as applied (a derived threshold included): tofnav evaluate counts the returns it kept
                out.metadata["amplitude_filter"] = json.dumps(amplitude_setting.summary(), sort_keys=True)
                chain = Chain(config, camera)
                record = RunRecord(chain.stage_names, start_ns=recording.start_ns)
            assert chain is not None and record is not None
            base_from_camera, odom_from_base = frame_transforms(plan.buffer, frame, config, recording.start_ns)
            if not kernels_warm:  # kernels loaded before the first frame counts (app/warmup.py)
                warm_s = warm_chain(chain, frame, base_from_camera, odom_from_base)
                kernels_warm = True
            if warm_up:
                chain.process(frame, base_from_camera, odom_from_base)
                continue
            if written.copy_frames(capture):
                normalized.write_frame(out, frame, log_ns=logged)
            frame_camera = frame.camera or (chain.camera if frame.organized else None)
            if (
                written.inputs == "copy"
                and frame_camera is not None
                and (frame.height, frame.width)
                == (
                    frame_camera.height,
                    frame_camera.width,
                )
            ):
                normalized.write_camera_info(out, frame_camera, frame.stamp_ns, frame.frame_id, log_ns=logged)
            if plan.odom_from_frames:
                m = odom_from_base
                edge = StampedTransform(frame.stamp_ns, odom, base, m[:3, 3].copy(), quaternion_from_matrix(m))
                normalized.write_tf_message(out, [edge], logged, static=False)
            amplitude = frame.amplitude
            result = chain.process(frame, base_from_camera, odom_from_base)
            outputs.write_filtered(out, result, logged)
            outputs.write_clouds(out, result, base, logged)
            outputs.write_holes(out, result, odom, logged)
            if position % every == 0:
                outputs.write_costmap(out, result.costmap, result.stamp_ns, odom, logged)
                pending = None
            else:
                pending = (result.costmap, result.stamp_ns, logged)
            record.add(result, amplitude)
            record.final_costmap = result.costmap
            if rows is not None:
                if frames == 0:
                    rows.writerow(outputs.csv_columns(chain.stage_names))
                rows.writerow(outputs.csv_row(result, chain.stage_names))
            frames += 1
        if frames == 0:
            raise InputError(f"{recording.path}: no ToF frames to process")
        if pending is not None and (window is None or window.last):
            outputs.write_costmap(out, pending[0], pending[1], odom, pending[2])
        assert record is not None and plan is not None and amplitude_setting is not None
        for line in record.emptying_warnings():
            warn(f"{printable(str(recording.path))}: {line}")
        elapsed = time.perf_counter() - started - warm_s
        summary = run_summary(
            recording,
            output,
            record=record,
            frames=frames,
            elapsed_s=elapsed,
            camera_source=camera_source,
            plan=plan,
            calibration=calib_text,
        )
        summary.topics = dict(out.counts)
        if window is not None:
            summary.window_lethal_cells = sorted(record.lethal_cells)
        summary.amplitude_filter = amplitude_setting.summary()
        meta["input_digest"] = out.metadata["input_digest"] = digest.result()
        _, _, summary_csv, report_path = run_output_paths(output, csv_path, report_dir)
        if csv_path is not None and summary_csv is not None:
            summary.csv = str(csv_path)
            write_summary_csv(stack.enter_context(AtomicFile(summary_csv)), [summary.to_csv_row()])
            summary.summary_csv = str(summary_csv)
        if report_path is not None:
            from tofnav_cli.report.run_report import render_run_report

            summary.report = str(report_path)
            html = render_run_report(summary, record, meta, config)
            stack.enter_context(AtomicFile(report_path)).write(html)
    return summary


def run_output_paths(
    output: Path | str, csv_path: Path | None, report_dir: Path | None
) -> tuple[Path, Path | None, Path | None, Path | None]:
    """The MCAP, the per-frame CSV, its summary CSV and the report page a run writes."""
    output = Path(output)
    summary_csv = Path(csv_path).with_suffix(".summary.csv") if csv_path is not None else None
    page = Path(report_dir) / f"{output.stem}.html" if report_dir is not None else None
    return output, csv_path, summary_csv, page


def run_summary(
    recording: Recording,
    output: Path,
    *,
    record: RunRecord,
    frames: int,
    elapsed_s: float,
    camera_source: str,
    plan: TransformPlan,
    calibration: dict[str, object] | None,
) -> RunSummary:
    """The run summary (what ``--json`` prints and the summary CSV holds)."""
    ms = {name: float(record.column(f"ms_{name}").mean()) for name in record.stage_names}
    hole_frames = int((record.column("points_hole_cells") > 0).sum())
    obstacle_cells, hole_cells = record.lethal_counts()
    return RunSummary(
        input=str(recording.path),
        format=recording.format,
        output=str(output),
        frames=frames,
        seconds=round(elapsed_s, 3),
        frames_per_s=round(frames / elapsed_s, 2) if elapsed_s > 0 else None,
        stages=record.stage_names,
        skipped_stages=sorted(record.skipped),
        mean_points={name: float(record.column(f"points_{name}").mean()) for name in ["input", *record.stage_names]},
        mean_ms=ms,
        mean_ms_total=float(sum(ms.values())),
        obstacle_points=int(record.column("points_obstacle_points").sum()),
        hole_frames=hole_frames,
        hole_zone_frames={
            zone: int(record.column(f"points_hole_{zone}").sum()) for zone in ("left", "centre", "right")
        },
        lethal_cells_seen=obstacle_cells + hole_cells,
        lethal_cells_from_holes=hole_cells,
        calibration=CalibrationSources(
            intrinsics=camera_source,
            camera_transform=plan.sources["camera_transform"],
            odometry=plan.sources["odometry"],
            directory=calibration,
        ),
    )

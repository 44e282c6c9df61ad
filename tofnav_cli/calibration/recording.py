"""What the calibration commands read from a ROS recording: ToF frames with laser scans, amplitude images.

Frames and scans come through the reader layer (:func:`tofnav_cli.io.reader.open_recording`); the
amplitude images of an intrinsics recording are read as plain images through the bag access, since
they need neither depth nor a camera model.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from tofnav_cli.core.frames import LaserScan, ToFFrame
from tofnav_cli.errors import InputError

if TYPE_CHECKING:
    from tofnav_cli.config import Config

THESIS_TRANSFORM = "thesis defaults (calib/teo_extrinsics.yaml, config frames.tf_chain)"

IMAGE = "sensor_msgs/msg/Image"
PAIR_TOLERANCE_NS = 50_000_000


@dataclass
class CalibrationTopics:
    depth: str | None = None
    amplitude: str | None = None
    camera_info: str | None = None
    laser: str | None = None


def _open(path: Path) -> Any:
    """The recording through the reader layer's bag access: cut recordings are read as far as their
    complete messages go, with the same warning (or refusal under --strict) as every reader."""
    from tofnav_cli.io.bags import BagSource
    from tofnav_cli.io.damage import refuse_or_warn

    p = Path(path)
    if not p.exists():
        raise InputError(f"{p}: recording not found")
    source = BagSource(p)
    if source.damage is not None:
        try:
            refuse_or_warn(source.damage)
        except InputError:
            source.close()
            raise
    return source


def _pick(reader: Any, msgtype: str, explicit: str | None, *, hint: str, path: Path, flag: str) -> str:
    topics: dict[str, str] = {c.topic: c.msgtype for c in reader.connections}
    if explicit is not None:
        if explicit not in topics:
            raise InputError(f"{path}: topic {explicit} not found (topics: {', '.join(sorted(topics))})")
        if topics[explicit] != msgtype:
            raise InputError(f"{path}: topic {explicit} is {topics[explicit]}, expected {msgtype}")
        return explicit
    candidates = sorted(t for t, m in topics.items() if m == msgtype)
    named = [t for t in candidates if hint in t.lower()]
    if named:
        return named[0]
    if len(candidates) == 1:
        return candidates[0]
    what = f"a {msgtype} topic" + (f" named like '{hint}'" if hint else "")
    raise InputError(f"{path}: no {what} (give it with {flag}; topics: {', '.join(sorted(topics)) or 'none'})")


def _image_array(msg: Any, topic: str) -> npt.NDArray[np.float32]:
    encodings = {"32FC1": "<f4", "16UC1": "<u2", "mono16": "<u2", "mono8": "u1", "8UC1": "u1", "64FC1": "<f8"}
    if msg.encoding not in encodings:
        raise InputError(f"topic {topic}: image encoding {msg.encoding}, expected one of {', '.join(encodings)}")
    dtype = np.dtype(encodings[msg.encoding])
    if msg.is_bigendian:
        dtype = dtype.newbyteorder(">")
    raw = np.frombuffer(np.asarray(msg.data, np.uint8).tobytes(), dtype)
    rows = raw.reshape(msg.height, msg.step // dtype.itemsize)[:, : msg.width]
    out: npt.NDArray[np.float32] = rows.astype(np.float32)
    if msg.encoding == "16UC1":
        out = np.where(out > 0, out / 1000.0, np.nan).astype(np.float32)
    return out


def _stamp(msg: Any, fallback: int) -> int:
    header = getattr(msg, "header", None)
    if header is None:
        return fallback
    stamp = header.stamp
    return int(stamp.sec) * 1_000_000_000 + int(getattr(stamp, "nanosec", getattr(stamp, "nsec", 0)))


def read_amplitude_images(path: Path, topic: str | None = None) -> list[tuple[str, npt.NDArray[np.float32]]]:
    """Every image of the amplitude (or intensity) topic, named by its stamp."""
    reader = _open(path)
    try:
        try:
            chosen = _pick(reader, IMAGE, topic, hint="amplitude", path=path, flag="--amplitude-topic")
        except InputError:
            chosen = _pick(reader, IMAGE, topic, hint="intensity", path=path, flag="--amplitude-topic")
        out = []
        for _, _, stamp, msg in reader.messages([chosen]):
            out.append((f"{chosen}@{_stamp(msg, stamp)}", _image_array(msg, chosen)))
        return out
    finally:
        reader.close()


def read_frame_scan_pairs(path: Path, topics: CalibrationTopics | None = None) -> Iterator[tuple[ToFFrame, LaserScan]]:
    """ToF frames (z-depth + amplitude + camera_info, through :func:`tofnav_cli.io.reader.open_recording`)
    each with the laser scan nearest in time (within ``PAIR_TOLERANCE_NS``)."""
    from tofnav_cli.io.reader import TopicSelection, open_recording

    sel = topics or CalibrationTopics()
    selection = TopicSelection(depth=sel.depth, amplitude=sel.amplitude, camera_info=sel.camera_info, laser=sel.laser)
    with open_recording(Path(path), selection) as recording:
        scans = list(recording.scans())
        if not scans:
            raise InputError(f"{path}: no LaserScan messages (give the topic with --laser-topic)")
        scan_stamps = np.array([s.stamp_ns for s in scans])
        index = 0
        for frame in recording.frames():
            frame.index = index
            index += 1
            nearest = int(np.argmin(np.abs(scan_stamps - frame.stamp_ns)))
            if abs(int(scan_stamps[nearest]) - frame.stamp_ns) <= PAIR_TOLERANCE_NS:
                yield frame, scans[nearest]
        if index == 0:
            raise InputError(f"{path}: no ToF frame (depth image with amplitude and camera_info) in it")


def data_frames(frame: ToFFrame, scan: LaserScan, config: Config) -> tuple[str, str]:
    """The frames of a recording's data: the laser scans' and the depth images' header frame_id (the
    configuration's laser and camera frames where a header leaves it empty)."""
    return scan.frame_id or config.frames.laser_frame, frame.frame_id or config.camera.frame_id


def laser_from_camera(
    path: Path,
    laser_frame: str,
    camera_frame: str,
    given: Path | None,
    config: Config,
    *,
    flag: str,
    thesis_for_any_frames: bool = False,
) -> tuple[npt.NDArray[np.float64], str]:
    """The laser -> camera transform (maps camera points into the laser frame) and where it came from.

    ``given`` (an extrinsics YAML, which must be between the two frames), else the recording's
    /tf_static (/tf), else the thesis chain: when its frames are the two frames, or for any frames
    with ``thesis_for_any_frames`` (a starting guess only).
    """
    from tofnav_cli.io.calibration_files import load_extrinsics_yaml, thesis_extrinsics
    from tofnav_cli.io.reader import open_recording

    if given is not None:
        ext = load_extrinsics_yaml(given)
        if (ext.parent_frame, ext.child_frame) != (laser_frame, camera_frame):
            raise InputError(
                f"{given}: transform {ext.parent_frame} -> {ext.child_frame}, expected "
                f"{laser_frame} -> {camera_frame} (the frames of the scans and the depth images)"
            )
        return ext.matrix, str(given)
    with open_recording(path) as recording:
        buffer = recording.transforms()
    try:
        return buffer.lookup(laser_frame, camera_frame), f"{path} /tf_static"
    except InputError:
        ext = thesis_extrinsics(config)
        if not thesis_for_any_frames and (ext.parent_frame, ext.child_frame) != (laser_frame, camera_frame):
            raise InputError(
                f"{path}: no {laser_frame} -> {camera_frame} transform in /tf_static or /tf (give it with {flag} FILE)"
            ) from None
        return ext.matrix, THESIS_TRANSFORM

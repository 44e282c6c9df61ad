"""What the calibration commands read from a ROS recording: ToF frames with laser scans, amplitude images.

Read with rosbags' AnyReader (ROS 1 bag, rosbag2 directory, MCAP). Kept in one place so that it can
be swapped for the reader layer of :mod:`tofnav_cli.io` with the same results.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from tofnav_cli.core.camera import CameraModel
from tofnav_cli.core.frames import LaserScan, ToFFrame
from tofnav_cli.errors import InputError

IMAGE = "sensor_msgs/msg/Image"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
SCAN = "sensor_msgs/msg/LaserScan"
PAIR_TOLERANCE_NS = 50_000_000


@dataclass
class CalibrationTopics:
    depth: str | None = None
    amplitude: str | None = None
    camera_info: str | None = None
    laser: str | None = None


def _open(path: Path) -> Any:
    from rosbags.highlevel import AnyReader

    from tofnav_cli.io.messages import typestore

    p = Path(path)
    if not p.exists():
        raise InputError(f"{p}: recording not found")
    ros1 = p.suffix == ".bag"
    reader = AnyReader([p], default_typestore=typestore(1 if ros1 else 2))
    try:
        reader.open()
    except Exception as exc:
        raise InputError(f"{p}: not a readable ROS 1 bag, rosbag2 or MCAP recording ({exc})") from exc
    return reader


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
    raise InputError(
        f"{path}: no {what} (give it with {flag}; topics: {', '.join(sorted(topics)) or 'none'})"
    )


def _image_array(msg: Any, topic: str) -> npt.NDArray[np.float32]:
    encodings = {"32FC1": "<f4", "16UC1": "<u2", "mono16": "<u2", "mono8": "u1", "8UC1": "u1", "64FC1": "<f8"}
    if msg.encoding not in encodings:
        raise InputError(
            f"topic {topic}: image encoding {msg.encoding}, expected one of {', '.join(encodings)}"
        )
    dtype = np.dtype(encodings[msg.encoding])
    if msg.is_bigendian:
        dtype = dtype.newbyteorder(">")
    raw = np.frombuffer(np.asarray(msg.data, np.uint8).tobytes(), dtype)
    rows = raw.reshape(msg.height, msg.step // dtype.itemsize)[:, : msg.width]
    out: npt.NDArray[np.float32] = rows.astype(np.float32)
    if msg.encoding == "16UC1":
        out = np.where(out > 0, out / 1000.0, np.nan).astype(np.float32)
    return out


def _camera(msg: Any) -> CameraModel:
    k = np.asarray(getattr(msg, "k", getattr(msg, "K", None)), np.float64).reshape(3, 3)
    d = tuple(float(v) for v in np.asarray(getattr(msg, "d", getattr(msg, "D", [])), np.float64))
    return CameraModel(
        int(msg.width),
        int(msg.height),
        k[0, 0],
        k[1, 1],
        k[0, 2],
        k[1, 2],
        d or (0.0,) * 5,
        msg.distortion_model or "plumb_bob",
    )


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
        conns = [c for c in reader.connections if c.topic == chosen]
        out = []
        for conn, stamp, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            out.append((f"{chosen}@{_stamp(msg, stamp)}", _image_array(msg, chosen)))
        return out
    finally:
        reader.close()


def read_frame_scan_pairs(
    path: Path, topics: CalibrationTopics | None = None
) -> Iterator[tuple[ToFFrame, LaserScan]]:
    """ToF frames (z-depth + amplitude + camera_info) each with the laser scan nearest in time."""
    sel = topics or CalibrationTopics()
    reader = _open(path)
    try:
        depth_t = _pick(reader, IMAGE, sel.depth, hint="depth", path=path, flag="--depth-topic")
        amp_t = _pick(reader, IMAGE, sel.amplitude, hint="amplitude", path=path, flag="--amplitude-topic")
        info_t = _pick(
            reader, CAMERA_INFO, sel.camera_info, hint="camera_info", path=path, flag="--camera-info-topic"
        )
        scan_t = _pick(reader, SCAN, sel.laser, hint="scan", path=path, flag="--laser-topic")
        scans: list[LaserScan] = []
        for conn, stamp, raw in reader.messages(
            connections=[c for c in reader.connections if c.topic == scan_t]
        ):
            msg = reader.deserialize(raw, conn.msgtype)
            scans.append(
                LaserScan(
                    _stamp(msg, stamp),
                    msg.header.frame_id,
                    float(msg.angle_min),
                    float(msg.angle_increment),
                    float(msg.range_min),
                    float(msg.range_max),
                    np.asarray(msg.ranges, np.float32),
                )
            )
        if not scans:
            raise InputError(f"{path}: topic {scan_t} holds no scans")
        scan_stamps = np.array([s.stamp_ns for s in scans])
        camera: CameraModel | None = None
        depth: dict[int, tuple[npt.NDArray[np.float32], str]] = {}
        amplitude: dict[int, npt.NDArray[np.float32]] = {}
        wanted = [c for c in reader.connections if c.topic in (depth_t, amp_t, info_t)]
        index = 0
        for conn, stamp, raw in reader.messages(connections=wanted):
            msg = reader.deserialize(raw, conn.msgtype)
            t = _stamp(msg, stamp)
            if conn.topic == info_t:
                camera = _camera(msg)
            elif conn.topic == depth_t:
                depth[t] = (_image_array(msg, depth_t), msg.header.frame_id)
            else:
                amplitude[t] = _image_array(msg, amp_t)
            if camera is None:
                continue
            for ready in sorted(set(depth) & set(amplitude)):
                z, frame_id = depth.pop(ready)
                amp = amplitude.pop(ready)
                frame = ToFFrame.from_points(ready, frame_id, camera.zdepth_to_points(z), amp, None, camera)
                frame.index = index
                index += 1
                nearest = int(np.argmin(np.abs(scan_stamps - ready)))
                if abs(int(scan_stamps[nearest]) - ready) <= PAIR_TOLERANCE_NS:
                    yield frame, scans[nearest]
        if index == 0:
            raise InputError(
                f"{path}: no depth frame of {depth_t} has an amplitude image on {amp_t} and a {info_t}"
            )
    finally:
        reader.close()

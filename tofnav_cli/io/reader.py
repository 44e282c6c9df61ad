"""The one reader layer: every input (ROS 1 / ROS 2 bags, MCAP, CamCube captures) as typed frames.

``open_recording(path, topics)`` returns a :class:`Recording`; its ``frames()`` stream ToF frames one
message at a time (memory flat with the recording's length) and ``scans()``, ``odometry()`` and
``transforms()`` give the side streams. Frames of a ROS recording come from an organized or
unorganized PointCloud2, or from a depth Image paired with amplitude (and intensity) Images by stamp
and projected through CameraInfo. Explicit topic flags win; without them a depth Image with its
CameraInfo is preferred over a PointCloud2, because it carries the camera model.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections import deque
from collections.abc import Iterator
from dataclasses import asdict, dataclass
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np

from tofnav_cli.core.camera import CameraModel
from tofnav_cli.core.frames import LaserScan, Odometry, StampedTransform, ToFFrame
from tofnav_cli.core.transforms import TransformBuffer
from tofnav_cli.errors import InputError
from tofnav_cli.io import images, topics
from tofnav_cli.io.bags import BagSource
from tofnav_cli.io.camcube import CamCubeCapture, is_capture
from tofnav_cli.io.pointcloud2 import decode_pointcloud2, xyz_and_channels

PAIR_TOLERANCE_NS = 10_000_000  # depth and amplitude images of one frame: stamps within 10 ms
PAIR_BUFFER = 64  # messages kept per image role while waiting for a partner


@dataclass
class TopicSelection:
    """Explicit topic flags; None means: find the topic by its type."""

    cloud: str | None = None
    depth: str | None = None
    amplitude: str | None = None
    intensity: str | None = None
    camera_info: str | None = None
    laser: str | None = None
    odom: str | None = None

    def flags(self) -> dict[str, str | None]:
        return asdict(self)

    def any(self) -> bool:
        return any(v is not None for v in self.flags().values())


def frame_name(frame_id: str) -> str:
    """ROS 1 frame ids may start with '/'; tf2 names do not."""
    return frame_id.lstrip("/")


def header_stamp_ns(msg: Any, fallback_ns: int) -> int:
    """The header stamp in ns, or the log time when the header carries no stamp."""
    stamp = msg.header.stamp
    value = int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)
    return value if value > 0 else fallback_ns


def camera_summary(camera: CameraModel | None) -> dict[str, Any] | None:
    if camera is None:
        return None
    return {
        "width": camera.width,
        "height": camera.height,
        "fx": camera.fx,
        "fy": camera.fy,
        "cx": camera.cx,
        "cy": camera.cy,
        "distortion_model": camera.distortion_model,
        "distortion": list(camera.distortion),
    }


class Recording(ABC):
    """A recording opened for reading; a context manager."""

    path: Path
    format: str

    @property
    @abstractmethod
    def camera(self) -> CameraModel | None:
        """The camera model (CameraInfo or capture.toml), None when the recording has none."""

    @property
    @abstractmethod
    def start_ns(self) -> int:
        """Time of the first message (ns)."""

    @abstractmethod
    def info(self) -> dict[str, Any]:
        """A JSON-able summary: what ``tofnav info --json`` prints."""

    @abstractmethod
    def frames(
        self, start_ns: int | None = None, end_ns: int | None = None, max_frames: int | None = None
    ) -> Iterator[ToFFrame]:
        """ToF frames in time order, one at a time; the window is inclusive, in absolute ns."""

    @abstractmethod
    def scans(self, start_ns: int | None = None, end_ns: int | None = None) -> Iterator[LaserScan]:
        """Laser scans in time order (none when the recording has no laser)."""

    @abstractmethod
    def odometry(self, start_ns: int | None = None, end_ns: int | None = None) -> Iterator[Odometry]:
        """Odometry in time order (none when the recording has no odometry)."""

    @abstractmethod
    def transforms(self) -> TransformBuffer:
        """All /tf_static and /tf edges, plus odometry as odom -> base where /tf lacks that edge."""

    @abstractmethod
    def close(self) -> None:
        """Release the files."""

    def __enter__(self) -> Recording:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


class CamCubeRecording(Recording):
    """A raw CamCube capture directory (docs/formats.md) as a recording without side streams."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.format = "camcube"
        self.capture = CamCubeCapture(path)

    @property
    def camera(self) -> CameraModel | None:
        return self.capture.info.camera

    @property
    def start_ns(self) -> int:
        return self.capture.stamps[0] if self.capture.stamps else 0

    def info(self) -> dict[str, Any]:
        meta = self.capture.info
        stamps = self.capture.stamps
        duration = (stamps[-1] - stamps[0]) / 1e9 if len(stamps) > 1 else 0.0
        return {
            "path": str(self.path),
            "format": self.format,
            "start_ns": stamps[0] if stamps else None,
            "end_ns": stamps[-1] if stamps else None,
            "duration_s": duration,
            "message_count": len(stamps),
            "topics": [],
            "roles": dict.fromkeys(topics.ROLES),
            "ambiguous": {},
            "frame_source": "capture",
            "frame_count": len(stamps),
            "frame_rate_hz": (len(stamps) - 1) / duration if duration > 0 else None,
            "frame_size": {"width": meta.width, "height": meta.height, "organized": True},
            "frame_id": meta.frame_id,
            "frame_kind": meta.frame_kind,
            "modulation_frequency_hz": meta.modulation_frequency_hz,
            "integration_time_us": meta.integration_time_us,
            "camera_name": meta.camera_name,
            "camera": camera_summary(meta.camera),
            "tf_frames": [],
            "tf_edges": [],
            "problems": [],
        }

    def frames(
        self, start_ns: int | None = None, end_ns: int | None = None, max_frames: int | None = None
    ) -> Iterator[ToFFrame]:
        yield from self.capture.frames(start_ns, end_ns, max_frames)

    def scans(self, start_ns: int | None = None, end_ns: int | None = None) -> Iterator[LaserScan]:
        yield from ()

    def odometry(self, start_ns: int | None = None, end_ns: int | None = None) -> Iterator[Odometry]:
        yield from ()

    def transforms(self) -> TransformBuffer:
        return TransformBuffer()

    def close(self) -> None:
        """Nothing stays open between frames of a capture."""


class _Pairing:
    """Streams depth images with their amplitude / intensity partners (stamps within a tolerance)."""

    def __init__(self, partners: list[str], tolerance_ns: int) -> None:
        self.partners = partners
        self.tolerance_ns = tolerance_ns
        self.pending: deque[tuple[int, Any]] = deque()
        self.recent: dict[str, deque[tuple[int, Any]]] = {r: deque(maxlen=PAIR_BUFFER) for r in partners}
        self.latest: dict[str, int] = {}

    def match(self, role: str, stamp: int) -> Any | None:
        best = None
        best_gap = self.tolerance_ns + 1
        for other, msg in self.recent[role]:
            gap = abs(other - stamp)
            if gap < best_gap:
                best, best_gap = msg, gap
        return best

    def add(self, role: str, stamp: int, msg: Any) -> Iterator[tuple[int, Any, dict[str, Any | None]]]:
        if role == "depth":
            self.pending.append((stamp, msg))
        else:
            self.recent[role].append((stamp, msg))
            self.latest[role] = max(stamp, self.latest.get(role, stamp))
        yield from self.ready(flush=False)

    def ready(self, flush: bool) -> Iterator[tuple[int, Any, dict[str, Any | None]]]:
        while self.pending:
            stamp, depth = self.pending[0]
            found = {role: self.match(role, stamp) for role in self.partners}
            settled = all(
                found[role] is not None or self.latest.get(role, -1) > stamp + self.tolerance_ns
                for role in self.partners
            )
            if not (settled or flush or len(self.pending) > PAIR_BUFFER):
                return
            self.pending.popleft()
            yield stamp, depth, found


class RosRecording(Recording):
    """A ROS 1 bag, a rosbag2 directory, or a bare .db3 / .mcap file."""

    def __init__(self, path: Path, selection: TopicSelection | None = None) -> None:
        self.path = path
        self.source = BagSource(path)
        self.format = self.source.format
        if self.source.message_count == 0:
            self.source.close()
            raise InputError(f"{path}: the recording holds no messages")
        self.selection = selection or TopicSelection()
        self.topic_types = self.source.topic_types()
        try:
            self.roles = topics.resolve_roles(self.topic_types, self.selection.flags(), str(path))
        except InputError:
            self.source.close()
            raise
        self.pair_tolerance_ns = PAIR_TOLERANCE_NS
        self.rays = images.RayCache()
        self.unpaired_depth = 0
        self._camera: CameraModel | None = None
        self._camera_read = False
        self._transforms: TransformBuffer | None = None

    @property
    def start_ns(self) -> int:
        return self.source.start_ns

    def close(self) -> None:
        self.source.close()

    def _first(self, topic: str) -> tuple[int, Any] | None:
        for _, _, stamp, msg in self.source.messages([topic]):
            return stamp, msg
        return None

    @property
    def camera(self) -> CameraModel | None:
        if not self._camera_read:
            topic = self.roles.get("camera_info")
            if topic is not None:
                first = self._first(topic)
                if first is not None:
                    self._camera = images.camera_from_info(first[1], f"{self.path} {topic}")
            self._camera_read = True
        return self._camera

    def frame_source(self) -> str:
        """ "cloud" or "depth": where frames come from; InputError when neither can be decided."""
        flags = self.selection
        if flags.cloud is not None:
            return "cloud"
        if flags.depth is not None:
            return "depth"
        if self.roles.get("depth") is not None and self.roles.get("camera_info") is not None:
            return "depth"
        if self.roles.get("cloud") is not None:
            return "cloud"
        if "cloud" in self.roles.ambiguous:
            self.roles.require("cloud", str(self.path))
        if self.roles.get("depth") is not None or "depth" in self.roles.ambiguous:
            self.roles.require("depth", str(self.path))
            self.roles.require("camera_info", str(self.path))
        raise InputError(
            f"{self.path}: no ToF frames: no sensor_msgs/msg/PointCloud2 topic and no depth Image "
            "with CameraInfo "
            "(name them with --cloud-topic or --depth-topic and --camera-info-topic)"
        )

    def frame_topic(self) -> str:
        return self.roles.require("cloud" if self.frame_source() == "cloud" else "depth", str(self.path))

    def frames(
        self, start_ns: int | None = None, end_ns: int | None = None, max_frames: int | None = None
    ) -> Iterator[ToFFrame]:
        if max_frames is not None and max_frames <= 0:
            return
        source = self.frame_source()
        stream = (
            self._cloud_frames(start_ns, end_ns)
            if source == "cloud"
            else self._depth_frames(start_ns, end_ns)
        )
        for count, frame in enumerate(stream):
            frame.index = count
            yield frame
            if max_frames is not None and count + 1 >= max_frames:
                return

    def _cloud_frames(self, start_ns: int | None, end_ns: int | None) -> Iterator[ToFFrame]:
        topic = self.roles.require("cloud", str(self.path))
        where = f"{self.path} {topic}"
        camera = self.camera
        for _, _, logged, msg in self.source.messages([topic], start_ns, end_ns):
            cloud = decode_pointcloud2(msg, where)
            points, amplitude, intensity, valid = xyz_and_channels(cloud, where)
            organized = cloud.height > 1
            matches = (
                camera is not None
                and organized
                and (camera.height, camera.width) == (cloud.height, cloud.width)
            )
            yield ToFFrame(
                stamp_ns=header_stamp_ns(msg, logged),
                frame_id=frame_name(msg.header.frame_id),
                points=points,
                amplitude=amplitude,
                intensity=intensity,
                valid=valid,
                camera=camera if matches else None,
                organized=organized,
            )

    def _depth_frames(self, start_ns: int | None, end_ns: int | None) -> Iterator[ToFFrame]:
        path = str(self.path)
        depth_topic = self.roles.require("depth", path)
        info_topic = self.roles.require("camera_info", path)
        camera = self.camera
        if camera is None:
            raise InputError(f"{path}: {info_topic} holds no CameraInfo message")
        role_of = {depth_topic: "depth"}
        for role in ("amplitude", "intensity"):
            if role in self.roles.ambiguous and getattr(self.selection, role) is None:
                self.roles.require(role, path)
            topic = self.roles.get(role)
            if topic is not None and topic != depth_topic:
                role_of[topic] = role
        partners = [r for r in role_of.values() if r != "depth"]
        pairing = _Pairing(partners, self.pair_tolerance_ns)
        topic_of = {role: topic for topic, role in role_of.items()}
        for topic, _, logged, msg in self.source.messages(list(role_of), start_ns, end_ns):
            for stamp, depth_msg, found in pairing.add(role_of[topic], header_stamp_ns(msg, logged), msg):
                frame = self._depth_frame(
                    stamp=stamp,
                    depth_msg=depth_msg,
                    found=found,
                    camera=camera,
                    topic_of=topic_of,
                    info_topic=info_topic,
                )
                if frame is not None:
                    yield frame
        for stamp, depth_msg, found in pairing.ready(flush=True):
            frame = self._depth_frame(
                stamp=stamp,
                depth_msg=depth_msg,
                found=found,
                camera=camera,
                topic_of=topic_of,
                info_topic=info_topic,
            )
            if frame is not None:
                yield frame

    def _depth_frame(
        self,
        *,
        stamp: int,
        depth_msg: Any,
        found: dict[str, Any | None],
        camera: CameraModel,
        topic_of: dict[str, str],
        info_topic: str,
    ) -> ToFFrame | None:
        if "amplitude" in found and found["amplitude"] is None:
            self.unpaired_depth += 1  # a depth image whose amplitude image never came: no frame
            return None
        depth_topic = topic_of["depth"]
        depth = images.depth_metres(depth_msg, f"{self.path} {depth_topic}")
        images.check_size(depth, camera, f"{self.path} {depth_topic}", info_topic)
        channels: dict[str, np.ndarray[Any, np.dtype[np.float32]]] = {}
        for role in ("amplitude", "intensity"):
            msg = found.get(role)
            if msg is None:
                channels[role] = np.zeros(depth.shape, np.float32)
                continue
            where = f"{self.path} {topic_of[role]}"
            channels[role] = images.channel_image(msg, where)
            images.check_size(channels[role], camera, where, info_topic)
        valid = np.isfinite(depth)
        return ToFFrame(
            stamp_ns=stamp,
            frame_id=frame_name(depth_msg.header.frame_id),
            points=self.rays.points(camera, depth),
            amplitude=channels["amplitude"],
            intensity=channels["intensity"],
            valid=valid,
            camera=camera,
            organized=True,
        )

    def _side_topic(self, role: str) -> str | None:
        topic = self.roles.get(role)
        if topic is None and role in self.roles.ambiguous:
            self.roles.require(role, str(self.path))
        return topic

    def scans(self, start_ns: int | None = None, end_ns: int | None = None) -> Iterator[LaserScan]:
        topic = self._side_topic("laser")
        if topic is None:
            return
        for _, _, logged, msg in self.source.messages([topic], start_ns, end_ns):
            yield LaserScan(
                stamp_ns=header_stamp_ns(msg, logged),
                frame_id=frame_name(msg.header.frame_id),
                angle_min=float(msg.angle_min),
                angle_increment=float(msg.angle_increment),
                range_min=float(msg.range_min),
                range_max=float(msg.range_max),
                ranges=np.asarray(msg.ranges, dtype=np.float32),
                intensities=np.asarray(msg.intensities, dtype=np.float32),
            )

    def odometry(self, start_ns: int | None = None, end_ns: int | None = None) -> Iterator[Odometry]:
        topic = self._side_topic("odom")
        if topic is None:
            return
        for _, _, logged, msg in self.source.messages([topic], start_ns, end_ns):
            pose, twist = msg.pose.pose, msg.twist.twist
            yield Odometry(
                stamp_ns=header_stamp_ns(msg, logged),
                frame_id=frame_name(msg.header.frame_id),
                child_frame_id=frame_name(msg.child_frame_id),
                position=np.array([pose.position.x, pose.position.y, pose.position.z]),
                orientation=np.array(
                    [pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w]
                ),
                linear=np.array([twist.linear.x, twist.linear.y, twist.linear.z]),
                angular=np.array([twist.angular.x, twist.angular.y, twist.angular.z]),
            )

    def tf_messages(self) -> Iterator[tuple[str, int, list[StampedTransform]]]:
        """(topic, log time, transforms) of every TF topic, in time order."""
        for topic, _, logged, msg in self.source.messages(topics.tf_topics(self.topic_types)):
            static = topics.is_static_tf(topic)
            out = []
            for tf in msg.transforms:
                t, q = tf.transform.translation, tf.transform.rotation
                out.append(
                    StampedTransform(
                        stamp_ns=header_stamp_ns(tf, logged),
                        parent=frame_name(tf.header.frame_id),
                        child=frame_name(tf.child_frame_id),
                        translation=np.array([t.x, t.y, t.z]),
                        rotation=np.array([q.x, q.y, q.z, q.w]),
                        static=static,
                    )
                )
            yield topic, logged, out

    def transforms(self) -> TransformBuffer:
        if self._transforms is not None:
            return self._transforms
        buffer = TransformBuffer()
        for _, _, transforms in self.tf_messages():
            for tf in transforms:
                buffer.add(tf)
        children = {child for _, child, _ in buffer.edges()}
        if self.roles.get("odom") is not None:
            for odom in self.odometry():
                if odom.child_frame_id in children or not odom.frame_id or not odom.child_frame_id:
                    continue
                buffer.add(
                    StampedTransform(
                        odom.stamp_ns, odom.frame_id, odom.child_frame_id, odom.position, odom.orientation
                    )
                )
        self._transforms = buffer
        return buffer

    def info(self) -> dict[str, Any]:
        src = self.source
        duration = (src.end_ns - src.start_ns) / 1e9
        counts = src.counts()
        problems: list[str] = []
        summary: dict[str, Any] = {
            "path": str(self.path),
            "format": self.format,
            "start_ns": src.start_ns,
            "end_ns": src.end_ns,
            "duration_s": duration,
            "message_count": src.message_count,
            "topics": [
                {
                    "topic": topic,
                    "type": self.topic_types[topic],
                    "count": counts[topic],
                    "rate_hz": counts[topic] / duration if duration > 0 else None,
                }
                for topic in sorted(self.topic_types)
            ],
            "roles": dict(self.roles.topics),
            "ambiguous": dict(self.roles.ambiguous),
            "frame_source": None,
            "frame_topic": None,
            "frame_count": 0,
            "frame_size": None,
            "frame_id": None,
            "camera": None,
        }
        try:
            summary["camera"] = camera_summary(self.camera)
        except InputError as error:
            problems.append(str(error))
        try:
            source = self.frame_source()
            topic = self.frame_topic()
            summary.update(frame_source=source, frame_topic=topic, frame_count=counts[topic])
            summary.update(self._frame_size(source, topic))
        except InputError as error:
            problems.append(str(error))
        buffer = self.transforms()
        summary["tf_frames"] = buffer.frames
        summary["tf_edges"] = [{"parent": p, "child": c, "static": s} for p, c, s in buffer.edges()]
        summary["problems"] = problems
        return summary

    def _frame_size(self, source: str, topic: str) -> dict[str, Any]:
        first = self._first(topic)
        if first is None:
            return {}
        msg = first[1]
        height, width = int(msg.height), int(msg.width)
        camera = self.camera
        if source == "depth" and camera is not None and (camera.width, camera.height) != (width, height):
            raise InputError(
                f"{self.path} {topic}: image is {width}x{height}, "
                f"CameraInfo says {camera.width}x{camera.height}"
            )
        return {
            "frame_size": {"width": width, "height": height, "organized": source == "depth" or height > 1},
            "frame_id": frame_name(msg.header.frame_id),
        }


def open_recording(path: Path | str, topics: TopicSelection | None = None) -> Recording:
    """Open any input tofnav reads; InputError (naming the file) when it cannot be read."""
    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: no such file or directory")
    if is_capture(path):
        if topics is not None and topics.any():
            raise InputError(f"{path}: a CamCube capture has no topics; drop the topic flags")
        return CamCubeRecording(path)
    return RosRecording(path, topics)

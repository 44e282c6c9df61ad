"""The one reader layer: every input (ROS 1 / ROS 2 bags, MCAP, CamCube captures) as typed frames.

``open_recording(path, topics)`` returns a :class:`Recording`; its ``frames()`` stream ToF frames one
message at a time (memory flat with the recording's length) and ``scans()``, ``odometry()`` and
``transforms()`` give the side streams. ``stream()`` is one time-ordered pass over all of them as typed
events (:data:`Event`: a :class:`FrameEvent`, :class:`ScanEvent`, :class:`OdomEvent` or
:class:`TransformEvent`, each with its log time), for callers to ``match`` on. Frames of a ROS
recording come from an organized or unorganized PointCloud2, or from a depth Image paired with
amplitude (and intensity) Images by stamp and projected through CameraInfo. Explicit topic flags win;
without them a depth Image with its CameraInfo is preferred over a PointCloud2, because it carries the
camera model.
"""

from __future__ import annotations

import bisect
from abc import ABC, abstractmethod
from collections import deque
from collections.abc import Iterable, Iterator
from dataclasses import asdict, dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from tofnav_cli.core.camera import CameraModel
from tofnav_cli.core.frames import LaserScan, Odometry, StampedTransform, ToFFrame
from tofnav_cli.core.transforms import TransformBuffer
from tofnav_cli.errors import InputError
from tofnav_cli.io import images, topics
from tofnav_cli.io.bags import BagSource
from tofnav_cli.io.camcube import CamCubeCapture, is_capture
from tofnav_cli.io.damage import Damage, refuse_or_warn
from tofnav_cli.io.plausibility import ImplausibleMessage, Plausibility
from tofnav_cli.io.pointcloud2 import amplitude_field, decode_pointcloud2, xyz_and_channels
from tofnav_cli.io.tofnav_outputs import OUTPUT_PREFIX, tofnav_output

PAIR_TOLERANCE_NS = 10_000_000  # depth and amplitude images of one frame: stamps within 10 ms
PAIR_BUFFER = 64  # messages kept per image role while waiting for a partner
StreamKind = Literal["frame", "scan", "odom", "tf", "tf_static", "input"]
STREAM_KINDS: tuple[StreamKind, ...] = ("frame", "scan", "odom", "tf", "tf_static")
# asked for by name only: the messages the frames are made of, as recorded (``tofnav process --inputs copy``)
INPUT_KIND: StreamKind = "input"
FrameSource = Literal["cloud", "depth", "capture"]
FRAME_ROLES = ("cloud", "depth", "amplitude", "intensity")


@dataclass(frozen=True)
class FrameEvent:
    """A ToF frame; a frame of paired images carries the log time of the message that completed it."""

    log_ns: int
    frame: ToFFrame


@dataclass(frozen=True)
class ScanEvent:
    log_ns: int
    scan: LaserScan


@dataclass(frozen=True)
class OdomEvent:
    log_ns: int
    odometry: Odometry


@dataclass(frozen=True)
class TransformEvent:
    """The transforms of one TFMessage on /tf (``static`` False) or /tf_static."""

    log_ns: int
    topic: str
    static: bool
    transforms: tuple[StampedTransform, ...]


@dataclass(frozen=True)
class InputEvent:
    """A recorded message a frame is made of (cloud, depth, amplitude or intensity), deserialized."""

    log_ns: int
    topic: str
    msgtype: str
    message: Any


Event = FrameEvent | ScanEvent | OdomEvent | TransformEvent | InputEvent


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
    return None if camera is None else camera.to_dict()


class Recording(ABC):
    """A recording opened for reading; a context manager."""

    path: Path
    format: str

    @property
    def damage(self) -> Damage | None:
        """What was found cut or damaged and read past (None for an intact recording)."""
        return None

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
    def frame_source(self) -> FrameSource:
        """Where frames come from: "cloud" (PointCloud2), "depth" (z-depth Images) or "capture" (CamCube)."""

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
    def stream(
        self,
        kinds: Iterable[StreamKind] = STREAM_KINDS,
        start_ns: int | None = None,
        end_ns: int | None = None,
        max_frames: int | None = None,
    ) -> Iterator[Event]:
        """One time-ordered pass of the events of the kinds asked: "frame" (:class:`FrameEvent`), "scan",
        "odom", "tf" and "tf_static" (:class:`TransformEvent`, ``static`` set); stops after
        ``max_frames`` frames. Asked for, "input" (:class:`InputEvent`) gives each message a frame is made
        of before the frames it completes (a capture has none)."""

    @abstractmethod
    def transforms(self) -> TransformBuffer:
        """All /tf_static and /tf edges, plus odometry as odom -> base where /tf lacks that edge."""

    def tf_children(self) -> set[str]:
        """Child frames of the recording's own /tf messages (none for a recording without /tf)."""
        return set()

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
            "damage": None if self.damage is None else self.damage.summary(),
        }

    @property
    def damage(self) -> Damage | None:
        return self.capture.damage

    def frames(
        self, start_ns: int | None = None, end_ns: int | None = None, max_frames: int | None = None
    ) -> Iterator[ToFFrame]:
        yield from self.capture.frames(start_ns, end_ns, max_frames)

    def frame_source(self) -> FrameSource:
        return "capture"

    def stream(
        self,
        kinds: Iterable[StreamKind] = STREAM_KINDS,
        start_ns: int | None = None,
        end_ns: int | None = None,
        max_frames: int | None = None,
    ) -> Iterator[Event]:
        if "frame" in set(kinds):
            for frame in self.capture.frames(start_ns, end_ns, max_frames):
                yield FrameEvent(frame.stamp_ns, frame)

    def scans(self, start_ns: int | None = None, end_ns: int | None = None) -> Iterator[LaserScan]:
        yield from ()

    def odometry(self, start_ns: int | None = None, end_ns: int | None = None) -> Iterator[Odometry]:
        yield from ()

    def transforms(self) -> TransformBuffer:
        return TransformBuffer()

    def close(self) -> None:
        """Nothing stays open between frames of a capture."""


class _Pairing:
    """Streams depth images with their amplitude / intensity partners (stamps within a tolerance).

    Depth images of one topic come in stamp order, so once a depth image is paired, partner images
    older than its stamp minus the tolerance can pair with no later one and are dropped: holding
    dozens of whole images alive for nothing costs memory and, through the allocator, time.
    """

    def __init__(self, partners: list[str], tolerance_ns: int) -> None:
        self.partners = partners
        self.tolerance_ns = tolerance_ns
        self.pending: deque[tuple[int, Any]] = deque()
        self.recent: dict[str, deque[tuple[int, Any]]] = {r: deque(maxlen=PAIR_BUFFER) for r in partners}
        self.latest: dict[str, int] = {}
        self.newest_paired: int | None = None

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
            self._drop_stale(stamp)
            yield stamp, depth, found

    def _drop_stale(self, paired: int) -> None:
        if self.newest_paired is None or paired > self.newest_paired:
            self.newest_paired = paired
        oldest_useful = self.newest_paired - self.tolerance_ns
        for recent in self.recent.values():
            while recent and recent[0][0] < oldest_useful:
                recent.popleft()


def scan_from_message(msg: Any, logged: int) -> LaserScan:
    return LaserScan(
        stamp_ns=header_stamp_ns(msg, logged),
        frame_id=frame_name(msg.header.frame_id),
        angle_min=float(msg.angle_min),
        angle_increment=float(msg.angle_increment),
        range_min=float(msg.range_min),
        range_max=float(msg.range_max),
        ranges=np.asarray(msg.ranges, dtype=np.float32),
        intensities=np.asarray(msg.intensities, dtype=np.float32),
    )


def odometry_from_message(msg: Any, logged: int) -> Odometry:
    pose, twist = msg.pose.pose, msg.twist.twist
    q = pose.orientation
    return Odometry(
        stamp_ns=header_stamp_ns(msg, logged),
        frame_id=frame_name(msg.header.frame_id),
        child_frame_id=frame_name(msg.child_frame_id),
        position=np.array([pose.position.x, pose.position.y, pose.position.z]),
        orientation=np.array([q.x, q.y, q.z, q.w]),
        linear=np.array([twist.linear.x, twist.linear.y, twist.linear.z]),
        angular=np.array([twist.angular.x, twist.angular.y, twist.angular.z]),
    )


def transforms_from_message(msg: Any, logged: int, static: bool) -> list[StampedTransform]:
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
    return out


class _DepthStream:
    """Depth images paired with amplitude / intensity images, projected through the camera."""

    def __init__(self, recording: RosRecording, topic_of: dict[str, str], info_topic: str):
        self.recording = recording
        self.topic_of = topic_of
        self.info_topic = info_topic
        self.pairing = _Pairing([r for r in topic_of if r != "depth"], recording.pair_tolerance_ns)

    def add(self, role: str, msg: Any, logged: int) -> list[ToFFrame]:
        ready = self.pairing.add(role, header_stamp_ns(msg, logged), msg)
        return [f for f in (self._frame(*item) for item in ready) if f is not None]

    def flush(self) -> list[ToFFrame]:
        return [f for f in (self._frame(*item) for item in self.pairing.ready(flush=True)) if f is not None]

    def _frame(self, stamp: int, depth_msg: Any, found: dict[str, Any | None]) -> ToFFrame | None:
        rec = self.recording
        camera = rec.camera
        if camera is None:
            raise InputError(f"{rec.path}: {self.info_topic} holds no CameraInfo message")
        if "amplitude" in found and found["amplitude"] is None:
            rec.unpaired_depth += 1  # a depth image whose amplitude image never came: no frame
            return None
        where = f"{rec.path} {self.topic_of['depth']}"
        depth = images.depth_metres(depth_msg, where)
        images.check_size(depth, camera, where, self.info_topic)
        channels: dict[str, npt.NDArray[np.float32]] = {}
        for role in ("amplitude", "intensity"):
            msg = found.get(role)
            if msg is None:
                channels[role] = np.zeros(depth.shape, np.float32)
                continue
            where = f"{rec.path} {self.topic_of[role]}"
            channels[role] = images.channel_image(msg, where)
            images.check_size(channels[role], camera, where, self.info_topic)
        points, valid = rec.rays.points(camera, depth)
        return ToFFrame(
            stamp_ns=stamp,
            frame_id=frame_name(depth_msg.header.frame_id),
            points=points,
            amplitude=channels["amplitude"],
            intensity=channels["intensity"],
            valid=valid,
            camera=camera,
            organized=True,
            amplitude_channel="amplitude" if "amplitude" in found else "",
        )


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
        self.written_by = tofnav_output(path)
        # a processed run: the chain's outputs are no sensor topics; its frames are the input's copy
        candidates = self.topic_types
        if self.written_by is not None and self.written_by.kind == "run":
            candidates = {t: ty for t, ty in self.topic_types.items() if not t.startswith(OUTPUT_PREFIX)}
        try:
            self.roles = topics.resolve_roles(candidates, self.selection.flags(), str(path), self.topic_types)
            self.complete_frames = self._complete_frames() if self.source.damage is not None else None
            if self.source.damage is not None:
                refuse_or_warn(self.source.damage, self.complete_frames)
        except InputError:
            self.source.close()
            raise
        self.pair_tolerance_ns = PAIR_TOLERANCE_NS
        self.checks = Plausibility(path)
        self.rays = images.RayCache()
        self.unpaired_depth = 0
        self._camera: CameraModel | None = None
        self._camera_read = False
        self._transforms: TransformBuffer | None = None
        self._tf_children: set[str] = set()

    @property
    def start_ns(self) -> int:
        return self.source.start_ns

    @property
    def damage(self) -> Damage | None:
        return self.source.damage

    def _complete_frames(self) -> int | None:
        """The frame topic's complete messages (depth images with an amplitude partner), None when the
        frame topic cannot be decided."""
        try:
            topic = self.frame_topic()
            amplitude = self.roles.get("amplitude") if self.frame_source() == "depth" else None
            if amplitude is None or amplitude == topic:
                return self.source.counts().get(topic, 0)
            times = self.source.log_times([topic, amplitude])
        except InputError:
            return None
        # a cut may fall between a depth image and its partner; log times stand in for the header stamps
        partners = sorted(times[amplitude])
        return sum(_has_partner(partners, stamp, PAIR_TOLERANCE_NS) for stamp in times[topic])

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
                    self._note_camera(topic, first[1])
            self._camera_read = True
        return self._camera

    def _note_camera(self, topic: str, msg: Any) -> None:
        """The camera model from the first CameraInfo message, whichever read meets it first."""
        if not self._camera_read:
            self._camera = images.camera_from_info(msg, f"{self.path} {topic}")
            self._camera_read = True

    def _camera_topic_in_pass(self, wanted: set[str], start_ns: int | None) -> str | None:
        """The CameraInfo topic when its first message can come from the frames' own pass.

        A separate read of that first message costs a whole chunk of the file before the first frame.
        From the start of the recording the pass meets the same first message (frames that come before
        it fall back to the separate read); a pass that starts later may not.
        """
        if "frame" not in wanted or self._camera_read or start_ns is not None:
            return None
        topic = self.roles.get("camera_info")
        if topic is None or self.source.counts().get(topic, 0) == 0:
            return None
        return topic

    def frame_source(self) -> FrameSource:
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
        for event in self.stream(("frame",), start_ns, end_ns, max_frames):
            if isinstance(event, FrameEvent):
                yield event.frame

    def scans(self, start_ns: int | None = None, end_ns: int | None = None) -> Iterator[LaserScan]:
        for event in self.stream(("scan",), start_ns, end_ns):
            if isinstance(event, ScanEvent):
                yield event.scan

    def odometry(self, start_ns: int | None = None, end_ns: int | None = None) -> Iterator[Odometry]:
        for event in self.stream(("odom",), start_ns, end_ns):
            if isinstance(event, OdomEvent):
                yield event.odometry

    def transforms(self) -> TransformBuffer:
        if self._transforms is not None:
            return self._transforms
        buffer = TransformBuffer()
        odometry: list[Odometry] = []
        kinds: tuple[StreamKind, ...] = ("tf", "tf_static")
        if self.roles.get("odom") is not None:
            kinds += ("odom",)
        tf_children: set[str] = set()
        for event in self.stream(kinds):
            match event:
                case OdomEvent(odometry=odom):
                    odometry.append(odom)
                case TransformEvent(static=static, transforms=group):
                    for tf in group:
                        buffer.add(tf)
                    if not static:
                        tf_children.update(t.child for t in group)
        children = {child for _, child, _ in buffer.edges()}
        for odom in odometry:
            if odom.child_frame_id in children or not odom.frame_id or not odom.child_frame_id:
                continue
            edge = StampedTransform(odom.stamp_ns, odom.frame_id, odom.child_frame_id, odom.position, odom.orientation)
            buffer.add(edge)
        self._transforms = buffer
        self._tf_children = tf_children
        return buffer

    def tf_children(self) -> set[str]:
        """Child frames of the /tf messages, from the pass of :meth:`transforms` (no pass of its own)."""
        self.transforms()
        return set(self._tf_children)

    def stream(
        self,
        kinds: Iterable[StreamKind] = STREAM_KINDS,
        start_ns: int | None = None,
        end_ns: int | None = None,
        max_frames: int | None = None,
    ) -> Iterator[Event]:
        wanted: set[str] = set(kinds)
        unknown = wanted - {*STREAM_KINDS, INPUT_KIND}
        if unknown:
            raise ValueError(f"unknown stream kinds {sorted(unknown)}")
        if max_frames is not None and max_frames <= 0:
            return
        role_of: dict[str, str] = {}
        depth: _DepthStream | None = None
        camera_in_pass = self._camera_topic_in_pass(wanted, start_ns)
        if "frame" in wanted:
            if self.frame_source() == "cloud":
                role_of[self.roles.require("cloud", str(self.path))] = "cloud"
            else:
                depth = self._depth_stream(camera_in_pass)
                role_of.update({topic: role for role, topic in depth.topic_of.items()})
        if camera_in_pass is not None:
            role_of.setdefault(camera_in_pass, "camera_info")
        for kind, role in (("scan", "laser"), ("odom", "odom")):
            topic = self._side_topic(role) if kind in wanted else None
            if topic is not None:
                role_of.setdefault(topic, role)
        for topic in topics.tf_topics(self.topic_types):
            if ("tf_static" if topics.is_static_tf(topic) else "tf") in wanted:
                role_of.setdefault(topic, "tf")
        checks = self.checks
        try:
            yield from self._checked_stream(role_of, depth, wanted, start_ns, end_ns, max_frames, camera_in_pass)
        finally:
            checks.report()

    def _checked_stream(
        self,
        role_of: dict[str, str],
        depth: _DepthStream | None,
        wanted: set[str],
        start_ns: int | None,
        end_ns: int | None,
        max_frames: int | None,
        camera_in_pass: str | None,
    ) -> Iterator[Event]:
        checks = self.checks
        frame_topic = self.frame_topic() if "frame" in wanted else ""
        count = 0
        logged = 0
        limit_ns: int | None = None  # after the last frame: side messages up to its time, then stop
        first_only = () if camera_in_pass is None else (camera_in_pass,)

        def undecodable(topic: str, reason: str) -> None:
            checks.flag(topic, "bytes that do not decode", reason)

        messages = self.source.messages(list(role_of), start_ns, end_ns, first_only, undecodable)
        for topic, msgtype, stamp, msg in messages:
            role = role_of[topic]
            if role == "camera_info":
                self._note_camera(topic, msg)
                continue
            logged = stamp
            if limit_ns is not None and logged > limit_ns:
                return
            if role in FRAME_ROLES:
                if limit_ns is not None:
                    continue
                try:
                    if role != "cloud":
                        checks.same(topic, "encoding", str(msg.encoding))
                    if role == "cloud":
                        frames = [self._cloud_frame(msg, logged, topic)]
                    else:
                        frames = depth.add(role, msg, logged) if depth is not None else []
                except ImplausibleMessage as error:
                    checks.flag(topic, error.problem, str(error).removeprefix(f"{self.path} {topic}: "))
                    continue
                if INPUT_KIND in wanted:
                    yield InputEvent(logged, topic, msgtype, msg)
                for frame in frames:
                    checks.stamp(frame_topic, frame.stamp_ns)
                    frame.index = count
                    yield FrameEvent(logged, frame)
                    count += 1
                    if max_frames is not None and count >= max_frames:
                        if wanted == {"frame"}:
                            return
                        limit_ns = logged
                        break
            elif role == "laser":
                scan = scan_from_message(msg, logged)
                checks.stamp(topic, scan.stamp_ns)
                yield ScanEvent(logged, scan)
            elif role == "odom":
                odom = odometry_from_message(msg, logged)
                if checks.odometry(topic, odom):
                    yield OdomEvent(logged, odom)
            else:
                static = topics.is_static_tf(topic)
                edges = checks.transforms(topic, transforms_from_message(msg, logged, static))
                yield TransformEvent(logged, topic, static, tuple(edges))
        if depth is not None and limit_ns is None:
            for frame in depth.flush():
                checks.stamp(frame_topic, frame.stamp_ns)
                frame.index = count
                yield FrameEvent(logged, frame)
                count += 1
                if max_frames is not None and count >= max_frames:
                    return

    def _cloud_frame(self, msg: Any, logged: int, topic: str) -> ToFFrame:
        where = f"{self.path} {topic}"
        cloud = decode_pointcloud2(msg, where)
        points, amplitude, intensity, valid = xyz_and_channels(cloud, where)
        organized = cloud.height > 1
        camera = self.camera
        matches = camera is not None and organized and (camera.height, camera.width) == (cloud.height, cloud.width)
        return ToFFrame(
            stamp_ns=header_stamp_ns(msg, logged),
            frame_id=frame_name(msg.header.frame_id),
            points=points,
            amplitude=amplitude,
            intensity=intensity,
            valid=valid,
            camera=camera if matches else None,
            organized=organized,
            amplitude_channel=amplitude_field(cloud),
        )

    def _depth_stream(self, camera_in_pass: str | None) -> _DepthStream:
        path = str(self.path)
        depth_topic = self.roles.require("depth", path)
        info_topic = self.roles.require("camera_info", path)
        if info_topic != camera_in_pass and self.camera is None:
            raise InputError(f"{path}: {info_topic} holds no CameraInfo message")
        topic_of = {"depth": depth_topic}
        for role in ("amplitude", "intensity"):
            if role in self.roles.ambiguous:
                self.roles.require(role, path)
            topic = self.roles.get(role)
            if topic is not None and topic != depth_topic:
                topic_of[role] = topic
        return _DepthStream(self, topic_of, info_topic)

    def _side_topic(self, role: str) -> str | None:
        topic = self.roles.get(role)
        if topic is None and role in self.roles.ambiguous:
            self.roles.require(role, str(self.path))
        return topic

    def info(self) -> dict[str, Any]:
        src = self.source
        duration = (src.end_ns - src.start_ns) / 1e9
        counts = src.counts()
        spans = src.topic_spans()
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
                    "rate_hz": _rate(counts[topic], spans.get(topic)),
                }
                for topic in sorted(self.topic_types)
            ],
            "roles": dict(self.roles.topics),
            "ambiguous": dict(self.roles.ambiguous),
            "written_by": None if self.written_by is None else self.written_by.describe(),
            "frame_source": None,
            "frame_topic": None,
            "frame_count": 0,
            "frame_size": None,
            "frame_id": None,
            "camera": None,
        }
        frames_elsewhere = (
            self.written_by is not None
            and self.written_by.kind == "run"
            and self.roles.topics.get("cloud") is None
            and self.roles.topics.get("depth") is None
        )
        if frames_elsewhere:
            # a run written with --inputs none: its frames are in its input, which is no problem
            summary["note"] = "its frames stay in its input (written with --inputs none)"
        else:
            self._frame_info(summary, counts, problems)
        buffer = self.transforms()
        summary["tf_frames"] = buffer.frames
        summary["tf_edges"] = [{"parent": p, "child": c, "static": s} for p, c, s in buffer.edges()]
        summary["problems"] = problems
        summary["damage"] = None if self.damage is None else self.damage.summary()
        return summary

    def _frame_info(self, summary: dict[str, Any], counts: dict[str, int], problems: list[str]) -> None:
        try:
            summary["camera"] = camera_summary(self.camera)
        except InputError as error:
            problems.append(str(error))
        try:
            source = self.frame_source()
            topic = self.frame_topic()
            frames = counts[topic] if self.complete_frames is None else self.complete_frames
            summary.update(frame_source=source, frame_topic=topic, frame_count=frames)
            summary.update(self._frame_size(source, topic))
        except InputError as error:
            problems.append(str(error))

    def _frame_size(self, source: str, topic: str) -> dict[str, Any]:
        first = self._first(topic)
        if first is None:
            return {}
        msg = first[1]
        height, width = int(msg.height), int(msg.width)
        camera = self.camera
        if source == "depth" and camera is not None and (camera.width, camera.height) != (width, height):
            raise InputError(
                f"{self.path} {topic}: image is {width}x{height}, CameraInfo says {camera.width}x{camera.height}"
            )
        return {
            "frame_size": {"width": width, "height": height, "organized": source == "depth" or height > 1},
            "frame_id": frame_name(msg.header.frame_id),
        }


def _has_partner(stamps: list[int], stamp: int, tolerance_ns: int) -> bool:
    """Whether the sorted ``stamps`` hold one within ``tolerance_ns`` of ``stamp``."""
    at = bisect.bisect_left(stamps, stamp - tolerance_ns)
    return at < len(stamps) and stamps[at] <= stamp + tolerance_ns


def _rate(count: int, span: tuple[int, int] | None) -> float | None:
    """Messages per second between a topic's first and last message (None for fewer than two)."""
    if span is None or count < 2 or span[1] <= span[0]:
        return None
    return (count - 1) / ((span[1] - span[0]) / 1e9)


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

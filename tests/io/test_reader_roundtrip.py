"""Every input kind written with rosbags' own writers, read back through open_recording, pixel by pixel."""

import struct
from pathlib import Path

import numpy as np
import pytest

from tests.io.bagfactory import CAMERA, KINDS, image, pointcloud, write_bag
from tofnav_cli.core.camera import CameraModel
from tofnav_cli.core.frames import LaserScan, Odometry, StampedTransform
from tofnav_cli.core.tof import unambiguous_range_m
from tofnav_cli.errors import InputError
from tofnav_cli.io.camcube import CamCubeWriter, CaptureInfo
from tofnav_cli.io.reader import TopicSelection, open_recording

H, W = CAMERA.height, CAMERA.width
T0 = 1_700_000_000_000_000_000
STEP = 50_000_000
# an organized cloud with the fields out of order and 4 bytes of padding: amplitude z pad x y intensity
LAYOUT = [("amplitude", 0, 7, 1), ("z", 4, 7, 1), ("x", 12, 7, 1), ("y", 16, 7, 1), ("intensity", 20, 7, 1)]


def cloud_arrays(i: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(i)
    xyz = rng.uniform(-1, 1, (H, W, 3)).astype(np.float32)
    xyz[..., 2] += 2.0
    xyz[0, 0] = np.nan
    return {
        "x": xyz[..., 0],
        "y": xyz[..., 1],
        "z": xyz[..., 2],
        "amplitude": rng.uniform(0, 900, (H, W)).astype(np.float32),
        "intensity": rng.uniform(0, 50, (H, W)).astype(np.float32),
    }


def cloud_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    buf = bytearray(24 * H * W)
    for p in range(H * W):
        for name, offset, _, _ in LAYOUT:
            struct.pack_into("<f", buf, 24 * p + offset, float(arrays[name].reshape(-1)[p]))
    return bytes(buf)


def side_messages(msgs, i: int) -> list:
    t = T0 + i * STEP
    scan = LaserScan(
        t,
        "front_laser",
        -1.0,
        0.5,
        0.1,
        20.0,
        np.array([1, 2, np.inf, 4, 5], np.float32),
        np.arange(5, dtype=np.float32),
    )
    odom = Odometry(t, "odom", "base_footprint", np.array([0.1 * i, 0, 0]), np.array([0, 0, 0, 1.0]))
    return [
        ("/scan", "sensor_msgs/msg/LaserScan", msgs.laser_scan(scan), t),
        ("/odom", "nav_msgs/msg/Odometry", msgs.odometry(odom), t),
    ]


def build_cloud(msgs) -> list:
    out = []
    static = StampedTransform(T0, "base_link", "camera", np.array([0.1, 0, 0.3]), np.array([0, 0, 0, 1.0]), True)
    out.append(("/tf_static", "tf2_msgs/msg/TFMessage", msgs.tf_message([static]), T0))
    for i in range(3):
        t = T0 + i * STEP
        out.append(
            (
                "/cam/points",
                "sensor_msgs/msg/PointCloud2",
                pointcloud(msgs, t, LAYOUT, cloud_bytes(cloud_arrays(i)), H, W, 24),
                t,
            )
        )
        out.extend(side_messages(msgs, i))
    return out


@pytest.mark.parametrize("kind", KINDS)
def test_cloud_recordings_of_every_kind(tmp_path: Path, kind: str) -> None:
    path = write_bag(tmp_path, kind, build_cloud)
    with open_recording(path) as rec:
        assert rec.format == {"db3": "ros2", "mcap": "mcap"}.get(kind, kind.split("-", maxsplit=1)[0])
        frames = list(rec.frames())
        assert [f.stamp_ns for f in frames] == [T0 + i * STEP for i in range(3)]
        for i, frame in enumerate(frames):
            ref = cloud_arrays(i)
            expected = np.stack([ref["x"], ref["y"], ref["z"]], axis=2)
            assert frame.points.dtype == np.float32 and frame.points.shape == (H, W, 3)
            assert np.array_equal(frame.points, expected, equal_nan=True)
            assert frame.valid.sum() == H * W - 1 and not frame.valid[0, 0]
            assert np.array_equal(frame.amplitude, ref["amplitude"])
            assert np.array_equal(frame.intensity, ref["intensity"])
            assert frame.organized and frame.frame_id == "camera" and frame.index == i
        scans = list(rec.scans())
        assert len(scans) == 3 and np.array_equal(scans[0].ranges, [1, 2, np.inf, 4, 5])
        assert scans[1].angle_increment == 0.5 and scans[2].frame_id == "front_laser"
        odom = list(rec.odometry())
        assert [o.position[0] for o in odom] == pytest.approx([0.0, 0.1, 0.2])
        tf = rec.transforms()
        assert tf.lookup("base_link", "camera")[:3, 3] == pytest.approx([0.1, 0, 0.3])
        # odometry supplies odom -> base_footprint because /tf has no such edge; interpolated between stamps
        assert tf.lookup("odom", "base_footprint", T0 + STEP + STEP // 2)[0, 3] == pytest.approx(0.15)
        assert rec.tf_children() == set()  # the odometry edge is not a /tf message
        assert len(list(rec.frames(start_ns=T0 + STEP, max_frames=1))) == 1
        assert [f.stamp_ns for f in rec.frames(start_ns=T0 + STEP)] == [T0 + STEP, T0 + 2 * STEP]


def test_tf_children_come_from_the_dynamic_tf_messages(tmp_path: Path) -> None:
    def build(msgs) -> list:
        out = build_cloud(msgs)
        for i in range(3):
            t = T0 + i * STEP
            wheel = StampedTransform(t, "base_link", "wheel", np.array([0, 0.2, 0]), np.array([0, 0, 0, 1.0]))
            out.append(("/tf", "tf2_msgs/msg/TFMessage", msgs.tf_message([wheel]), t))
        return out

    with open_recording(write_bag(tmp_path, "mcap", build)) as rec:
        assert rec.tf_children() == {"wheel"}  # not camera (/tf_static), not base_footprint (odometry)
        assert rec.transforms().lookup("base_link", "wheel", T0 + STEP)[1, 3] == pytest.approx(0.2)


def build_depth(encoding: str):
    def build(msgs) -> list:
        out = [("/camcube/camera_info", "sensor_msgs/msg/CameraInfo", msgs.camera_info(T0, "camera", CAMERA), T0)]
        for i in range(4):
            t = T0 + i * STEP
            depth = depth_metres(i)
            raw = np.nan_to_num(depth * 1000, nan=0).round().astype(np.uint16) if encoding == "16UC1" else depth
            out.append(("/camcube/depth", "sensor_msgs/msg/Image", image(msgs, t, raw, encoding), t))
            if i != 2:  # frame 2 has no amplitude image: it is dropped
                amp = np.arange(H * W, dtype=np.uint16).reshape(H, W) * 10 + i
                out.append(
                    (
                        "/camcube/amplitude",
                        "sensor_msgs/msg/Image",
                        image(msgs, t + 2_000_000, amp, "mono16"),
                        t + 3_000_000,
                    )
                )
            inten = np.full((H, W), 5.0 + i, np.float32)
            out.append(("/camcube/intensity", "sensor_msgs/msg/Image", image(msgs, t, inten, "32FC1"), t + 1))
        return out

    return build


def depth_metres(i: int) -> np.ndarray:
    depth = (1.0 + 0.25 * np.arange(H * W, dtype=np.float32).reshape(H, W) / 7 + 0.5 * i).astype(np.float32)
    depth = (np.round(depth * 1000) / 1000).astype(np.float32)  # exact in millimetres
    depth[1, 2] = np.nan
    return depth


@pytest.mark.parametrize("kind", ["ros1-lz4", "ros2-sqlite3", "mcap", "db3"])
@pytest.mark.parametrize("encoding", ["32FC1", "16UC1"])
def test_depth_amplitude_camera_info(tmp_path: Path, kind: str, encoding: str) -> None:
    path = write_bag(tmp_path, kind, build_depth(encoding))
    with open_recording(path) as rec:
        assert rec.camera == CAMERA
        frames = list(rec.frames())
        assert [f.stamp_ns for f in frames] == [T0, T0 + STEP, T0 + 3 * STEP]
        assert rec.unpaired_depth == 1
        for frame, i in zip(frames, [0, 1, 3], strict=True):
            depth = depth_metres(i)
            expected = CAMERA.zdepth_to_points(depth)  # the camera model's own projection
            assert np.allclose(frame.points, expected, rtol=1e-6, atol=1e-6, equal_nan=True)
            assert np.allclose(frame.points[..., 2], depth, rtol=1e-6, equal_nan=True)
            assert frame.valid.tolist() == np.isfinite(depth).tolist()
            assert np.array_equal(frame.amplitude, np.arange(H * W).reshape(H, W) * 10.0 + i)
            assert np.array_equal(frame.intensity, np.full((H, W), 5.0 + i))
            assert frame.camera == CAMERA


def test_flags_choose_between_candidates(tmp_path: Path) -> None:
    def build(msgs) -> list:
        out = build_cloud(msgs)
        extra = pointcloud(msgs, T0, LAYOUT, cloud_bytes(cloud_arrays(7)), H, W, 24, frame_id="other")
        return [*out, ("/other/points", "sensor_msgs/msg/PointCloud2", extra, T0 + 1)]

    path = write_bag(tmp_path, "mcap", build)
    with open_recording(path) as rec:
        assert rec.info()["ambiguous"] == {"cloud": ["/cam/points", "/other/points"]}
        with pytest.raises(InputError, match="--cloud-topic"):
            next(rec.frames())
    with open_recording(path, TopicSelection(cloud="/other/points")) as rec:
        frames = list(rec.frames())
        assert len(frames) == 1 and frames[0].frame_id == "other"


def camcube(tmp_path: Path, kind: str) -> tuple[Path, list[np.ndarray]]:
    cam = CameraModel(5, 4, 4.0, 4.0, 2.0, 1.5, (-0.2, 0.05, 0.0, 0.0, 0.0))
    info = CaptureInfo(5, 4, 20e6, 800.0, kind, cam)
    rng = np.random.default_rng(3)
    truth = []
    with CamCubeWriter(tmp_path / "cap", info) as writer:
        for i in range(2):
            dist = rng.uniform(0.5, 7.0, (4, 5)).astype(np.float32)
            truth.append(dist)
            if kind == "distance":
                writer.write_distance(T0 + i, dist, np.full((4, 5), 300.0), np.full((4, 5), 40.0))
            else:
                phase = dist / unambiguous_range_m(20e6) * 2 * np.pi
                m = [1000 + 250 * np.sin(phase + k * np.pi / 2) for k in range(4)]
                writer.write_phase(T0 + i, *m)
    return tmp_path / "cap", truth


@pytest.mark.parametrize("kind", ["distance", "phase"])
def test_camcube_capture(tmp_path: Path, kind: str) -> None:
    path, truth = camcube(tmp_path, kind)
    with open_recording(path) as rec:
        assert rec.format == "camcube" and rec.info()["frame_kind"] == kind
        frames = list(rec.frames())
        assert len(frames) == 2
        for frame, dist in zip(frames, truth, strict=True):
            assert np.allclose(np.linalg.norm(frame.points, axis=2), dist, rtol=1e-4)
            assert np.allclose(frame.points, rec.camera.radial_to_points(dist), rtol=1e-4, atol=1e-5)
            assert np.allclose(frame.amplitude, 300.0 if kind == "distance" else 250.0, rtol=1e-4)
            assert np.allclose(frame.intensity, 40.0 if kind == "distance" else 1000.0, rtol=1e-4)

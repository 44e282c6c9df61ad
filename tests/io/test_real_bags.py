"""The two real recordings in tests/data (SOURCES.md): topics, types, counts, and decoded values."""

import struct
from pathlib import Path

import numpy as np
from rosbags.highlevel import AnyReader

from tofnav_cli.io.reader import open_recording

DATA = Path(__file__).resolve().parents[1] / "data"
EMBAG = DATA / "embag_test.bag"
ROS_NUMPY = DATA / "ros_numpy_test.bag"


def raw_messages(path: Path, topic: str) -> list:
    with AnyReader([path]) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        return [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(connections=conns)]


def test_info_of_the_lidar_bag() -> None:
    with open_recording(EMBAG) as rec:
        info = rec.info()
    assert info["format"] == "ros1"
    assert {(t["topic"], t["type"], t["count"]) for t in info["topics"]} == {
        ("/luminar_pointcloud", "sensor_msgs/msg/PointCloud2", 5),
        ("/base_scan", "sensor_msgs/msg/LaserScan", 5),
        ("/base_pose_ground_truth", "nav_msgs/msg/Odometry", 5),
    }
    assert info["roles"]["cloud"] == "/luminar_pointcloud"
    assert info["roles"]["laser"] == "/base_scan" and info["roles"]["odom"] == "/base_pose_ground_truth"
    assert info["frame_size"] == {"width": 35707, "height": 1, "organized": False}


def test_info_of_the_ros_numpy_bag() -> None:
    with open_recording(ROS_NUMPY) as rec:
        info = rec.info()
    assert {(t["topic"], t["type"], t["count"]) for t in info["topics"]} == {
        ("/image", "sensor_msgs/msg/Image", 1),
        ("/pointcloud", "sensor_msgs/msg/PointCloud2", 1),
        ("/occupancygrid", "nav_msgs/msg/OccupancyGrid", 1),
        ("/vector3", "geometry_msgs/msg/Vector3", 1),
        ("/point", "geometry_msgs/msg/Point", 1),
        ("/quaternion", "geometry_msgs/msg/Quaternion", 1),
        ("/transform", "geometry_msgs/msg/Transform", 1),
        ("/pose", "geometry_msgs/msg/Pose", 1),
        ("/compressedimage", "sensor_msgs/msg/CompressedImage", 1),
    }
    assert info["roles"]["cloud"] == "/pointcloud" and info["roles"]["depth"] is None


def test_padded_lidar_cloud_decodes_to_the_recorded_values() -> None:
    msgs = raw_messages(EMBAG, "/luminar_pointcloud")
    with open_recording(EMBAG) as rec:
        frames = list(rec.frames())
    assert len(frames) == 5
    for msg, frame in zip(msgs, frames, strict=True):
        # x y z at 0 4 8, padding 12..15, intensity at 16, point_step 32: an explicit dtype
        dtype = np.dtype(
            {
                "names": ["x", "y", "z", "intensity"],
                "formats": ["<f4"] * 4,
                "offsets": [0, 4, 8, 16],
                "itemsize": 32,
            }
        )
        ref = np.frombuffer(msg.data.tobytes(), dtype=dtype)
        assert frame.points.shape == (1, msg.width, 3) and not frame.organized
        finite = np.isfinite(ref["x"]) & np.isfinite(ref["y"]) & np.isfinite(ref["z"])
        assert np.array_equal(frame.valid[0], finite & ((ref["x"] != 0) | (ref["y"] != 0) | (ref["z"] != 0)))
        assert np.array_equal(frame.points[0, :, 0][frame.valid[0]], ref["x"][frame.valid[0]])
        assert np.array_equal(frame.points[0, :, 2][frame.valid[0]], ref["z"][frame.valid[0]])
        assert np.array_equal(frame.amplitude[0], ref["intensity"])
        assert frame.stamp_ns == msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        assert frame.frame_id == "luminar_lidar"
    # one point checked byte by byte with struct
    raw = msgs[2].data.tobytes()
    x, y, z = struct.unpack_from("<3f", raw, 32 * 1234)
    (intensity,) = struct.unpack_from("<f", raw, 32 * 1234 + 16)
    assert frames[2].points[0, 1234].tolist() == [x, y, z] and frames[2].amplitude[0, 1234] == intensity


def test_unaligned_15_byte_cloud_decodes_to_the_recorded_values() -> None:
    (msg,) = raw_messages(ROS_NUMPY, "/pointcloud")
    assert msg.point_step == 15
    raw = msg.data.tobytes()
    expected = np.array([struct.unpack_from("<3f", raw, 15 * i) for i in range(msg.width)], dtype=np.float32)
    with open_recording(ROS_NUMPY) as rec:
        (frame,) = list(rec.frames())
    assert frame.points.shape == (1, 100, 3)
    assert np.array_equal(frame.points[0], expected)
    assert frame.valid.all() and frame.frame_id == ""
    assert not frame.amplitude.any()  # r g b are no amplitude


def test_side_streams_of_the_lidar_bag() -> None:
    with open_recording(EMBAG) as rec:
        scans = list(rec.scans())
        odom = list(rec.odometry())
    assert len(scans) == 5 and all(s.ranges.size == 90 for s in scans)
    assert len(odom) == 5 and odom[0].frame_id == "odom"

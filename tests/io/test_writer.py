from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader

from tofnav_cli.core.camera import CameraModel
from tofnav_cli.core.frames import StampedTransform
from tofnav_cli.io.writer import RecordingWriter, output_format_for

CAM = CameraModel(4, 3, 2.0, 2.0, 1.5, 1.0)


def write_sample(path: str) -> None:
    with RecordingWriter(path, metadata={"tofnav_version": "test"}) as out:
        pts = CAM.radial_to_points(np.arange(1, 13, dtype=np.float64).reshape(3, 4))
        fields = {"x": pts[..., 0], "y": pts[..., 1], "z": pts[..., 2], "amplitude": np.full((3, 4), 7.0)}
        for i in range(3):
            out.write("/tof/points", "sensor_msgs/msg/PointCloud2", out.msgs.pointcloud2(i, "camera", fields, 3, 4), i)
        tf = StampedTransform(0, "base_link", "camera", np.array([0.1, 0, 0.3]), np.array([0, 0, 0, 1.0]), True)
        out.write("/tf_static", "tf2_msgs/msg/TFMessage", out.msgs.tf_message([tf]), 0)


@pytest.mark.parametrize("name", ["out.mcap", "out.bag", "out/"])
def test_round_trip_through_rosbags(tmp_path: Path, name: str) -> None:
    target = f"{tmp_path}/{name}"
    write_sample(target)
    with AnyReader([Path(target.rstrip("/"))]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        assert counts == {"/tof/points": 3, "/tf_static": 1}
        conn = next(c for c in reader.connections if c.topic == "/tof/points")
        _, _, raw = next(reader.messages(connections=[conn]))
        msg = reader.deserialize(raw, conn.msgtype)
        z = np.frombuffer(msg.data, dtype="<f4").reshape(3, 4, 4)[..., 2]
        assert np.allclose(
            np.linalg.norm(np.frombuffer(msg.data, "<f4").reshape(12, 4)[:, :3], axis=1), np.arange(1, 13)
        )
        assert (z > 0).all()
    assert [p.name for p in tmp_path.iterdir()] == [name.rstrip("/")]


def test_mcap_readable_by_mcap_library(tmp_path: Path) -> None:
    target = tmp_path / "out.mcap"
    write_sample(str(target))
    with target.open("rb") as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        decoded = [(ch.topic, m) for _, ch, _, m in reader.iter_decoded_messages()]
        assert [t for t, _ in decoded].count("/tof/points") == 3
        assert dict(decoded)["/tf_static"].transforms[0].child_frame_id == "camera"
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        assert meta["tofnav"]["tofnav_version"] == "test"
        summary = reader.get_summary()
        assert summary is not None
        assert {c.compression for c in summary.chunk_indexes} == {"lz4"}  # DEFAULT_COMPRESSION


def test_failed_write_leaves_nothing(tmp_path: Path) -> None:
    target = tmp_path / "out.mcap"
    with pytest.raises(RuntimeError), RecordingWriter(target) as out:
        out.write("/x", "std_msgs/msg/String", out.msgs.store.types["std_msgs/msg/String"](data="a"), 0)
        raise RuntimeError("interrupted")
    assert list(tmp_path.iterdir()) == []


def test_output_format_by_name() -> None:
    assert output_format_for("a.bag") == "ros1"
    assert output_format_for("dir/") == "ros2"
    assert output_format_for("a.mcap") == "mcap"


def test_batched_messages_keep_their_order_across_new_topics(tmp_path: Path) -> None:
    from tofnav_cli.io.writer import BATCH_MESSAGES

    target = tmp_path / "order.mcap"
    written = []
    with RecordingWriter(target) as out:
        for i in range(3 * BATCH_MESSAGES + 5):
            topic = f"/t{i % 3}" if i < BATCH_MESSAGES else f"/t{i % 5}"  # topics that start mid-batch
            scan_grid = out.msgs.occupancy_grid(i, "odom", np.full((2, 2), i % 100, np.int8), 0.1, (0.0, 0.0))
            out.write(topic, "nav_msgs/msg/OccupancyGrid", scan_grid, i)
            written.append((topic, i))
    with target.open("rb") as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        got = [
            (ch.topic, m.log_time, int(d.data[0])) for _, ch, m, d in reader.iter_decoded_messages(log_time_order=False)
        ]
    assert [(t, s) for t, s, _ in got] == written
    assert [v for _, s, v in got] == [s % 100 for _, s in written]

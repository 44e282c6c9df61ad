"""tofnav info and tofnav ingest through typer's CliRunner; the output read by two independent readers."""

import json
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from typer.testing import CliRunner

from tests.io.bagfactory import CAMERA, write_bag
from tests.io.test_reader_roundtrip import STEP, T0, build_cloud, build_depth, cloud_arrays, depth_metres
from tofnav_cli.cli.app import app

runner = CliRunner()
DATA = Path(__file__).resolve().parents[1] / "data"


def test_info_json_of_a_real_bag() -> None:
    result = runner.invoke(app, ["info", str(DATA / "embag_test.bag"), "--json"])
    assert result.exit_code == 0, result.output
    info = json.loads(result.stdout)
    assert {t["topic"]: t["count"] for t in info["topics"]} == {
        "/luminar_pointcloud": 5,
        "/base_scan": 5,
        "/base_pose_ground_truth": 5,
    }
    assert info["roles"]["cloud"] == "/luminar_pointcloud"


def test_info_table_names_roles_and_tf(tmp_path: Path) -> None:
    path = write_bag(tmp_path, "ros1-lz4", build_cloud)
    result = runner.invoke(app, ["info", str(path)])
    assert result.exit_code == 0, result.output
    for text in ("/cam/points", "cloud", "/scan", "laser", "base_link", "camera", "static", "odom"):
        assert text in result.stdout


def read_mcap(path: Path) -> tuple[dict[str, list], dict]:
    with path.open("rb") as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        topics: dict[str, list] = {}
        for _, channel, message, decoded in reader.iter_decoded_messages():
            topics.setdefault(channel.topic, []).append((message.log_time, decoded))
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
    return topics, meta


def test_ingest_depth_recording_read_back_by_mcap_and_rosbags(tmp_path: Path) -> None:
    src = write_bag(tmp_path, "ros2-sqlite3", build_depth("32FC1"))
    out = tmp_path / "out.mcap"
    result = runner.invoke(app, ["ingest", str(src), "-o", str(out), "--json"])
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)
    assert summary["frames"] == 3 and summary["topics"]["/tof/points"] == 3

    topics, meta = read_mcap(out)
    assert set(topics) == {"/tof/points", "/tof/camera_info"}
    assert meta["tofnav"]["input"] == str(src) and meta["tofnav"]["input_digest"].startswith("sha256:")
    assert "configuration" in meta["tofnav"]
    cloud = topics["/tof/points"][1][1]
    assert [f.name for f in cloud.fields] == ["x", "y", "z", "amplitude", "intensity"]
    assert {f.datatype for f in cloud.fields} == {7} and (cloud.height, cloud.width) == (
        CAMERA.height,
        CAMERA.width,
    )
    values = np.frombuffer(bytes(cloud.data), "<f4").reshape(CAMERA.height, CAMERA.width, 5)
    assert np.allclose(values[..., :3], CAMERA.zdepth_to_points(depth_metres(1)), atol=1e-6, equal_nan=True)
    assert np.array_equal(values[..., 3], np.arange(CAMERA.height * CAMERA.width).reshape(CAMERA.height, -1) * 10.0 + 1)
    info = topics["/tof/camera_info"][0][1]
    assert list(info.d) == pytest.approx(list(CAMERA.distortion)) and info.k[0] == CAMERA.fx

    with AnyReader([out]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        assert counts == {"/tof/points": 3, "/tof/camera_info": 3}
        conn = next(c for c in reader.connections if c.topic == "/tof/points")
        stamps = []
        for _, _, raw in reader.messages(connections=[conn]):
            msg = reader.deserialize(raw, conn.msgtype)
            stamps.append(msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec)
        assert stamps == [T0, T0 + STEP, T0 + 3 * STEP]


def test_ingest_cloud_recording_passes_side_streams_and_window(tmp_path: Path) -> None:
    src = write_bag(tmp_path, "ros1-bz2", build_cloud)
    out = tmp_path / "out.mcap"
    result = runner.invoke(app, ["ingest", str(src), "-o", str(out), "--start", "0.04", "--max-frames", "1"])
    assert result.exit_code == 0, result.output
    assert str(out) in result.stdout
    topics, _ = read_mcap(out)
    assert len(topics["/tof/points"]) == 1 and "/tof/camera_info" not in topics
    assert len(topics["/tf_static"]) == 1
    assert topics["/tf_static"][0][1].transforms[0].child_frame_id == "camera"
    assert topics["/scan"][0][1].header.stamp.nanosec == (T0 + STEP) % 10**9
    cloud = topics["/tof/points"][0][1]
    values = np.frombuffer(bytes(cloud.data), "<f4").reshape(-1, 5)
    ref = cloud_arrays(1)
    assert np.array_equal(values[:, 0], ref["x"].reshape(-1), equal_nan=True)
    assert np.array_equal(values[:, 4], ref["intensity"].reshape(-1))


def test_ingest_real_bag_to_rosbag2_directory(tmp_path: Path) -> None:
    out = tmp_path / "norm"
    result = runner.invoke(app, ["ingest", str(DATA / "embag_test.bag"), "-o", f"{out}/"])
    assert result.exit_code == 0, result.output
    with AnyReader([out]) as reader:
        assert {c.topic: c.msgcount for c in reader.connections} == {"/tof/points": 5, "/scan": 5, "/odom": 5}


def test_ingest_camcube_capture(tmp_path: Path) -> None:
    from tests.io.test_reader_roundtrip import camcube

    cap, truth = camcube(tmp_path, "phase")
    out = tmp_path / "cap.mcap"
    result = runner.invoke(app, ["ingest", str(cap), "-o", str(out)])
    assert result.exit_code == 0, result.output
    topics, _ = read_mcap(out)
    assert len(topics["/tof/points"]) == 2 and len(topics["/tof/camera_info"]) == 2
    values = np.frombuffer(bytes(topics["/tof/points"][0][1].data), "<f4").reshape(4, 5, 5)
    assert np.allclose(np.linalg.norm(values[..., :3], axis=2), truth[0], rtol=1e-4)


def test_ingest_times_since_the_start_or_absolute(tmp_path: Path) -> None:
    src = write_bag(tmp_path, "ros1-bz2", build_cloud)
    stamps = []
    for k, start in enumerate(("0.04", f"@{(T0 + STEP) / 1e9:.9f}")):
        out = tmp_path / f"out{k}.mcap"
        result = runner.invoke(app, ["ingest", str(src), "-o", str(out), "--start", start, "--max-frames", "1"])
        assert result.exit_code == 0, result.output
        topics, _ = read_mcap(out)
        stamp = topics["/tof/points"][0][1].header.stamp
        stamps.append(stamp.sec * 10**9 + stamp.nanosec)
    assert stamps[0] == stamps[1] == T0 + STEP  # both forms name the same message
    out = tmp_path / "none.mcap"
    result = runner.invoke(app, ["ingest", str(src), "-o", str(out), "--start", "100", "--end", "200"])
    assert result.exit_code == 2
    assert "no frames in --start 100.000 s and --end 200.000 s (the recording spans 0.000 .. " in result.stderr
    assert f"its frames 0.000 .. {2 * STEP / 1e9:.3f} s)" in result.stderr  # three frames, STEP apart
    result = runner.invoke(app, ["ingest", str(src), "-o", str(out), "--start", "2", "--end", "1"])
    assert result.exit_code == 2 and "--end 1.000 s is before --start 2.000 s" in result.stderr
    assert not out.exists()

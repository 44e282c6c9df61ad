"""Written recordings: every format reads back, same seed same bytes, the truth beside them."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from typer.testing import CliRunner

from tofnav_cli.cli.app import app
from tofnav_cli.config import Config
from tofnav_cli.io.camcube import CamCubeCapture
from tofnav_cli.io.truth_layout import truth_dir_for
from tofnav_cli.synth.generate import SYNTH_EPOCH_NS, TOPICS, synthesize
from tofnav_cli.synth.truth import GroundTruth

runner = CliRunner()
EXPECTED_TYPES = {
    TOPICS["depth"]: "sensor_msgs/msg/Image",
    TOPICS["amplitude"]: "sensor_msgs/msg/Image",
    TOPICS["intensity"]: "sensor_msgs/msg/Image",
    TOPICS["camera_info"]: "sensor_msgs/msg/CameraInfo",
    TOPICS["scan"]: "sensor_msgs/msg/LaserScan",
    TOPICS["odom"]: "nav_msgs/msg/Odometry",
    TOPICS["tf"]: "tf2_msgs/msg/TFMessage",
    TOPICS["tf_static"]: "tf2_msgs/msg/TFMessage",
}


def _tree(tmp_path: Path, name: str, **kwargs: object) -> Path:
    target = tmp_path / name
    text = str(target) + ("/" if name.endswith("/") else "")
    synthesize("tree", text, frames=3, seed=7, **kwargs, config=Config())  # type: ignore[arg-type]
    return Path(str(target).rstrip("/"))


def _files(path: Path) -> dict[str, bytes]:
    if path.is_file():
        return {"": path.read_bytes()}
    return {str(p.relative_to(path)): p.read_bytes() for p in sorted(path.rglob("*")) if p.is_file()}


@pytest.mark.parametrize("name", ["rec.bag", "rec/", "rec.mcap"])
def test_ros_formats_read_back_with_rosbags(tmp_path: Path, name: str) -> None:
    path = _tree(tmp_path, name)
    camcube = _tree(tmp_path, "cap", fmt="camcube")
    with AnyReader([path]) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        assert types == EXPECTED_TYPES
        counts = {c.topic: c.msgcount for c in reader.connections}
        assert counts[TOPICS["tf_static"]] == 1 and counts[TOPICS["depth"]] == 3 and counts[TOPICS["scan"]] == 3
        depth, frames, stamps = [], set(), []
        for connection, stamp, raw in reader.messages():
            msg = reader.deserialize(raw, connection.msgtype)
            if connection.topic == TOPICS["depth"]:
                assert msg.encoding == "32FC1" and (msg.height, msg.width) == (204, 204)
                depth.append(np.frombuffer(msg.data, "<f4").reshape(204, 204))
                stamps.append(stamp)
            if connection.topic == TOPICS["tf_static"]:
                frames |= {(t.header.frame_id, t.child_frame_id) for t in msg.transforms}
            if connection.topic == TOPICS["scan"]:
                assert msg.header.frame_id == "front_laser" and len(msg.ranges) == 1081
            if connection.topic == TOPICS["odom"]:
                assert (msg.header.frame_id, msg.child_frame_id) == ("odom", "base_footprint")
            if connection.topic == TOPICS["camera_info"]:
                assert msg.header.frame_id == "camera" and msg.distortion_model == "plumb_bob"
    assert frames == {
        ("base_footprint", "base_link"),
        ("base_link", "front_laser"),
        ("front_laser", "camera"),
    }
    assert stamps[0] == SYNTH_EPOCH_NS
    # the same seed gives the same measurement in every format: z-depth = radial distance * ray z
    capture = CamCubeCapture(camcube)
    for image, frame in zip(depth, capture.frames(), strict=True):
        assert np.allclose(image, frame.points[..., 2], equal_nan=True, atol=1e-5)


def test_camcube_raw_phase_demodulates_to_the_distance_frames(tmp_path: Path) -> None:
    distance = CamCubeCapture(_tree(tmp_path, "d", fmt="camcube"))
    phase = CamCubeCapture(_tree(tmp_path, "p", fmt="camcube", raw_phase=True))
    assert phase.info.frame_kind == "phase" and len(phase) == 3
    for a, b in zip(distance.frames(), phase.frames(), strict=True):
        assert np.allclose(a.amplitude, b.amplitude, rtol=1e-5, atol=1e-2)
        ok = a.valid & b.valid
        assert ok.mean() > 0.9
        assert np.allclose(np.linalg.norm(a.points[ok], axis=1), np.linalg.norm(b.points[ok], axis=1), atol=1e-4)


@pytest.mark.parametrize("fmt", ["mcap", "ros1", "ros2", "camcube"])
def test_same_seed_gives_byte_identical_output(tmp_path: Path, fmt: str) -> None:
    name = {"mcap": "r.mcap", "ros1": "r.bag", "ros2": "r/", "camcube": "r"}[fmt]
    extra = {"fmt": "camcube"} if fmt == "camcube" else {}
    first = _tree(tmp_path / "a", name, **extra)
    second = _tree(tmp_path / "b", name, **extra)
    assert _files(first) == _files(second)
    assert _files(truth_dir_for(first)) == _files(truth_dir_for(second))
    other = tmp_path / "c" / name
    synthesize("tree", str(other), frames=3, seed=8, **extra, config=Config())  # type: ignore[arg-type]
    assert _files(Path(str(other).rstrip("/"))) != _files(first)


def test_mcap_metadata_has_no_wall_clock(tmp_path: Path) -> None:
    from mcap.reader import make_reader

    path = _tree(tmp_path, "r.mcap")
    with path.open("rb") as handle:
        records = list(make_reader(handle).iter_metadata())
    meta = records[0].metadata
    assert meta["scene"] == "tree" and "--seed 7" in meta["command_line"] and str(tmp_path) not in meta["command_line"]
    assert set(meta) == {
        "tofnav_version",
        "command_line",
        "configuration",
        "input",
        "input_digest",
        "scene",
        "synthetic",
    }


def test_truth_directory_format(tmp_path: Path) -> None:
    path = tmp_path / "wall.mcap"
    synthesize("wall", str(path), frames=4, seed=1, config=Config())
    truth_dir = truth_dir_for(path)
    assert truth_dir == tmp_path / "wall.mcap.truth"
    meta = json.loads((truth_dir / "truth.json").read_text())
    assert meta["label_codes"] == {"none": 0, "ground": 1, "obstacle": 2, "hole": 3}
    assert meta["frames"] == 4 and len(meta["stamps_ns"]) == 4 and len(meta["poses"]) == 4
    assert meta["grid"]["frame"] == "odom" and meta["grid"]["resolution"] == 0.05
    assert set(meta["camera"]) >= {"width", "height", "fx", "fy", "cx", "cy", "distortion"}
    assert [(t["parent"], t["child"]) for t in meta["static_transforms"]] == [
        ("base_footprint", "base_link"),
        ("base_link", "front_laser"),
        ("front_laser", "camera"),
    ]
    assert meta["max_step_m"] == 0.05
    truth = GroundTruth.load(truth_dir)
    assert truth.labels is not None and truth.range is not None
    assert truth.labels.dtype == np.uint8 and truth.labels.shape == (4, 204, 204)
    assert truth.range.dtype == np.float32 and truth.range.shape == (4, 204, 204)
    assert np.array_equal(np.isnan(truth.range), truth.labels == 0)
    rows, cols = meta["grid"]["shape"]
    assert truth.obstacles.shape == truth.holes.shape == truth.seen.shape == (rows, cols)
    # the wall is 4 m long and 0.1 m thick at x = 1.5: about 80 x 2 cells
    x0, y0 = meta["grid"]["origin"]
    wall_cols = {int(np.floor((x - x0) / 0.05)) for x in (1.46, 1.54)}
    assert all(truth.obstacles[int(np.floor((0.0 - y0) / 0.05)), c] for c in wall_cols)
    assert 150 <= truth.obstacles.sum() <= 300 and not truth.holes.any()
    assert truth.seen.sum() > 100
    assert (truth.labels == 2).sum() > 0 and (truth.labels == 1).sum() > 0


def test_hole_footprint_in_the_grid(tmp_path: Path) -> None:
    path = tmp_path / "hole.bag"
    synthesize("hole", str(path), frames=1, config=Config())
    truth = GroundTruth.load(truth_dir_for(path))
    assert truth.holes.sum() * 0.05**2 == pytest.approx(0.8 * 1.0, rel=0.15)
    assert not truth.obstacles.any()


def test_cli_list_and_synth(tmp_path: Path) -> None:
    result = runner.invoke(app, ["datasets", "list", "--json"])
    assert result.exit_code == 0, result.output
    names = {s["name"] for s in json.loads(result.stdout)["scenes"]}
    assert {"flat", "wall", "tree", "stairs", "hole", "courtyard", "flat_high"} <= names
    out = tmp_path / "s.mcap"
    result = runner.invoke(
        app, ["datasets", "synth", "stairs", "-o", str(out), "--frames", "2", "--rate", "5", "--json"]
    )
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)
    assert summary["frames"] == 2 and summary["rate_hz"] == 5.0 and summary["format"] == "mcap"
    assert GroundTruth.load(summary["truth"]).stamps_ns[1] - SYNTH_EPOCH_NS == 200_000_000
    result = runner.invoke(app, ["datasets", "synth", "flat", "-o", str(tmp_path / "bag2") + "/", "--frames", "1"])
    assert result.exit_code == 0 and (tmp_path / "bag2" / "metadata.yaml").is_file()


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["no_such_scene"], "no_such_scene"),
        (["flat", "--raw-phase"], "--raw-phase"),
        (["flat", "--format", "zip"], "Invalid value for '--format': Value error, 'zip' is not one of 'ros1'"),
        (["flat", "--frames", "0"], "--frames 0"),
        (["flat", "--rate", "0"], "--rate"),
    ],
)
def test_cli_bad_input_exit_2_and_no_output(tmp_path: Path, args: list[str], needle: str) -> None:
    out = tmp_path / "x.mcap"
    result = runner.invoke(app, ["datasets", "synth", *args, "-o", str(out)])
    assert result.exit_code == 2
    assert needle in result.stderr and len(result.stderr.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []


def test_cli_bad_scene_file(tmp_path: Path) -> None:
    scene = tmp_path / "mine.toml"
    scene.write_text("[[tree]]\ncentre = [1, 0]\nradius = -1\n", encoding="utf-8")
    before = scene.read_bytes()
    result = runner.invoke(app, ["datasets", "synth", str(scene), "-o", str(tmp_path / "x.bag")])
    assert result.exit_code == 2 and str(scene) in result.stderr and "radius" in result.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine.toml"] and scene.read_bytes() == before


def test_failed_run_leaves_nothing(tmp_path: Path) -> None:
    def explode(items: object, total: int) -> object:
        for i, item in enumerate(items):  # type: ignore[attr-defined]
            if i == 1:
                raise RuntimeError("interrupted")
            yield item

    with pytest.raises(RuntimeError):
        synthesize("flat", str(tmp_path / "x.mcap"), frames=3, progress=explode, config=Config())  # type: ignore[arg-type]
    assert list(tmp_path.iterdir()) == []


def test_depth_and_tf_static_put_the_ground_at_z_zero(tmp_path: Path) -> None:
    from tofnav_cli.core.camera import CameraModel
    from tofnav_cli.core.frames import StampedTransform
    from tofnav_cli.core.transforms import TransformBuffer, apply

    path = tmp_path / "flat.mcap"
    synthesize("flat", str(path), frames=1, config=Config())
    truth = GroundTruth.load(truth_dir_for(path))
    tf = TransformBuffer()
    with AnyReader([path]) as reader:
        for connection, _, raw in reader.messages():
            msg = reader.deserialize(raw, connection.msgtype)
            if connection.topic == TOPICS["tf_static"]:
                for t in msg.transforms:
                    q, v = t.transform.rotation, t.transform.translation
                    tf.add(
                        StampedTransform(
                            0,
                            t.header.frame_id,
                            t.child_frame_id,
                            np.array([v.x, v.y, v.z]),
                            np.array([q.x, q.y, q.z, q.w]),
                            static=True,
                        )
                    )
            elif connection.topic == TOPICS["camera_info"]:
                camera = CameraModel(msg.width, msg.height, msg.k[0], msg.k[4], msg.k[2], msg.k[5], tuple(msg.d))
            elif connection.topic == TOPICS["depth"]:
                depth = np.frombuffer(msg.data, "<f4").reshape(msg.height, msg.width)
            elif connection.topic == TOPICS["amplitude"]:
                amplitude = np.frombuffer(msg.data, "<f4").reshape(msg.height, msg.width)
    points = camera.zdepth_to_points(depth)
    kept = (amplitude > 200) & np.isfinite(points[..., 2]) & (truth.labels[0] == 1)
    assert kept.mean() > 0.5
    radial = np.linalg.norm(points[kept], axis=1)
    assert np.median(np.abs(radial - truth.range[0][kept])) < 0.03
    in_base = apply(tf.lookup("base_footprint", "camera"), points[kept])
    assert np.median(np.abs(in_base[:, 2])) < 0.02
    assert np.percentile(in_base[:, 0], 5) > -0.3 and np.percentile(in_base[:, 0], 95) < 2.7


def test_mcap_reads_with_the_mcap_library(tmp_path: Path) -> None:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    path = _tree(tmp_path, "r.mcap")
    topics: dict[str, int] = {}
    with path.open("rb") as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        for _, channel, message, decoded in reader.iter_decoded_messages():
            topics[channel.topic] = topics.get(channel.topic, 0) + 1
            if channel.topic == TOPICS["scan"]:
                assert decoded.header.frame_id == "front_laser" and message.log_time >= SYNTH_EPOCH_NS
    assert topics[TOPICS["depth"]] == 3 and topics[TOPICS["tf_static"]] == 1 and len(topics) == 8

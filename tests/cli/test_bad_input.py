"""Bad input: one line naming the file or topic, exit code 2, no output file, input untouched."""

import os
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from tests.io.bagfactory import CAMERA, write_bag
from tests.io.test_reader_roundtrip import T0, build_cloud
from tofnav_cli.cli.app import app
from tofnav_cli.core.camera import CameraModel

runner = CliRunner()
DATA = Path(__file__).resolve().parents[1] / "data"


def assert_bad(tmp_path: Path, args: list[str], *needles: str) -> None:
    before = sorted(p.name for p in tmp_path.iterdir())
    out = tmp_path / "out.mcap"
    result = runner.invoke(app, ["ingest", *args, "-o", str(out)])
    assert result.exit_code == 2, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("tofnav: error: "), result.stderr
    for needle in needles:
        assert needle in lines[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # no output, no partial file
    info = runner.invoke(app, ["info", *args])
    if info.exit_code != 0:
        assert info.exit_code == 2 and len(info.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("name", ["random.bag", "random.mcap", "random.db3"])
def test_random_bytes(tmp_path: Path, name: str) -> None:
    path = tmp_path / name
    path.write_bytes(os.urandom(4096))
    assert_bad(tmp_path, [str(path)], name)
    assert runner.invoke(app, ["info", str(path)]).exit_code == 2


def test_truncated_bag(tmp_path: Path) -> None:
    data = (DATA / "embag_test.bag").read_bytes()
    path = tmp_path / "cut.bag"
    path.write_bytes(data[: len(data) // 2])
    assert_bad(tmp_path, [str(path), "--strict"], "cut.bag", "cut at byte")
    assert path.read_bytes() == data[: len(data) // 2]
    # without --strict the complete chunks are read, with one warning naming the cut
    result = runner.invoke(app, ["ingest", str(path), "-o", str(tmp_path / "o.mcap")])
    assert result.exit_code == 0, result.output
    warning = result.stderr.strip().splitlines()
    assert len(warning) == 1 and "cut.bag: cut at byte" in warning[0] and "2 complete frames" in warning[0]
    assert path.read_bytes() == data[: len(data) // 2]


def test_directory_without_metadata(tmp_path: Path) -> None:
    folder = tmp_path / "folder"
    folder.mkdir()
    (folder / "notes.txt").write_text("x")
    assert_bad(tmp_path, [str(folder)], "folder", "metadata.yaml")


def test_missing_path(tmp_path: Path) -> None:
    assert_bad(tmp_path, [str(tmp_path / "nothing.bag")], "nothing.bag", "no such file")


def test_empty_bag(tmp_path: Path) -> None:
    path = write_bag(tmp_path, "ros1-none", lambda msgs: [])
    assert_bad(tmp_path, [str(path)], path.name, "no messages")


def test_flag_naming_no_topic(tmp_path: Path) -> None:
    path = write_bag(tmp_path, "mcap", build_cloud)
    assert_bad(tmp_path, [str(path), "--cloud-topic", "/nope"], "--cloud-topic /nope", "no such topic")


def test_flag_naming_a_topic_of_the_wrong_type(tmp_path: Path) -> None:
    path = write_bag(tmp_path, "ros2-mcap", build_cloud)
    assert_bad(tmp_path, [str(path), "--laser-topic", "/odom"], "/odom", "nav_msgs/msg/Odometry", "LaserScan")


def test_no_frames_in_a_bag_without_clouds(tmp_path: Path) -> None:
    path = DATA / "ros_numpy_test.bag"
    result = runner.invoke(app, ["ingest", str(path), "--depth-topic", "/image", "-o", str(tmp_path / "o.mcap")])
    assert result.exit_code == 2 and "camera info" in result.stderr.lower()
    assert list(tmp_path.iterdir()) == []


def test_image_size_disagrees_with_camera_info(tmp_path: Path) -> None:
    def build(msgs) -> list:
        wrong = CameraModel(CAMERA.width + 2, CAMERA.height, CAMERA.fx, CAMERA.fy, CAMERA.cx, CAMERA.cy)
        depth = np.ones((CAMERA.height, CAMERA.width), np.float32)
        return [
            ("/cam/camera_info", "sensor_msgs/msg/CameraInfo", msgs.camera_info(T0, "camera", wrong), T0),
            ("/cam/depth", "sensor_msgs/msg/Image", msgs.image(T0, "camera", depth, "32FC1"), T0),
        ]

    path = write_bag(tmp_path, "ros1-lz4", build)
    assert_bad(tmp_path, [str(path)], "/cam/depth", "6x4", "8x4", "/cam/camera_info")
    info = runner.invoke(app, ["info", str(path), "--json"])
    assert info.exit_code == 0 and "8x4" in info.stdout  # info reports the problem

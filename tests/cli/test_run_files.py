"""``tofnav process --compression`` and ``--inputs``: every compression read back by mcap's reader and by
rosbags, the inputs copied as recorded or left out, the filtered cloud's fields."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from typer.testing import CliRunner

from tests.chain.recordings import write_recording
from tests.chain.scenes import Box, Scene
from tests.cli.lidar_inputs import REAL_LIDAR, lidar_flags
from tofnav_cli.cli.app import app
from tofnav_cli.evaluation.run_file import cloud_labels

runner = CliRunner()
SCENE = Scene(boxes=[Box((1.2, -0.5, 0.0), (1.5, -0.2, 0.3))])
CAMERA_TOPICS = ("/camcube/depth", "/camcube/amplitude", "/camcube/intensity")


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("rec") / "scene.mcap"
    write_recording(out, SCENE, 2)
    return out


def _process(recording: Path, out: Path, *flags: str) -> None:
    result = runner.invoke(app, ["process", "bag", str(recording), "-o", str(out), *flags])
    assert result.exit_code == 0, result.output


def _chunk_compressions(path: Path) -> set[str]:
    with path.open("rb") as handle:
        summary = make_reader(handle).get_summary()
    assert summary is not None
    return {index.compression for index in summary.chunk_indexes}


def _by_topic(path: Path) -> dict[str, list[object]]:
    out: dict[str, list[object]] = {}
    with AnyReader([path]) as reader:
        for conn, _, raw in reader.messages():
            out.setdefault(conn.topic, []).append(reader.deserialize(raw, conn.msgtype))
    return out


@pytest.mark.parametrize(("flag", "stored"), [("lz4", "lz4"), ("zstd", "zstd"), ("none", "")])
def test_every_compression_reads_back_with_mcap_and_rosbags(
    recording: Path, tmp_path: Path, flag: str, stored: str
) -> None:
    out = tmp_path / "run.mcap"
    _process(recording, out, "--compression", flag)
    assert _chunk_compressions(out) == {stored}
    with out.open("rb") as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        decoded = [(c.topic, m) for _, c, _, m in reader.iter_decoded_messages(topics=["/tofnav/filtered"])]
    rosbags_side = _by_topic(out)["/tofnav/filtered"]
    assert len(decoded) == len(rosbags_side) == 2
    for (_, a), b in zip(decoded, rosbags_side, strict=True):
        assert bytes(a.data) == bytes(b.data)  # type: ignore[attr-defined]
        assert [(f.name, f.datatype) for f in a.fields] == [("x", 7), ("y", 7), ("z", 7), ("label", 2)]
    labels = cloud_labels(rosbags_side[1])
    assert labels is not None and labels.shape == (204, 204) and set(np.unique(labels)) <= {0, 1, 2, 3, 4}
    assert (labels == 2).any()  # the box


def test_the_default_is_lz4_without_the_camera_messages(recording: Path, tmp_path: Path) -> None:
    out = tmp_path / "run.mcap"
    _process(recording, out)
    assert _chunk_compressions(out) == {"lz4"}
    topics = _by_topic(out)
    assert not set(CAMERA_TOPICS) & set(topics) and "/tof/camera_info" not in topics
    assert {"/scan", "/odom", "/tf", "/tf_static", "/tofnav/filtered"} <= set(topics)


def test_inputs_copy_keeps_the_camera_messages_as_recorded(recording: Path, tmp_path: Path) -> None:
    out = tmp_path / "run.mcap"
    _process(recording, out, "--inputs", "copy")
    copied, original = _by_topic(out), _by_topic(recording)
    for topic in CAMERA_TOPICS:
        assert len(copied[topic]) == len(original[topic]) == 2
        for a, b in zip(copied[topic], original[topic], strict=True):
            assert bytes(a.data) == bytes(b.data) and a.encoding == b.encoding  # type: ignore[attr-defined]
            assert a.header.stamp == b.header.stamp  # type: ignore[attr-defined]
    assert len(copied["/tof/camera_info"]) == 2


def test_inputs_copy_of_a_real_ros1_cloud(tmp_path: Path) -> None:
    out = tmp_path / "run.mcap"
    flags = ("--max-frames", "2", *lidar_flags(tmp_path), "--inputs", "copy")
    _process(REAL_LIDAR, out, *flags)
    copied = _by_topic(out)["/luminar_pointcloud"]
    original = _by_topic(REAL_LIDAR)["/luminar_pointcloud"][:2]
    assert len(copied) == 2
    for a, b in zip(copied, original, strict=True):
        assert bytes(a.data) == bytes(b.data) and a.point_step == b.point_step == 32  # type: ignore[attr-defined]
    with out.open("rb") as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        first = next(m for _, _, _, m in reader.iter_decoded_messages(topics=["/luminar_pointcloud"]))
    assert bytes(first.data) == bytes(original[0].data)  # type: ignore[attr-defined]


@pytest.mark.parametrize(("flag", "value"), [("--compression", "bz2"), ("--inputs", "some")])
def test_a_bad_choice_is_one_line_and_exit_2(recording: Path, tmp_path: Path, flag: str, value: str) -> None:
    out = tmp_path / "run.mcap"
    result = runner.invoke(app, ["process", "bag", str(recording), "-o", str(out), flag, value])
    assert result.exit_code == 2 and f"Invalid value for '{flag}'" in result.stderr and not out.exists()
    assert f"'{value}' is not one of" in result.stderr and len(result.stderr.strip().splitlines()) == 1

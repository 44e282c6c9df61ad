"""Decoded messages checked for plausibility: each problem counted, one warning line, --strict refuses."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tests.io.bagfactory import CAMERA, write_bag
from tests.io.test_reader_roundtrip import STEP, T0, build_cloud, build_depth
from tofnav_cli.core.frames import Odometry, StampedTransform
from tofnav_cli.errors import InputError
from tofnav_cli.io.damage import strict_reading
from tofnav_cli.io.reader import FrameEvent, OdomEvent, open_recording


def altered(build: Any, change: Any) -> Any:
    def out(msgs: Any) -> list:
        return change(msgs, list(build(msgs)))

    return out


def read_all(path: Path) -> tuple[list[Any], Any]:
    with open_recording(path) as recording:
        buffer = recording.transforms()
        frames = list(recording.frames())
    return frames, buffer


def warnings_of(capsys: Any) -> list[str]:
    return capsys.readouterr().err.strip().splitlines()


def test_cloud_sizes_that_disagree_leave_the_message_out(tmp_path: Path, capsys: Any) -> None:
    def change(msgs: Any, messages: list) -> list:
        clouds = [m for m in messages if m[0] == "/cam/points"]
        clouds[1][2].height -= 1  # a flipped byte in height: data is longer than the rows claimed
        clouds[2][2].row_step += 8
        return messages

    path = write_bag(tmp_path, "ros1-none", altered(build_cloud, change))
    frames, _ = read_all(path)
    assert [f.stamp_ns for f in frames] == [T0]
    lines = warnings_of(capsys)
    assert len(lines) == 1 and "/cam/points: 2 messages with sizes" in lines[0], lines
    with strict_reading(True), pytest.raises(InputError, match=r"/cam/points.*--strict"):
        read_all(path)


def test_image_encoding_that_changes_within_a_topic(tmp_path: Path, capsys: Any) -> None:
    def change(msgs: Any, messages: list) -> list:
        depth = [m for m in messages if m[0] == "/camcube/depth"]
        depth[3][2].encoding = "32FD1"
        return messages

    path = write_bag(tmp_path, "mcap", altered(build_depth("32FC1"), change))
    frames, _ = read_all(path)
    assert len(frames) == 2  # frame 2 has no amplitude; frame 3's depth is left out
    lines = warnings_of(capsys)
    assert len(lines) == 1 and "/camcube/depth: 1 message with encoding" in lines[0], lines


def test_transforms_not_finite_not_unit_or_unnamed(tmp_path: Path, capsys: Any) -> None:
    def change(msgs: Any, messages: list) -> list:
        bad = [
            StampedTransform(T0, "odom", "nan_frame", np.array([np.nan, 0, 0]), np.array([0, 0, 0, 1.0])),
            StampedTransform(T0, "odom", "long_q", np.array([0, 0, 0.0]), np.array([0, 0, 0, 2.0])),
            StampedTransform(T0, "odom", "", np.array([0, 0, 0.0]), np.array([0, 0, 0, 1.0])),
            StampedTransform(T0, "odom", "fine", np.array([0, 0, 0.0]), np.array([0, 0, 0, 1.0])),
        ]
        return [*messages, ("/tf", "tf2_msgs/msg/TFMessage", msgs.tf_message(bad), T0 + 1)]

    path = write_bag(tmp_path, "ros2-mcap", altered(build_cloud, change))
    frames, buffer = read_all(path)
    assert len(frames) == 3
    assert "fine" in buffer.frames and "nan_frame" not in buffer.frames and "long_q" not in buffer.frames
    lines = warnings_of(capsys)
    assert len(lines) == 3, lines  # one per problem, once although two passes met them
    assert any("not finite" in line for line in lines) and any("unit length" in line for line in lines)
    assert any("empty child_frame_id" in line for line in lines)


def test_stamps_backwards_and_clocks_apart(tmp_path: Path, capsys: Any) -> None:
    def change(msgs: Any, messages: list) -> list:
        out = []
        for topic, msgtype, original, stamp in messages:
            msg = original
            if topic == "/odom":  # odometry on sim time beside clouds on wall time
                odom = Odometry(stamp - T0 + STEP, "odom", "base_footprint", np.zeros(3), np.array([0, 0, 0, 1.0]))
                msg = msgs.odometry(odom)
            if topic == "/scan" and stamp == T0 + 2 * STEP:
                msg.header.stamp.sec -= 1  # a scan stamped before the one before it
            out.append((topic, msgtype, msg, stamp))
        return out

    path = write_bag(tmp_path, "mcap", altered(build_cloud, change))
    with open_recording(path) as recording:
        kinds = [type(event) for event in recording.stream()]
    assert kinds.count(FrameEvent) == 3 and kinds.count(OdomEvent) == 3
    lines = warnings_of(capsys)
    assert any("/odom: 3 messages with clock" in line and "sim time" in line for line in lines), lines
    assert any("/scan: 1 message with backwards" in line for line in lines), lines


def test_intact_recording_gives_no_warning(tmp_path: Path, capsys: Any) -> None:
    for kind in ("ros1-lz4", "mcap"):
        frames, _ = read_all(write_bag(tmp_path, kind, build_cloud))
        assert len(frames) == 3 and frames[0].points.shape == (CAMERA.height, CAMERA.width, 3)
    assert warnings_of(capsys) == []


@pytest.mark.parametrize("kind", ["ros1-none", "db3"])
def test_a_message_that_does_not_decode_is_left_out(tmp_path: Path, kind: str, capsys: Any) -> None:
    def build(msgs: Any) -> list:
        store = msgs.store
        name = "serialize_ros1" if kind.startswith("ros1") else "serialize_cdr"
        real = getattr(store, name)
        cut = {"left": 1}

        def damaged(msg: Any, msgtype: str) -> Any:
            data = real(msg, msgtype)
            if msgtype.endswith("PointCloud2") and cut["left"] and msg.header.stamp.nanosec == STEP:
                cut["left"] = 0
                return data[: len(data) // 3]  # a length field or sequence that runs past the bytes
            return data

        setattr(store, name, damaged)
        return build_cloud(msgs)

    path = write_bag(tmp_path, kind, build)
    frames, _ = read_all(path)
    assert [f.stamp_ns for f in frames] == [T0, T0 + 2 * STEP]
    lines = warnings_of(capsys)
    assert len(lines) == 1 and "/cam/points: 1 message with bytes that do not decode" in lines[0], lines
    with strict_reading(True), pytest.raises(InputError, match=r"do not decode|--strict"):
        read_all(path)

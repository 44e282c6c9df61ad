"""Recordings cut at every record boundary read as far as their complete messages go.

The oracle is the uncut recording: the frames read from a cut must be a prefix of its frames, as
many as the complete frame messages before the cut; under --strict every cut is refused.
"""

from __future__ import annotations

import struct
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tests.io.bagfactory import Build, write_bag
from tests.io.test_reader_roundtrip import build_cloud, build_depth
from tofnav_cli.errors import InputError
from tofnav_cli.io.camcube import CamCubeWriter, CaptureInfo
from tofnav_cli.io.damage import strict_reading
from tofnav_cli.io.messages import MessageFactory
from tofnav_cli.io.reader import open_recording

FRAME_TOPIC = "/cam/points"


def write_chunked_mcap(path: Path, build: Build = build_cloud) -> Path:
    """build's messages as an MCAP with one message per zstd chunk: a boundary between any two."""
    from mcap.writer import CompressionType, Writer

    msgs = MessageFactory(2)
    store = msgs.store
    with path.open("wb") as handle:
        writer = Writer(handle, compression=CompressionType.ZSTD, chunk_size=1)
        writer.start(profile="ros2", library="test")
        schemas: dict[str, int] = {}
        channels: dict[str, int] = {}
        for topic, msgtype, msg, stamp in build(msgs):
            if msgtype not in schemas:
                msgdef, _ = store.generate_msgdef(msgtype, ros_version=2)
                schemas[msgtype] = writer.register_schema(msgtype, "ros2msg", msgdef.encode())
            if topic not in channels:
                channels[topic] = writer.register_channel(topic, "cdr", schemas[msgtype])
            writer.add_message(channels[topic], stamp, bytes(store.serialize_cdr(msg, msgtype)), stamp)
        writer.finish()
    return path


def mcap_boundaries(path: Path) -> list[tuple[int, int]]:
    """(end offset of a record, frame messages in the chunks complete by then) for every record."""
    from mcap.records import Chunk, Message
    from mcap.stream_reader import StreamReader, breakup_chunk

    out = []
    frame_channels: set[int] = set()
    frames = 0
    with path.open("rb") as handle:
        for record in StreamReader(handle, emit_chunks=True).records:
            if isinstance(record, Chunk):
                for item in breakup_chunk(record):
                    if hasattr(item, "topic") and item.topic == FRAME_TOPIC:
                        frame_channels.add(item.id)
                    if isinstance(item, Message) and item.channel_id in frame_channels:
                        frames += 1
            out.append((handle.tell(), frames))
    return out


def ros1_boundaries(path: Path) -> list[tuple[int, int]]:
    """(end offset of a record, chunks complete by then) for every top-level record of a ROS 1 bag."""
    data = path.read_bytes()
    at = data.index(b"\n") + 1
    out = []
    chunks = 0
    while at < len(data):
        (header_len,) = struct.unpack_from("<I", data, at)
        header = data[at + 4 : at + 4 + header_len]
        (data_len,) = struct.unpack_from("<I", data, at + 4 + header_len)
        at += 8 + header_len + data_len
        chunks += b"op=\x05" in header
        out.append((at, chunks))
    return out


def frames_of(path: Path) -> list[tuple[int, Any]]:
    with open_recording(path) as recording:
        return [(f.stamp_ns, f.points) for f in recording.frames()]


def assert_prefix(got: list[tuple[int, Any]], oracle: list[tuple[int, Any]], count: int) -> None:
    assert len(got) == count
    for (stamp, points), (want_stamp, want_points) in zip(got, oracle, strict=False):
        assert stamp == want_stamp
        np.testing.assert_array_equal(points, want_points)


def cut_and_read(
    path: Path, target: Path, data: bytes, cut: int, capsys: Any, strict: bool = True
) -> list[tuple[int, Any]] | None:
    """Frames read from the recording with ``target`` cut at ``cut``; None when it was refused.
    With ``strict``, the same cut is also read under --strict, which must refuse it."""
    target.write_bytes(data[:cut])
    capsys.readouterr()
    try:
        got = frames_of(path)
    except InputError as error:
        assert str(target) in str(error) or str(path) in str(error)
        return None
    warnings = capsys.readouterr().err.strip().splitlines()
    if cut < len(data):
        assert len(warnings) == 1 and warnings[0].startswith("tofnav: warning: "), warnings
        assert "cut at byte" in warnings[0] and f"{len(got)} complete frames" in warnings[0]
    if strict and cut < len(data):
        with strict_reading(True), pytest.raises(InputError, match="--strict"):
            frames_of(path)
    return got


@pytest.mark.parametrize("kind", ["mcap", "ros2-mcap"])
def test_mcap_cut_at_every_record_boundary(tmp_path: Path, kind: str, capsys: Any) -> None:
    if kind == "mcap":
        path = target = write_chunked_mcap(tmp_path / "chunked.mcap")
    else:
        path = write_bag(tmp_path, kind, build_cloud)
        target = next(path.glob("*.mcap"))
    data = target.read_bytes()
    oracle = frames_of(path)
    assert len(oracle) == 3
    boundaries = mcap_boundaries(target)
    for number, (end, frames) in enumerate(boundaries):
        # every boundary; inside the next record and under --strict at every third (each read costs)
        for cut in (end, end + 1) if number % 3 == 0 else (end,):
            if cut > len(data):
                continue
            got = cut_and_read(path, target, data, cut, capsys, strict=number % 3 == 0)
            if got is None:
                assert frames == 0 or cut == len(data) + 1
                continue
            expected = len(oracle) if cut == len(data) else frames
            assert_prefix(got, oracle, expected)
    assert boundaries[-1][0] == len(data) - 8  # the footer, then the closing magic
    assert_prefix(cut_and_read(path, target, data, len(data), capsys) or [], oracle, len(oracle))


def test_ros1_cut_at_every_record_boundary(tmp_path: Path, capsys: Any) -> None:
    from rosbags.rosbag1 import Writer

    msgs = MessageFactory(1)
    path = tmp_path / "chunked.bag"
    writer = Writer(path)
    writer.set_compression(Writer.CompressionFormat.LZ4)
    writer.chunk_threshold = 1  # one message per chunk
    with writer:
        conns: dict[str, Any] = {}
        for topic, msgtype, msg, stamp in build_cloud(msgs):
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=msgs.store)
            writer.write(conns[topic], stamp, msgs.store.serialize_ros1(msg, msgtype))
    data = path.read_bytes()
    oracle = frames_of(path)
    assert len(oracle) == 3
    # the messages of build_cloud in order; a chunk holds one, so k complete chunks hold the first k
    topics = [topic for topic, *_ in build_cloud(msgs)]
    for number, (end, chunks) in enumerate(ros1_boundaries(path)):
        for cut in (end, end + 1) if number % 3 == 0 else (end,):
            if cut > len(data):
                continue
            got = cut_and_read(path, path, data, cut, capsys, strict=number % 3 == 0)
            if got is None:
                assert topics[:chunks].count(FRAME_TOPIC) == 0
                continue
            expected = len(oracle) if cut == len(data) else topics[:chunks].count(FRAME_TOPIC)
            assert_prefix(got, oracle, expected)


def test_ros1_without_index_reads_every_frame(tmp_path: Path, capsys: Any) -> None:
    path = write_bag(tmp_path, "ros1-bz2", build_cloud)
    data = path.read_bytes()
    oracle = frames_of(path)
    index_pos = ros1_boundaries(path)
    # the index: the connection and chunk info records after the last chunk's index data
    last_chunk = max(end for end, chunks in index_pos if chunks == max(c for _, c in index_pos))
    after = [end for end, _ in index_pos if end > last_chunk]
    cut = after[0] if after else last_chunk  # the chunk's index data kept, the bag's index gone
    got = cut_and_read(path, path, data, cut, capsys)
    assert got is not None
    assert_prefix(got, oracle, len(oracle))


def write_capture(path: Path, frames: int = 3) -> Path:
    from tests.io.bagfactory import CAMERA

    info = CaptureInfo(CAMERA.width, CAMERA.height, 20e6, 800.0, "distance", CAMERA)
    with CamCubeWriter(path, info) as out:
        for i in range(frames):
            z = np.full((CAMERA.height, CAMERA.width), 1.0 + i, np.float32)
            out.write_distance(1_000 + i, z, z, z)
    return path


def test_capture_with_damaged_or_missing_frames(tmp_path: Path, capsys: Any) -> None:
    path = write_capture(tmp_path / "cap")
    oracle = frames_of(path)
    frame = path / "frames" / "000001.npz"
    whole = frame.read_bytes()
    damages = {
        "cut": whole[: len(whole) // 2],
        "flipped": whole[:60] + bytes([whole[60] ^ 0xFF]) + whole[61:],
        "garbage": b"not an archive",
        "missing": None,
    }
    for name, content in damages.items():
        if content is None:
            frame.unlink()
        else:
            frame.write_bytes(content)
        capsys.readouterr()
        got = frames_of(path)
        warning = capsys.readouterr().err.strip().splitlines()
        stamps = [stamp for stamp, _ in got]
        if name == "flipped" and len(got) == 3:
            continue  # the flip landed where the archive does not check it: values may differ
        assert stamps == [oracle[0][0], oracle[2][0]], name
        assert len(warning) == 1 and "frame 1" in warning[0] and "2 complete frames" in warning[0], warning
        with strict_reading(True), pytest.raises(InputError, match="frame 1"):
            frames_of(path)
        if name == "missing":  # found without reading the frames: info reports it
            with open_recording(path) as recording:
                damage = recording.info()["damage"]
            assert damage["skipped"] == ["frame 1 (missing)"] and damage["messages"] == 2
        frame.write_bytes(whole)


def test_capture_cut_in_its_stamps(tmp_path: Path, capsys: Any) -> None:
    path = write_capture(tmp_path / "cap")
    oracle = frames_of(path)
    stamps = path / "stamps.csv"
    text = stamps.read_text()
    rows = text.splitlines(keepends=True)
    for keep in range(2, len(rows)):
        for extra in ("", rows[keep][:2]):  # at a row boundary, and inside the next row
            stamps.write_text("".join(rows[:keep]) + extra)
            capsys.readouterr()
            got = frames_of(path)
            assert [s for s, _ in got] == [s for s, _ in oracle[: keep - 1]]
            assert "stamps.csv ends after" in capsys.readouterr().err
            with strict_reading(True), pytest.raises(InputError, match=r"stamps\.csv"):
                frames_of(path)


def test_ros1_with_a_damaged_index_reads_every_frame(tmp_path: Path, capsys: Any) -> None:
    path = write_bag(tmp_path, "ros1-lz4", build_cloud)
    oracle = frames_of(path)
    data = bytearray(path.read_bytes())
    header_at = data.index(b"index_pos=") + len(b"index_pos=")
    (index_pos,) = struct.unpack_from("<Q", data, header_at)
    data[index_pos : index_pos + 16] = b"\xff" * 16  # the first connection record of the index
    path.write_bytes(bytes(data))
    got = frames_of(path)
    assert_prefix(got, oracle, len(oracle))
    assert "complete frames" in capsys.readouterr().err


def test_sqlite3_cut_is_read_or_refused_by_name(tmp_path: Path, capsys: Any) -> None:
    path = write_bag(tmp_path, "ros2-sqlite3", build_cloud)
    target = next(path.glob("*.db3"))
    data = target.read_bytes()
    oracle = frames_of(path)
    page = int.from_bytes(data[16:18], "big")
    for cut in range(page, len(data), page):
        got = cut_and_read(path, target, data, cut, capsys, strict=False)
        if got is not None:
            assert_prefix(got, oracle, len(got))
    target.write_bytes(data)


def test_byte_flips_in_a_frame_archive_never_escape_as_tracebacks(tmp_path: Path, capsys: Any) -> None:
    path = write_capture(tmp_path / "cap", frames=2)
    frame = path / "frames" / "000000.npz"
    whole = frame.read_bytes()
    for at in range(0, len(whole), max(1, len(whole) // 60)):
        frame.write_bytes(whole[:at] + bytes([whole[at] ^ 0x5A]) + whole[at + 1 :])
        got = frames_of(path)  # any failure other than a named skip would raise here
        assert len(got) in (1, 2)
    capsys.readouterr()


def test_rosbag2_directory_without_metadata(tmp_path: Path, capsys: Any) -> None:
    path = write_bag(tmp_path, "ros2-mcap", build_cloud)
    oracle = frames_of(path)
    (path / "metadata.yaml").unlink()  # rosbag2 writes it on close: a recorder that lost power has none
    capsys.readouterr()
    assert_prefix(frames_of(path), oracle, len(oracle))
    warning = capsys.readouterr().err.strip().splitlines()
    assert len(warning) == 1 and "no metadata.yaml" in warning[0] and "3 complete frames" in warning[0]
    storage = next(path.glob("*.mcap"))
    data = storage.read_bytes()
    end = next(end for end, frames in mcap_boundaries(storage) if frames == len(oracle))
    storage.write_bytes(data[: end + 1])
    got = frames_of(path)
    assert_prefix(got, oracle, len(oracle))
    warning = capsys.readouterr().err.strip().splitlines()
    assert len(warning) == 1 and "no metadata.yaml" in warning[0] and f"cut at byte {end}" in warning[0]
    with strict_reading(True), pytest.raises(InputError, match=r"no metadata\.yaml"):
        frames_of(path)


def test_capture_stamps_cut_inside_the_last_row(tmp_path: Path, capsys: Any) -> None:
    path = write_capture(tmp_path / "cap")
    oracle = frames_of(path)
    stamps = path / "stamps.csv"
    rows = stamps.read_text().splitlines(keepends=True)
    for keep in (2, len(rows) - 1):  # the file short of rows, and every row there with the last one cut
        stamps.write_text("".join(rows[:keep]) + rows[keep][:-4])
        capsys.readouterr()
        got = frames_of(path)
        assert [s for s, _ in got] == [s for s, _ in oracle[: keep - 1]]
        assert "stamps.csv ends after" in capsys.readouterr().err


def test_complete_frames_of_depth_images_need_their_amplitude(tmp_path: Path, capsys: Any) -> None:
    path = write_chunked_mcap(tmp_path / "depth.mcap", build_depth("32FC1"))
    data = path.read_bytes()
    cut_path = tmp_path / "cut.mcap"
    counted = set()
    for end, _ in mcap_boundaries(path)[:-1]:
        cut_path.write_bytes(data[:end])
        capsys.readouterr()
        try:
            got = frames_of(cut_path)
        except InputError:
            continue
        warning = capsys.readouterr().err
        assert f"read {len(got)} complete frames" in warning, warning  # a depth image cut from its amplitude
        counted.add(len(got))
    assert len(counted) > 1


def test_capture_stamps_not_utf8_is_refused_by_name(tmp_path: Path) -> None:
    path = write_capture(tmp_path / "cap")
    stamps = path / "stamps.csv"
    data = bytearray(stamps.read_bytes())
    data[-4] = 0xCC  # a flipped byte: no longer UTF-8
    stamps.write_bytes(bytes(data))
    with pytest.raises(InputError, match=r"stamps\.csv: not a CSV of UTF-8 text"):
        frames_of(path)

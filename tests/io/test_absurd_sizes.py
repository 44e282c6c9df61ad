"""Absurd sizes are refused before anything of that size is allocated: small crafted files."""

from __future__ import annotations

import resource
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from tests.io.bagfactory import CAMERA, image, write_bag
from tests.io.test_cut_recordings import write_capture
from tofnav_cli.cli.app import app
from tofnav_cli.errors import InputError
from tofnav_cli.io.messages import MessageFactory
from tofnav_cli.io.reader import open_recording

runner = CliRunner()
T0 = 1_700_000_000_000_000_000


def peak_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def zstd_zeros(total: int) -> bytes:
    """``total`` zero bytes as one zstd frame, compressed piece by piece (never held whole)."""
    from backports.zstd import ZstdCompressor

    compressor = ZstdCompressor()
    piece = bytes(1 << 20)
    out = [compressor.compress(piece) for _ in range(total // len(piece))]
    out.append(compressor.flush())
    return b"".join(out)


def bomb_mcap(path: Path, payload: bytes, claimed: int) -> Path:
    """An MCAP (no summary) whose one zstd chunk holds ``payload`` and claims ``claimed`` bytes."""
    from mcap.data_stream import RecordBuilder
    from mcap.records import Channel, Chunk, DataEnd, Footer, Header, Schema

    msgdef, _ = MessageFactory(2).store.generate_msgdef("sensor_msgs/msg/PointCloud2", ros_version=2)
    builder = RecordBuilder()
    Header(profile="ros2", library="crafted").write(builder)
    Schema(id=1, name="sensor_msgs/msg/PointCloud2", encoding="ros2msg", data=msgdef.encode()).write(builder)
    Channel(id=1, topic="/points", message_encoding="cdr", schema_id=1, metadata={}).write(builder)
    Chunk(
        compression="zstd",
        data=payload,
        message_end_time=T0,
        message_start_time=T0,
        uncompressed_crc=0,
        uncompressed_size=claimed,
    ).write(builder)
    DataEnd(data_section_crc=0).write(builder)
    Footer(summary_start=0, summary_offset_start=0, summary_crc=0).write(builder)
    path.write_bytes(b"\x89MCAP0\r\n" + builder.end() + b"\x89MCAP0\r\n")
    return path


@pytest.mark.parametrize(
    ("payload_bytes", "claimed"),
    [(1000, 8 << 30), (300 << 20, 1000)],
    ids=["claims-8-GiB", "holds-300-MiB-claims-1-kB"],
)
def test_zstd_bomb_is_refused(tmp_path: Path, payload_bytes: int, claimed: int) -> None:
    from backports.zstd import compress

    payload = zstd_zeros(payload_bytes) if payload_bytes > 1 << 20 else compress(bytes(payload_bytes))
    path = bomb_mcap(tmp_path / "bomb.mcap", payload, claimed)
    assert path.stat().st_size < 64 * 1024
    before = peak_mib()
    result = runner.invoke(app, ["info", str(path)])
    assert result.exit_code == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("tofnav: error: ") and "chunk" in lines[0], lines
    assert peak_mib() - before < 200


def test_capture_header_claiming_30000_square_is_refused(tmp_path: Path) -> None:
    path = write_capture(tmp_path / "cap", frames=1)
    toml = path / "capture.toml"
    text = toml.read_text()
    text = text.replace(f"width = {CAMERA.width}", "width = 30000")
    text = text.replace(f"height = {CAMERA.height}", "height = 30000")
    toml.write_text(text)
    before = peak_mib()
    with pytest.raises(InputError, match="30000 x 30000"):
        open_recording(path)
    assert peak_mib() - before < 200


def test_image_claiming_100000_square_is_refused(tmp_path: Path) -> None:
    def build(msgs: MessageFactory) -> list:
        depth = image(msgs, T0, np.ones((CAMERA.height, CAMERA.width), np.float32), "32FC1")
        depth.height = depth.width = 100_000
        depth.step = 400_000
        return [
            ("/cam/camera_info", "sensor_msgs/msg/CameraInfo", msgs.camera_info(T0, "camera", CAMERA), T0),
            ("/cam/depth", "sensor_msgs/msg/Image", depth, T0),
        ]

    path = write_bag(tmp_path, "mcap", build)
    before = peak_mib()
    with pytest.raises(InputError, match="100000 x 100000"), open_recording(path) as recording:
        list(recording.frames())
    assert peak_mib() - before < 200

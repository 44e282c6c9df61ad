import time
import types
import zipfile

import numpy as np
import pytest

from tofnav_cli.core.camera import CameraModel
from tofnav_cli.errors import InputError
from tofnav_cli.io.camcube import CamCubeCapture, CamCubeWriter, CaptureInfo, demodulate
from tofnav_cli.io.damage import strict_reading

CAM = CameraModel(8, 6, 10.0, 10.0, 3.5, 2.5, (-0.1, 0.01, 0.0, 0.0, 0.0))
F = 20e6
L = 299_792_458.0 / (2 * F)


def samples(distance: np.ndarray, amplitude: float, offset: float) -> list[np.ndarray]:
    phi = 2 * np.pi * distance / L
    # m_k = B + M cos(phi - ... ) chosen so that atan2(m0 - m2, m1 - m3) = phi
    return [
        offset + amplitude * np.sin(phi),
        offset + amplitude * np.cos(phi),
        offset - amplitude * np.sin(phi),
        offset - amplitude * np.cos(phi),
    ]


def test_demodulation_recovers_amplitude_offset_distance() -> None:
    d = np.linspace(0.1, 7.4, 48, dtype=np.float32).reshape(6, 8)
    out = demodulate(*samples(d, 300.0, 1000.0), F)
    assert pytest.approx(7.4948, abs=1e-4) == L
    assert np.allclose(out.distance, d, atol=1e-4)
    assert np.allclose(out.amplitude, 300.0, rtol=1e-5)
    assert np.allclose(out.offset, 1000.0)


def test_phase_wraps_beyond_unambiguous_range() -> None:
    d = np.full((6, 8), L + 1.0, np.float32)
    out = demodulate(*samples(d, 100.0, 500.0), F)
    assert np.allclose(out.distance, 1.0, atol=1e-4)


@pytest.mark.parametrize("kind", ["distance", "phase"])
def test_capture_round_trip(tmp_path, kind: str) -> None:
    d = np.full((6, 8), 2.0, np.float32)
    d[0, 0] = np.nan
    info = CaptureInfo(8, 6, F, 800.0, kind, CAM)
    with CamCubeWriter(tmp_path / "cap", info) as out:
        for i in range(3):
            if kind == "distance":
                out.write_distance(i * 100, d, np.full_like(d, 300), np.full_like(d, 900))
            else:
                out.write_phase(i * 100, *samples(np.nan_to_num(d, nan=1.0), 300.0, 900.0))
    capture = CamCubeCapture(tmp_path / "cap")
    frames = list(capture.frames())
    assert [f.stamp_ns for f in frames] == [0, 100, 200]
    expected = 2.0 if kind == "distance" else None
    rng = frames[0].range_m
    if expected:
        assert np.isnan(rng[0, 0]) and not frames[0].valid[0, 0]
        assert np.allclose(rng[1:], 2.0, atol=1e-5)
    else:
        assert np.allclose(rng[1:], 2.0, atol=1e-4)
    assert np.allclose(frames[0].amplitude[1:], 300.0, rtol=1e-4)


def test_corrupt_frame_is_named(tmp_path) -> None:
    info = CaptureInfo(8, 6, F, 800.0, "distance", CAM)
    with CamCubeWriter(tmp_path / "cap", info) as out:
        z = np.ones((6, 8), np.float32)
        out.write_distance(0, z, z, z)
    (tmp_path / "cap" / "frames" / "000000.npz").write_bytes(b"garbage")
    with strict_reading(True), pytest.raises(InputError, match=r"000000\.npz: frame 0 is corrupt"):
        list(CamCubeCapture(tmp_path / "cap").frames())
    capture = CamCubeCapture(tmp_path / "cap")
    assert list(capture.frames()) == []
    assert capture.damage is not None and capture.damage.skipped[0].startswith("frame 0 (frame 0 is corrupt")


def test_not_a_capture(tmp_path) -> None:
    with pytest.raises(InputError, match=r"no capture\.toml"):
        CamCubeCapture(tmp_path)


@pytest.mark.parametrize("kind", ["distance", "phase"])
def test_same_capture_written_twice_is_byte_identical(tmp_path, monkeypatch, kind: str) -> None:
    rng = np.random.default_rng(3)
    images = rng.uniform(0.5, 5.0, (3, 4, 6, 8)).astype(np.float32)
    info = CaptureInfo(8, 6, F, 800.0, kind, CAM, extra={"scene": "test"})
    for name in ("a", "b"):
        with CamCubeWriter(tmp_path / name, info) as out:
            for i, frame in enumerate(images):
                if kind == "distance":
                    out.write_distance(i * 100, frame[0], frame[1], frame[2])
                else:
                    out.write_phase(i * 100, *frame)
        # the second capture is written a day later by the clock zip archives read their member times from
        later = types.SimpleNamespace(time=lambda: time.time() + 86_400.0, localtime=time.localtime)
        monkeypatch.setattr(zipfile, "time", later)
    files = sorted(p.relative_to(tmp_path / "a") for p in (tmp_path / "a").rglob("*") if p.is_file())
    frames = [f"frames/{i:06d}.npz" for i in range(3)]
    assert [str(p) for p in files] == ["capture.toml", *frames, "stamps.csv"]
    for rel in files:
        assert (tmp_path / "a" / rel).read_bytes() == (tmp_path / "b" / rel).read_bytes(), rel
    with np.load(tmp_path / "a" / "frames" / "000001.npz") as archive:
        names = ("distance", "amplitude", "intensity") if kind == "distance" else ("m0", "m1", "m2", "m3")
        assert list(archive.keys()) == list(names)
        for j, name in enumerate(names):
            assert np.array_equal(archive[name], images[1, j])

"""Recordings with artifacts: same seed same bytes, the truth of the scene unchanged, every input kind."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from tests.synth.small_camera import SIZE, tiny_config
from tofnav_cli.cli.app import app
from tofnav_cli.io.camcube import CamCubeCapture
from tofnav_cli.io.reader import open_recording
from tofnav_cli.synth.generate import synthesize
from tofnav_cli.synth.truth import GroundTruth

runner = CliRunner()
LEVELS = {
    "noise_law": "inverse",
    "noise_m": 0.02,
    "wiggle_amplitude_m": 0.02,
    "flying_fraction": 0.5,
    "outlier_fraction": 0.01,
    "multipath_m": 0.05,
    "saturation_range_m": 0.6,
    "amplitude_scale": 0.3,
}


def _files(path: Path) -> dict[str, bytes]:
    if path.is_file():
        return {"": path.read_bytes()}
    return {str(p.relative_to(path)): p.read_bytes() for p in sorted(path.rglob("*")) if p.is_file()}


def _synth(out: Path, **kwargs: object) -> Path:
    args: dict[str, object] = {"frames": 3, "seed": 5, "config": tiny_config(), "artifacts": LEVELS}
    args.update(kwargs)
    return synthesize("random", out, **args).truth_dir  # type: ignore[arg-type]


def test_same_seed_byte_identical_and_truth_unchanged_by_artifacts(tmp_path: Path) -> None:
    (tmp_path / "1").mkdir()
    (tmp_path / "2").mkdir()
    a, b = _synth(tmp_path / "1" / "a.mcap"), _synth(tmp_path / "2" / "a.mcap")
    assert _files(tmp_path / "1" / "a.mcap") == _files(tmp_path / "2" / "a.mcap")
    assert _files(a) == _files(b)
    plain = _synth(tmp_path / "plain.mcap", artifacts={})
    for name in ("labels.npy", "range.npy", "grid.npz", "scene.toml"):
        assert (a / name).read_bytes() == (plain / name).read_bytes(), name
    truth_a = json.loads((a / "truth.json").read_text())
    assert truth_a["artifacts"]["noise_law"] == "inverse"
    assert (tmp_path / "1" / "a.mcap").read_bytes() != (tmp_path / "plain.mcap").read_bytes()


def test_measured_range_departs_from_the_truth(tmp_path: Path) -> None:
    truth_dir = _synth(tmp_path / "a.mcap", artifacts={"wiggle_amplitude_m": 0.03, "base": "clean"})
    plain_dir = _synth(tmp_path / "p.mcap", artifacts={"base": "clean"})
    truth = GroundTruth.load(truth_dir)
    ranges = []
    for path in (tmp_path / "a.mcap", tmp_path / "p.mcap"):
        with open_recording(path) as rec:
            ranges.append(np.stack([f.range_m for f in rec.frames()]))
    assert GroundTruth.load(plain_dir).range.tobytes() == truth.range.tobytes()
    ok = np.isfinite(ranges[0]) & np.isfinite(ranges[1])
    diff = (ranges[0] - ranges[1])[ok]
    assert 0.015 < np.abs(diff).max() <= 0.031  # the wiggle, and nothing else, separates them


def test_organized_cloud_kind_reads_back_as_organized_frames(tmp_path: Path) -> None:
    _synth(tmp_path / "c.mcap", kind="cloud", mounting="high", speed_mps=1.0)
    _synth(tmp_path / "d.mcap", mounting="high", speed_mps=1.0)
    with open_recording(tmp_path / "c.mcap") as cloud, open_recording(tmp_path / "d.mcap") as depth:
        for fc, fd in zip(cloud.frames(), depth.frames(), strict=True):
            assert fc.organized and fc.points.shape == (SIZE, SIZE, 3)
            np.testing.assert_allclose(fc.amplitude, fd.amplitude)
            both = fc.valid & fd.valid
            np.testing.assert_allclose(fc.points[both], fd.points[both], atol=2e-3)
    truth = json.loads((tmp_path / "c.mcap.truth" / "truth.json").read_text())
    edge = next(t for t in truth["static_transforms"] if t["child"] == "camera")
    assert edge["translation"][2] == pytest.approx(0.77 - 0.3167, abs=1e-3)
    assert truth["speed_mps"] == 1.0


def test_raw_capture_with_artifacts_demodulates_to_the_distance_capture(tmp_path: Path) -> None:
    _synth(tmp_path / "raw", fmt="camcube", raw_phase=True)
    _synth(tmp_path / "dist", fmt="camcube")
    raw, dist = CamCubeCapture(tmp_path / "raw"), CamCubeCapture(tmp_path / "dist")
    for a, b in zip(raw.frames(), dist.frames(), strict=True):
        np.testing.assert_array_equal(a.valid, b.valid)
        np.testing.assert_allclose(a.range_m[a.valid], b.range_m[b.valid], atol=1e-3)
        np.testing.assert_allclose(a.amplitude[a.valid], b.amplitude[b.valid], rtol=1e-3, atol=0.05)


def test_cli_artifact_flags(tmp_path: Path) -> None:
    config = tmp_path / "tiny.toml"
    config.write_text(f"[camera]\nwidth = {SIZE}\nheight = {SIZE}\n")
    out = tmp_path / "r.mcap"
    args = ["datasets", "synth", "random", "-o", str(out), "--frames", "2", "--seed", "3", "--config", str(config)]
    args += ["--artifact", "noise_law=constant", "--artifact", "noise_m=0.01", "--mounting", "low", "--json"]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    assert json.loads(result.output)["scene"] == "random-3"
    bad = runner.invoke(app, ["datasets", "synth", "flat", "-o", str(tmp_path / "x.mcap"), "--artifact", "nope=1"])
    assert bad.exit_code == 2 and "nope" in bad.output and not (tmp_path / "x.mcap").exists()
    bad = runner.invoke(app, ["datasets", "synth", "flat", "-o", str(tmp_path / "y.mcap"), "--mounting", "roof"])
    assert bad.exit_code == 2 and "roof" in bad.output

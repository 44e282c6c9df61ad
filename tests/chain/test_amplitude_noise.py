"""The amplitude threshold derived from the recording's range noise (amplitude_filter.mode = "noise")."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from tests.synth.small_camera import tiny_config
from tofnav_cli.app.amplitude import resolve_amplitude
from tofnav_cli.chain.amplitude_noise import fit_noise, threshold_for
from tofnav_cli.config import Config
from tofnav_cli.core.frames import ToFFrame
from tofnav_cli.io.reader import open_recording
from tofnav_cli.synth.generate import synthesize

SCALE, FLOOR, LIMIT = 12.5, 0.008, 0.063


def _wall_frames(amplitude_scale: float, count: int = 4, seed: int = 0) -> list[ToFFrame]:
    """A wall 2 m ahead, amplitude from 20 to 4000 across the rows, range noise hypot(12.5 / A, 0.008)."""
    rng = np.random.default_rng(seed)
    height, width = 120, 160
    u = (np.arange(width) - width / 2) / 200.0
    v = (np.arange(height) - height / 2) / 200.0
    rays = np.stack(np.broadcast_arrays(u[None, :], v[:, None], np.ones((height, 1))), axis=-1)
    rays /= np.linalg.norm(rays, axis=-1, keepdims=True)
    amplitude = np.repeat(np.geomspace(20.0, 4000.0, height)[:, None], width, axis=1)
    frames = []
    for _ in range(count):
        noise = np.hypot(SCALE / amplitude, FLOOR) * rng.standard_normal(amplitude.shape)
        rng_m = 2.0 / rays[..., 2] + noise
        frames.append(ToFFrame.from_points(0, "camera", rays * rng_m[..., None], amplitude * amplitude_scale))
    return frames


def test_derived_threshold_on_synthetic_arrays_matches_the_model() -> None:
    fit = fit_noise(_wall_frames(1.0), LIMIT)
    assert fit is not None and fit.threshold is not None
    assert fit.scale == pytest.approx(SCALE, rel=0.05)
    assert fit.floor_m == pytest.approx(FLOOR, rel=0.1)
    expected = threshold_for(SCALE, FLOOR, LIMIT)
    assert expected is not None and expected == pytest.approx(200.0, rel=0.01)
    assert fit.threshold == pytest.approx(expected, rel=0.05)
    assert fit.noise_at(fit.threshold) == pytest.approx(LIMIT, rel=1e-6)


@pytest.mark.parametrize("scale", [0.1, 10.0])
def test_derived_threshold_follows_the_amplitude_units(scale: float) -> None:
    base, scaled = fit_noise(_wall_frames(1.0), LIMIT), fit_noise(_wall_frames(scale), LIMIT)
    assert base is not None and scaled is not None and base.threshold and scaled.threshold
    assert scaled.threshold / base.threshold == pytest.approx(scale, rel=0.02)


def test_no_threshold_when_the_floor_exceeds_the_limit_or_no_data() -> None:
    assert threshold_for(10.0, 0.07, LIMIT) is None
    assert fit_noise([], LIMIT) is None
    flat = ToFFrame.from_points(0, "camera", np.full((1, 50, 3), 1.0), np.full((1, 50), 100.0), organized=False)
    assert fit_noise([flat], LIMIT) is None


def test_threshold_derived_from_a_recording_scales_with_its_amplitude(tmp_path: Path) -> None:
    """The same synthetic recording at 1x and 0.1x the CamCube's amplitude: thresholds 10 to 1 within 10%."""
    config = Config()
    config.amplitude_filter.mode = "noise"
    config.amplitude_filter.noise_limit_m = LIMIT  # the thesis's 200 on the CamCube model
    thresholds = []
    for scale in (1.0, 0.1):
        out = tmp_path / f"a{scale}.mcap"
        synthesize("random", out, frames=3, seed=4, config=tiny_config(), artifacts={"amplitude_scale": scale})
        with open_recording(out) as recording:
            frames = list(recording.frames())
        setting = resolve_amplitude(config, frames[0], frames, calibration=None, where=str(out))
        assert setting.applied and setting.fit is not None
        thresholds.append(setting.config.amplitude_filter.threshold)
    assert thresholds[1] / thresholds[0] == pytest.approx(0.1, rel=0.1)
    assert 100.0 < thresholds[0] < 400.0  # the CamCube's scale: near the thesis's 200


def test_run_reports_the_derived_threshold(tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from tofnav_cli.cli.app import app

    recording = tmp_path / "r.mcap"
    synthesize("random", recording, frames=3, seed=4, config=tiny_config(), artifacts={"amplitude_scale": 0.1})
    cfg = tmp_path / "noise.toml"
    cfg.write_text(f'[amplitude_filter]\nmode = "noise"\nnoise_limit_m = {LIMIT}\n')
    out, report = tmp_path / "run.mcap", tmp_path / "report"
    args = ["process", "bag", str(recording), "-o", str(out), "--config", str(cfg), "--report", str(report), "--json"]
    r = CliRunner().invoke(app, args)
    assert r.exit_code == 0, r.output
    amplitude = json.loads(r.stdout)["amplitude_filter"]
    assert amplitude["applied"] and amplitude["mode"] == "noise" and 10.0 < amplitude["threshold"] < 40.0
    assert amplitude["noise_model"]["frames"] == 3 and amplitude["noise_model"]["limit_m"] == LIMIT
    lines = [line for line in r.stderr.splitlines() if "amplitude threshold" in line]
    assert len(lines) == 1 and f"{amplitude['threshold']:.4g} derived from the range noise of 3 frames" in lines[0]
    assert f"threshold {amplitude['threshold']:g} (mode noise" in (report / "run.html").read_text()

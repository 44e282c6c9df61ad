"""The CamCube model's statistics are the ones it claims."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest

from tofnav_cli.config import CameraConfig
from tofnav_cli.synth.sensor import SensorParams, fixed_pattern, measure, vignetting

PARAMS = SensorParams.of(CameraConfig())
NOISELESS = dataclasses.replace(PARAMS, shot_gain=0.0, read_noise=0.0)


def _wall(distance: float, shape: tuple[int, int] = (16, 16), albedo: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    return np.full(shape, distance), np.full(shape, albedo)


def test_depth_noise_follows_the_model_within_10_percent() -> None:
    rng = np.random.default_rng(1)
    for distance in (1.0, 2.0, 3.5, 5.0):
        r, refl = _wall(distance)
        frames = [measure(r, refl, np.ones(r.shape), PARAMS, rng) for _ in range(300)]
        depth = np.stack([f.distance for f in frames]).astype(np.float64)
        amplitude = np.mean([f.amplitude for f in frames])
        offset = np.mean([f.intensity for f in frames])
        measured = np.sqrt(np.mean(np.var(depth, axis=0)))
        expected = float(PARAMS.expected_depth_std(amplitude, offset))
        assert measured == pytest.approx(expected, rel=0.10), distance


def test_depth_noise_grows_as_amplitude_falls_and_with_background_light() -> None:
    rng = np.random.default_rng(2)
    stds, amplitudes = [], []
    for distance in (1.0, 2.0, 4.0, 6.0):
        r, refl = _wall(distance)
        depth = np.stack([measure(r, refl, np.ones(r.shape), PARAMS, rng).distance for _ in range(60)])
        stds.append(float(np.std(depth, axis=0).mean()))
        amplitudes.append(float(measure(r, refl, np.ones(r.shape), PARAMS, rng).amplitude.mean()))
    assert all(a > b for a, b in itertools.pairwise(amplitudes))
    assert all(a < b for a, b in itertools.pairwise(stds))
    sunny = dataclasses.replace(PARAMS, background=20000.0)
    r, refl = _wall(2.0)
    dark = np.std(
        np.stack([measure(r, refl, np.ones(r.shape), PARAMS, rng).distance for _ in range(60)]), axis=0
    ).mean()
    sun = np.std(np.stack([measure(r, refl, np.ones(r.shape), sunny, rng).distance for _ in range(60)]), axis=0).mean()
    assert sun > 1.5 * dark


def test_wall_sweep_shows_the_configured_wiggling_period_and_amplitude() -> None:
    distances = np.linspace(0.5, 7.0, 1301)
    r = distances[np.newaxis, :]
    m = measure(r, np.full(r.shape, 0.3), np.ones(r.shape), NOISELESS, np.random.default_rng(0))
    error = m.distance[0].astype(np.float64) - distances
    periods = np.linspace(1.0, 3.0, 401)
    residuals = []
    for period in periods:
        phase = 2.0 * np.pi * distances / period
        design = np.column_stack([np.sin(phase), np.cos(phase), np.ones_like(phase)])
        residuals.append(np.linalg.lstsq(design, error, rcond=None)[1][0])
    period = periods[int(np.argmin(residuals))]
    assert period == pytest.approx(NOISELESS.unambiguous_range_m / 4.0, rel=0.05)
    assert 0.5 * (error.max() - error.min()) == pytest.approx(NOISELESS.wiggling_amplitude_m, rel=0.10)
    bigger = dataclasses.replace(NOISELESS, wiggling_amplitude_m=0.06)
    error2 = (
        measure(r, np.full(r.shape, 0.3), np.ones(r.shape), bigger, np.random.default_rng(0)).distance[0] - distances
    )
    assert 0.5 * (error2.max() - error2.min()) == pytest.approx(0.06, rel=0.10)


def test_phase_wraps_at_the_unambiguous_range() -> None:
    wrap = PARAMS.unambiguous_range_m
    assert wrap == pytest.approx(7.49, abs=0.01)
    r = np.array([[7.3, 8.0, 9.0]])
    m = measure(r, np.full(r.shape, 1.0), np.ones(r.shape), NOISELESS, np.random.default_rng(0))
    tol = NOISELESS.wiggling_amplitude_m + 0.005
    assert m.distance[0, 0] == pytest.approx(7.3, abs=tol)
    assert m.distance[0, 1] == pytest.approx(8.0 - wrap, abs=tol)
    assert m.distance[0, 2] == pytest.approx(9.0 - wrap, abs=tol)


def test_mixed_pixel_lies_between_the_two_surfaces() -> None:
    near, far = 1.0, 2.2
    r = np.array([[[near, near, far, far]]])
    refl = np.full(r.shape, 0.5)
    refl[..., 2:] = 0.5 * (far / near) ** 2  # equal returned amplitudes
    d = measure(r, refl, np.ones((1, 1)), NOISELESS, np.random.default_rng(0)).distance[0, 0]
    assert near + 0.3 < d < far - 0.3


def test_ten_frame_average_reduces_white_noise_by_sqrt_ten() -> None:
    rng = np.random.default_rng(3)
    r, refl = _wall(2.5, (32, 32))
    depth = np.stack([measure(r, refl, np.ones(r.shape), PARAMS, rng).distance for _ in range(200)]).astype(np.float64)
    single = np.sqrt(np.mean(np.var(depth, axis=0)))
    averaged = depth.reshape(20, 10, *r.shape).mean(axis=1)
    ten = np.sqrt(np.mean(np.var(averaged, axis=0, ddof=1)))
    assert single / ten == pytest.approx(np.sqrt(10.0), rel=0.12)


def test_saturation_when_a_bright_surface_is_close() -> None:
    r = np.array([[0.25, 2.0]])
    m = measure(r, np.full(r.shape, 1.0), np.ones(r.shape), PARAMS, np.random.default_rng(0))
    assert m.saturated[0, 0] and np.isnan(m.distance[0, 0])
    assert not m.saturated[0, 1] and np.isfinite(m.distance[0, 1])
    assert m.samples.max() <= PARAMS.full_scale


def test_integration_time_scales_amplitude_and_noise() -> None:
    rng = np.random.default_rng(4)
    r, refl = _wall(3.0)
    short = dataclasses.replace(PARAMS, integration_time_us=400.0)
    amp_long = np.mean([measure(r, refl, np.ones(r.shape), PARAMS, rng).amplitude for _ in range(20)])
    amp_short = np.mean([measure(r, refl, np.ones(r.shape), short, rng).amplitude for _ in range(20)])
    assert amp_short == pytest.approx(amp_long / 2.0, rel=0.03)
    std_long = np.std([measure(r, refl, np.ones(r.shape), PARAMS, rng).distance for _ in range(60)], axis=0).mean()
    std_short = np.std([measure(r, refl, np.ones(r.shape), short, rng).distance for _ in range(60)], axis=0).mean()
    assert std_short > 1.2 * std_long


def test_fixed_pattern_and_vignetting() -> None:
    pattern = fixed_pattern(20, 30, PARAMS, seed=5)
    assert np.array_equal(pattern, fixed_pattern(20, 30, PARAMS, seed=5))
    tilt = pattern[:, -1].mean() - pattern[:, 0].mean()
    assert tilt == pytest.approx(PARAMS.fixed_pattern_tilt_m, abs=0.004)
    r, refl = _wall(2.0, (20, 30))
    plain = measure(r, refl, np.ones(r.shape), NOISELESS, np.random.default_rng(0)).distance
    shifted = measure(r, refl, np.ones(r.shape), NOISELESS, np.random.default_rng(0), pattern).distance
    # a delay of the pixel: shifts the distance by the pattern (times the wiggling's slope, 1 +- 0.1)
    assert np.allclose(shifted - plain, pattern, atol=0.15 * np.abs(pattern).max())
    rays = np.array([[[0.0, 0.0, 1.0], [np.sin(0.3), 0.0, np.cos(0.3)]]])
    vig = vignetting(rays, PARAMS)
    assert vig[0, 0] == 1.0 and vig[0, 1] == pytest.approx(np.cos(0.3) ** PARAMS.vignetting_power)


def test_same_generator_seed_same_frame() -> None:
    r, refl = _wall(2.0)
    a = measure(r, refl, np.ones(r.shape), PARAMS, np.random.default_rng(9))
    b = measure(r, refl, np.ones(r.shape), PARAMS, np.random.default_rng(9))
    assert a.samples.tobytes() == b.samples.tobytes()

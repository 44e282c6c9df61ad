"""The terms of the extrinsics' standard deviations (calibration/uncertainty.py), on small linear fits."""

from __future__ import annotations

import numpy as np

from tofnav_cli.calibration.uncertainty import covariance_terms, depth_error_m
from tofnav_cli.core.depth_correction import DepthCorrection


def _line_fit(rng: np.random.Generator, groups: int, per_group: int, shared_m: float) -> tuple[float, float, float]:
    """A line y = a + b x fitted to points whose errors share a part per group (a surface's error).

    Returns the error of the fitted offset, its white std and its model std."""
    x = rng.uniform(-1.0, 1.0, groups * per_group)
    group = np.repeat(np.arange(groups), per_group)
    noise = rng.normal(0.0, 0.01, len(x)) + rng.normal(0.0, shared_m, groups)[group]
    jac = np.column_stack([np.ones_like(x), x])
    fit, *_ = np.linalg.lstsq(jac, noise, rcond=None)
    residuals = noise - jac @ fit
    sigma = float(np.sqrt(residuals @ residuals / (len(x) - 2)))
    terms = covariance_terms(jac, residuals, np.ones(len(x)), sigma, group, np.zeros(len(x)), 0.0, 1.0)
    return float(fit[0]), float(np.sqrt(terms.white[0, 0])), float(np.sqrt(terms.model[0, 0]))


def test_residuals_sharing_a_surface_widen_the_std_to_its_coverage() -> None:
    rng = np.random.default_rng(4)
    trials = [_line_fit(rng, groups=30, per_group=40, shared_m=0.005) for _ in range(300)]
    error = np.abs([t[0] for t in trials])
    white = np.mean(error <= 2 * np.array([t[1] for t in trials]))
    model = np.mean(error <= 2 * np.array([t[2] for t in trials]))
    assert white < 0.6  # the textbook std: about a third of the true spread here
    assert 0.9 <= model <= 0.99
    # independent errors: the model keeps the textbook std
    independent = [_line_fit(rng, groups=30, per_group=40, shared_m=0.0) for _ in range(20)]
    assert all(abs(m / w - 1.0) < 0.5 for _, w, m in independent)


def test_a_range_bias_that_moves_a_parameter_is_added_in_full() -> None:
    x = np.linspace(-1.0, 1.0, 50)
    jac = np.column_stack([np.ones_like(x), x])
    residuals = np.zeros(50)
    # a bias that changes every residual by -1 per metre is the offset parameter moved by 1 per metre
    terms = covariance_terms(jac, residuals + 1e-3, np.ones(50), 0.01, np.arange(50), -np.ones(50), 0.002, 3.0)
    assert np.isclose(np.sqrt(terms.depth_bias[0, 0]), 0.002) and np.isclose(terms.depth_bias[1, 1], 0.0)
    assert np.allclose(terms.std(), 3.0 * terms.model_std())
    assert terms.summary()["inflation"] == 3.0


def test_depth_error_from_the_correction() -> None:
    correction = DepthCorrection(7.5, 0.0, 0.0, [0.0], [0.0], 0.0, None, harmonics=[4])
    assert depth_error_m(None, 0.022) == 0.022
    correction.fit = {"rms_of_means_after_m": 0.0006}
    assert depth_error_m(correction, 0.022) == 0.0006
    correction.fit["check"] = {"rms_of_means_after_m": 0.0009, "rms_after_m": 0.0015}
    assert depth_error_m(correction, 0.022) == 0.0009

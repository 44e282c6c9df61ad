"""Honest standard deviations of a least-squares calibration: the terms the textbook covariance leaves out.

The covariance sigma^2 (J^T J)^-1 assumes independent residuals of one variance. Two things break that
in the laser -> ToF calibrations:

- residuals that share a ToF surface share its error (a board plane per pose; the same patch of a
  wall seen in every frame of a static robot): the errors are correlated within such a group, and the
  covariance is the cluster-robust (sandwich) form A^-1 (sum_g J_g^T r_g r_g^T J_g) A^-1 G / (G - 1),
  taken when it is larger;
- a systematic range error of the ToF camera that the depth correction leaves (or, without one, the
  camera's whole systematic error) moves every ToF surface along its rays: the shift of the solution
  that a bias of one standard deviation causes is added as a rank-one term.

What the two leave out is measured against repeated synthetic trials (scripts/calibration_coverage.py)
and applied as one inflation factor per method (docs/calibration.md, coverage).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from tofnav_cli.core.depth_correction import DepthCorrection

Array = npt.NDArray[np.float64]
# the systematic range error a depth correction fitted on a wall leaves, when the correction does not say
# (docs/calibration.md: 1.5 mm per pixel on the noise-free check, under 1 mm as the image median)
CORRECTED_DEPTH_ERROR_M = 0.0015


@dataclass(frozen=True)
class CovarianceTerms:
    """The parts of a calibration's covariance (same basis, same units), and the inflation applied."""

    white: Array  # sigma^2 (J^T W J)^-1: independent residuals
    clustered: Array  # sandwich over groups of residuals that share a ToF surface
    depth_bias: Array  # rank one: a range bias of ``depth_error_m`` on every ToF point
    depth_error_m: float
    inflation: float

    @property
    def model(self) -> Array:
        """The larger of the white and clustered forms, plus the depth-bias term, before inflation."""
        base = self.clustered if np.trace(self.clustered) > np.trace(self.white) else self.white
        out: Array = base + self.depth_bias
        return out

    @property
    def total(self) -> Array:
        out: Array = self.model * self.inflation**2
        return out

    def std(self) -> Array:
        out: Array = np.sqrt(np.abs(np.diag(self.total)))
        return out

    def model_std(self) -> Array:
        out: Array = np.sqrt(np.abs(np.diag(self.model)))
        return out

    def in_basis(self, basis: Array) -> CovarianceTerms:
        """The same terms for the full parameters, from a fit in the columns of ``basis`` (n x k)."""

        def full(m: Array) -> Array:
            out: Array = basis @ m @ basis.T
            return out

        return CovarianceTerms(
            full(self.white), full(self.clustered), full(self.depth_bias), self.depth_error_m, self.inflation
        )

    def summary(self) -> dict[str, object]:
        """Per axis (rotations about the laser's x, y, z in deg, translations along them in m): each term's
        standard deviation, and the inflation; what the files and ``--json`` record beside the std."""

        def split(m: Array) -> dict[str, list[float]]:
            std = np.sqrt(np.abs(np.diag(m)))
            return {
                "rotation_std_deg": [float(np.degrees(v)) for v in std[:3]],
                "translation_std_m": [float(v) for v in std[3:]],
            }

        return {
            "independent_residuals": split(self.white),
            "residuals_shared_by_a_surface": split(self.clustered),
            "depth_bias": {"range_error_m": self.depth_error_m, **split(self.depth_bias)},
            "model": split(self.model),
            "inflation": self.inflation,
        }


def covariance_terms(
    jac: Array,
    residuals: Array,
    weights: Array,
    sigma: float,
    groups: npt.NDArray[np.int64],
    bias_jac: Array,
    depth_error_m: float,
    inflation: float,
    prior_information: Array | None = None,
) -> CovarianceTerms:
    """The covariance terms of a solution with Jacobian ``jac`` (n x k) of the residuals (n).

    ``weights`` are the robust weights (1 inside the Huber limit), ``groups`` the group of each
    residual, ``bias_jac`` (n) the change of each residual per metre of range bias on the ToF points,
    ``prior_information`` (k x k) the inverse covariance of a prior, if the fit has one.
    """
    k = jac.shape[1]
    info = (jac.T * weights) @ jac / sigma**2
    if prior_information is not None:
        info = info + prior_information
    try:
        inverse: Array = np.asarray(np.linalg.inv(info), np.float64)
    except np.linalg.LinAlgError:
        inf = np.full((k, k), np.inf)
        return CovarianceTerms(inf, inf, inf, depth_error_m, inflation)
    scores = jac * (weights * residuals / sigma**2)[:, None]
    labels, index = np.unique(groups, return_inverse=True)
    per_group = np.zeros((len(labels), k))
    np.add.at(per_group, index, scores)
    meat = per_group.T @ per_group
    count = len(labels)
    clustered = inverse @ meat @ inverse * (count / (count - 1) if count > 1 else 1.0)
    # the solution's shift per metre of bias: d x = -(J^T W J)^-1 J^T W d r
    shift = -inverse @ ((jac.T * weights) @ bias_jac / sigma**2)
    depth_bias = np.outer(shift, shift) * depth_error_m**2
    return CovarianceTerms(inverse, clustered, depth_bias, depth_error_m, inflation)


def depth_error_m(correction: DepthCorrection | None, uncorrected_m: float) -> float:
    """The systematic range error left in the ToF points, as a surface sees it: the image-median error per
    distance that the correction leaves (on its check capture, else on its fit data; the per-pixel rest
    averages out over a surface's pixels); without a correction the camera's uncorrected error."""
    if correction is None:
        return uncorrected_m
    fit = correction.fit
    check = fit.get("check")
    for figures in (check, fit):
        if isinstance(figures, dict) and "rms_of_means_after_m" in figures:
            return float(figures["rms_of_means_after_m"])
    return CORRECTED_DEPTH_ERROR_M

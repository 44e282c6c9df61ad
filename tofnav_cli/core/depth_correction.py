"""The depth correction a calibration fits and the chain applies (thesis 3.1.2, 4.1).

The error of a measured radial distance d at a pixel p with amplitude A is

    e(d, A, p) = c0 + c1 d + sum_k (a_k cos(2 pi k d / L) + b_k sin(2 pi k d / L)) + cA ln(A / A_ref) + o[p]

with L the unambiguous range; the corrected distance is d - e. The fit is in
:mod:`tofnav_cli.calibration.depth`, the file format in :mod:`tofnav_cli.io.calibration_files`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from tofnav_cli.core.arrays import FloatArray
from tofnav_cli.core.frames import ToFFrame
from tofnav_cli.errors import InputError

Array = npt.NDArray[np.float64]
DEPTH_CORRECTION_KIND = "tofnav_depth_correction"
HARMONICS = (2, 4, 8)
AMPLITUDE_REF = 1000.0


def harmonic_terms(distance: Array, unambiguous_range_m: float, harmonics: list[int]) -> list[tuple[Array, Array]]:
    """cos and sin of 2 pi k d / L for each harmonic k. A harmonic twice the one before comes from the
    double-angle formulas instead of new trigonometric calls, which are most of a fit's time on a wall
    capture of millions of pixel means."""
    terms: list[tuple[Array, Array]] = []
    previous = 0
    for k in harmonics:
        if terms and k == 2 * previous:
            c, s = terms[-1]
            terms.append((2.0 * c * c - 1.0, 2.0 * s * c))
        else:
            arg = 2.0 * np.pi * k * distance / unambiguous_range_m
            terms.append((np.cos(arg), np.sin(arg)))
        previous = k
    return terms


@dataclass
class DepthCorrection:
    unambiguous_range_m: float
    constant_m: float
    slope: float
    cos_m: list[float]
    sin_m: list[float]
    amplitude_term_m: float
    pixel_offset_m: npt.NDArray[np.float32] | None
    harmonics: list[int] = field(default_factory=lambda: list(HARMONICS))
    amplitude_ref: float = AMPLITUDE_REF
    valid_range_m: tuple[float, float] = (0.5, 7.0)
    fit: dict[str, Any] = field(default_factory=dict)

    def global_error(self, distance: Array, amplitude: Array) -> Array:
        d = np.asarray(distance, np.float64)
        out = self.constant_m + self.slope * d
        terms = harmonic_terms(d, self.unambiguous_range_m, self.harmonics)
        for (cos_k, sin_k), a, b in zip(terms, self.cos_m, self.sin_m, strict=True):
            out = out + a * cos_k + b * sin_k
        amp = np.maximum(np.asarray(amplitude, np.float64), 1.0)
        result: Array = out + self.amplitude_term_m * np.log(amp / self.amplitude_ref)
        return result

    def error(self, distance: Array, amplitude: Array) -> Array:
        out = self.global_error(distance, amplitude)
        if self.pixel_offset_m is not None:
            if out.shape[-2:] != self.pixel_offset_m.shape:
                raise InputError(
                    f"depth correction is for {self.pixel_offset_m.shape[1]}x{self.pixel_offset_m.shape[0]} "
                    f"images, not {out.shape[-1]}x{out.shape[-2]}"
                )
            out = out + self.pixel_offset_m
        return out


def apply_depth_correction(
    distance: FloatArray, amplitude: FloatArray, correction: DepthCorrection
) -> npt.NDArray[np.float32]:
    """Radial distance image (H x W, metres) -> corrected distance; NaN stays NaN."""
    d = np.asarray(distance, np.float64)
    out: npt.NDArray[np.float32] = (d - correction.error(d, np.asarray(amplitude, np.float64))).astype(np.float32)
    return out


def correct_frame(frame: ToFFrame, correction: DepthCorrection) -> ToFFrame:
    """The frame with every point moved along its ray to the corrected distance."""
    rng = frame.range_m
    corrected = apply_depth_correction(rng, frame.amplitude, correction)
    out = frame.copy()
    with np.errstate(invalid="ignore", divide="ignore"):
        scale = np.where(frame.valid, corrected / rng, np.nan)
    out.points = (frame.points * scale[..., np.newaxis]).astype(np.float32)
    out.valid = frame.valid & np.isfinite(out.points).all(axis=2)
    return out

"""The amplitude threshold that follows the sensor (``amplitude_filter.mode = "noise"``, sections 3.1.2, 3.2.1).

The thesis's 200 is a CamCube number; what the filter means is "drop pixels whose range is too noisy to
use". This module fits the chain's noise model, ``hypot(scale / amplitude, floor)`` (``average.range_noise``),
to the recording itself and returns the amplitude at which that noise reaches a stated limit.

The spread is measured on each frame alone, so a moving camera serves as well as a static one: along an
image row the range of a surface changes smoothly (on the ground by far less than a millimetre per pixel
within 5 m), so the second difference ``r[c-1] - 2 r[c] + r[c+1]`` is the noise of the three pixels, std
``sqrt(6)`` times one pixel's. Per amplitude bin the std is the median absolute deviation (depth edges and
flying pixels are outliers to it), and the model is fitted to the bins by least squares on the relative
error of the variance.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from tofnav_cli.chain.average import pixel_noise
from tofnav_cli.core.arrays import finite_points
from tofnav_cli.core.frames import ToFFrame

Array = npt.NDArray[np.float64]
BINS_PER_DECADE = 8
MIN_BIN_SAMPLES = 200
MAD_TO_STD = 1.4826
SECOND_DIFFERENCE_GAIN = math.sqrt(6.0)


@dataclass(frozen=True)
class NoiseFit:
    """The fitted model, the amplitude at which it reaches the limit, and what it was fitted on."""

    scale: float  # range noise std x amplitude at low amplitude (m x the recording's amplitude units)
    floor_m: float  # range noise std at high amplitude (m)
    limit_m: float
    threshold: float | None  # None: the floor itself exceeds the limit
    samples: int
    bins: int

    def noise_at(self, amplitude: float) -> float:
        return float(pixel_noise(float(amplitude), self.scale, self.floor_m))


def row_second_differences(frame: ToFFrame) -> tuple[Array, Array]:
    """Amplitude of each pixel with both row neighbours valid, and the second difference of the ranges."""
    valid = frame.valid & finite_points(frame.points) & np.isfinite(frame.amplitude)
    if not frame.organized or valid.shape[1] < 3:
        return np.zeros(0), np.zeros(0)
    rng = np.linalg.norm(frame.points.astype(np.float64), axis=-1)
    both = valid[:, :-2] & valid[:, 1:-1] & valid[:, 2:]
    d2 = rng[:, :-2] - 2.0 * rng[:, 1:-1] + rng[:, 2:]
    amplitude = frame.amplitude[:, 1:-1].astype(np.float64)
    keep = both & (amplitude > 0)
    return amplitude[keep], d2[keep]


def binned_noise(amplitude: Array, d2: Array) -> tuple[Array, Array, int]:
    """Median amplitude and robust range-noise std of each log-spaced amplitude bin with enough samples."""
    if amplitude.size == 0:
        return np.zeros(0), np.zeros(0), 0
    logs = np.log10(amplitude)
    index = np.floor((logs - logs.min()) * BINS_PER_DECADE).astype(np.int64)
    centres, sigmas = [], []
    used = 0
    for b in np.unique(index):
        members = index == b
        if int(members.sum()) < MIN_BIN_SAMPLES:
            continue
        values = d2[members]
        mad = float(np.median(np.abs(values - np.median(values))))
        centres.append(float(np.median(amplitude[members])))
        sigmas.append(MAD_TO_STD * mad / SECOND_DIFFERENCE_GAIN)
        used += int(members.sum())
    return np.asarray(centres), np.asarray(sigmas), used


def fit_model(centres: Array, sigmas: Array) -> tuple[float, float]:
    """(scale, floor) of ``sigma^2 = scale^2 / A^2 + floor^2``, each square kept non-negative."""
    ok = (sigmas > 0) & (centres > 0)
    x, y = 1.0 / centres[ok] ** 2, sigmas[ok] ** 2
    if x.size == 0:
        raise ValueError("no amplitude bin with a positive noise")
    w = 1.0 / y  # relative error of the variance: the quiet bins count as much as the noisy ones
    design = np.stack([x * w, w], axis=1)
    (a, b), *_ = np.linalg.lstsq(design, y * w, rcond=None)
    if a < 0.0:
        a, b = 0.0, float(np.sum(w * w * y) / np.sum(w * w))
    elif b < 0.0:
        a, b = float(np.sum(w * w * x * y) / np.sum(w * w * x * x)), 0.0
    return math.sqrt(max(a, 0.0)), math.sqrt(max(b, 0.0))


def threshold_for(scale: float, floor_m: float, limit_m: float) -> float | None:
    """The amplitude at which ``hypot(scale / A, floor)`` equals the limit (None when the floor exceeds it)."""
    if floor_m >= limit_m:
        return None
    return scale / math.sqrt(limit_m * limit_m - floor_m * floor_m)


def fit_noise(frames: Iterable[ToFFrame], limit_m: float) -> NoiseFit | None:
    """The noise model of the frames and its threshold; None when no bin holds enough samples."""
    amplitudes, differences = [], []
    for frame in frames:
        a, d = row_second_differences(frame)
        amplitudes.append(a)
        differences.append(d)
    centres, sigmas, used = binned_noise(
        np.concatenate(amplitudes) if amplitudes else np.zeros(0),
        np.concatenate(differences) if differences else np.zeros(0),
    )
    if centres.size < 2:
        return None
    scale, floor = fit_model(centres, sigmas)
    return NoiseFit(scale, floor, limit_m, threshold_for(scale, floor, limit_m), used, int(centres.size))

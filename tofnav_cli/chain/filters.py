"""Per-pixel filters on the image grid: amplitude (3.2.1), jump edges (3.1.2), pass-through (4.2).

Each returns the new validity mask; invalid pixels of ``points`` are set to NaN by the pipeline.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

BoolImage = npt.NDArray[np.bool_]
Points = npt.NDArray[np.float32]


def amplitude_filter(valid: BoolImage, amplitude: npt.NDArray[np.float32], threshold: float) -> BoolImage:
    """Keep pixels whose amplitude is at least ``threshold`` (camera units, section 3.2.1)."""
    with np.errstate(invalid="ignore"):
        keep: BoolImage = valid & (amplitude >= threshold)
    return keep


def pass_through(valid: BoolImage, points: Points, min_m: float, max_m: float) -> BoolImage:
    """Keep pixels whose radial distance lies in [min_m, max_m] (PCL PassThrough on the range)."""
    rng = np.linalg.norm(points, axis=-1)
    with np.errstate(invalid="ignore"):
        keep: BoolImage = valid & (rng >= min_m) & (rng <= max_m)
    return keep


def jump_edge_filter(
    valid: BoolImage, points: Points, max_angle_deg: float, min_jump_m: float = 0.0
) -> BoolImage:
    """Drop flying pixels: a pixel goes when, towards any valid 4-neighbour, the vector to that neighbour
    lies within ``max_angle_deg`` of the pixel's line of sight and is longer than ``min_jump_m`` (shorter
    steps are range noise on a surface facing the camera; section 3.1.2, jump edges).

    A surface seen at grazing incidence has neighbour vectors close to the line of sight too: with the
    default 8 degrees, flat ground is kept out to ``height / tan(8 deg)`` from the camera.
    """
    if points.shape[0] < 2 or points.shape[1] < 2:
        return valid.copy()
    p = np.where(valid[..., None], points, np.nan).astype(np.float64)
    norm = np.linalg.norm(p, axis=-1)
    ray = p / norm[..., None]
    cos_limit = np.cos(np.deg2rad(max_angle_deg))
    drop = np.zeros(valid.shape, dtype=np.bool_)
    for axis in (0, 1):
        diff = np.diff(p, axis=axis)  # neighbour (i+1) minus pixel (i)
        length = np.linalg.norm(diff, axis=-1)
        with np.errstate(invalid="ignore", divide="ignore"):
            lo = ray.take(range(p.shape[axis] - 1), axis=axis)
            hi = ray.take(range(1, p.shape[axis]), axis=axis)
            cos_lo = np.abs(np.sum(lo * diff, axis=-1)) / length
            cos_hi = np.abs(np.sum(hi * diff, axis=-1)) / length
            edge_lo = (cos_lo > cos_limit) & (length > max(min_jump_m, 0.0))
            edge_hi = (cos_hi > cos_limit) & (length > max(min_jump_m, 0.0))
        if axis == 0:
            drop[:-1] |= edge_lo
            drop[1:] |= edge_hi
        else:
            drop[:, :-1] |= edge_lo
            drop[:, 1:] |= edge_hi
    keep: BoolImage = valid & ~drop
    return keep

"""Per-pixel filters on the image grid: amplitude (3.2.1), jump edges (3.1.2), pass-through (4.2).

Each returns the new validity mask; invalid pixels of ``points`` are set to NaN by the pipeline.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from numba import njit

import tofnav_cli.core.compiled  # noqa: F401  (a compilation at run time says so)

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


@njit(cache=True, nogil=True)
def _pass_through_kernel(
    valid: BoolImage,
    points: Points,
    min_m: float,
    max_m: float,
    rot: npt.NDArray[np.float64],
    trans: npt.NDArray[np.float64],
) -> tuple[BoolImage, Points, npt.NDArray[np.float64]]:
    height, width = valid.shape
    keep = np.zeros((height, width), np.bool_)
    out = np.full((height, width, 3), np.nan, np.float32)
    base = np.full((height, width, 3), np.nan)
    lo = np.float32(min_m)
    hi = np.float32(max_m)
    for r in range(height):
        for c in range(width):
            if not valid[r, c]:
                continue
            x, y, z = points[r, c, 0], points[r, c, 1], points[r, c, 2]
            rng = np.sqrt(x * x + y * y + z * z)  # float32, as numpy's norm of the float32 points
            if not (rng >= lo and rng <= hi):
                continue
            keep[r, c] = True
            out[r, c, 0], out[r, c, 1], out[r, c, 2] = x, y, z
            px, py, pz = np.float64(x), np.float64(y), np.float64(z)
            for k in range(3):
                base[r, c, k] = rot[k, 0] * px + rot[k, 1] * py + rot[k, 2] * pz + trans[k]
    return keep, out, base


def pass_through_to_base(
    valid: BoolImage, points: Points, min_m: float, max_m: float, base_from_camera: npt.NDArray[np.float64]
) -> tuple[BoolImage, Points, npt.NDArray[np.float64]]:
    """:func:`pass_through`, the kept points (NaN elsewhere) and the same points in the base frame, in
    one pass: the mask, the H x W x 3 camera points (float32) and base points (float64)."""
    m = np.asarray(base_from_camera, np.float64)
    return _pass_through_kernel(
        np.ascontiguousarray(valid),
        np.ascontiguousarray(points, dtype=np.float32),
        float(min_m),
        float(max_m),
        np.ascontiguousarray(m[:3, :3]),
        np.ascontiguousarray(m[:3, 3]),
    )


@njit(cache=True, nogil=True)
def _edge(
    p: npt.NDArray[np.float64],
    ray: npt.NDArray[np.float64],
    i: int,
    j: int,
    k: int,
    m: int,
    cos_limit: float,
    min_jump: float,
) -> tuple[bool, bool]:
    """For the pixel pair (i, j) -> (k, m): is it an edge seen from the first, and seen from the second."""
    dx = p[k, m, 0] - p[i, j, 0]
    dy = p[k, m, 1] - p[i, j, 1]
    dz = p[k, m, 2] - p[i, j, 2]
    length = np.sqrt(dx * dx + dy * dy + dz * dz)
    if not length > min_jump:  # also NaN (an invalid pixel)
        return False, False
    lo = abs(ray[i, j, 0] * dx + ray[i, j, 1] * dy + ray[i, j, 2] * dz) / length
    hi = abs(ray[k, m, 0] * dx + ray[k, m, 1] * dy + ray[k, m, 2] * dz) / length
    return lo > cos_limit, hi > cos_limit


@njit(cache=True, nogil=True)
def _step(p: npt.NDArray[np.float64], i: int, j: int, k: int, m: int) -> tuple[float, float, float]:
    return p[k, m, 0] - p[i, j, 0], p[k, m, 1] - p[i, j, 1], p[k, m, 2] - p[i, j, 2]


@njit(cache=True, nogil=True)
def _alike(a: tuple[float, float, float], b: tuple[float, float, float], tolerance: float) -> bool:
    """Two steps between neighbouring points alike: their difference within ``tolerance`` of the longer."""
    d = np.sqrt((a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2 + (a[2] - b[2]) ** 2)
    longer = max(np.sqrt(a[0] ** 2 + a[1] ** 2 + a[2] ** 2), np.sqrt(b[0] ** 2 + b[1] ** 2 + b[2] ** 2))
    return bool(d <= tolerance * longer)  # NaN (an invalid pixel): not alike


@njit(cache=True, nogil=True)
def _kept_on_axis(
    p: npt.NDArray[np.float64],
    rng: npt.NDArray[np.float64],
    r: int,
    c: int,
    dr: int,
    dc: int,
    min_jump: float,
    smooth: float,
    slivers: bool,
) -> bool:
    """Whether the pixel (r, c), an edge towards a neighbour along the axis (dr, dc), is kept anyway.

    A sliver: both neighbours on the axis lie farther than it by more than the jump (a thin upright seen
    against the background). A smooth surface, along the image columns only: the steps to the neighbours
    above and below are alike (a horizontal surface at grazing incidence, the ground or a kerb top, whose
    rows lie far apart in range but continue each other).
    """
    height, width = rng.shape
    r0, c0, r1, c1 = r - dr, c - dc, r + dr, c + dc
    if not (0 <= r0 < height and 0 <= c0 < width and 0 <= r1 < height and 0 <= c1 < width):
        return False
    if slivers and rng[r0, c0] - rng[r, c] > min_jump and rng[r1, c1] - rng[r, c] > min_jump:
        return True
    if smooth <= 0.0:
        return False
    return dr != 0 and _alike(_step(p, r0, c0, r, c), _step(p, r, c, r1, c1), smooth)


@njit(cache=True, nogil=True)
def _jump_edges(
    valid: npt.NDArray[np.bool_],
    points: npt.NDArray[np.float32],
    cos_limit: float,
    min_jump: float,
    smooth: float,
    slivers: bool,
) -> npt.NDArray[np.bool_]:
    height, width = valid.shape
    p = np.full((height, width, 3), np.nan)
    ray = np.full((height, width, 3), np.nan)
    rng = np.full((height, width), np.nan)
    for r in range(height):
        for c in range(width):
            if valid[r, c]:
                x = np.float64(points[r, c, 0])
                y = np.float64(points[r, c, 1])
                z = np.float64(points[r, c, 2])
                norm = np.sqrt(x * x + y * y + z * z)
                p[r, c, 0] = x
                p[r, c, 1] = y
                p[r, c, 2] = z
                rng[r, c] = norm
                if norm > 0.0:
                    ray[r, c, 0] = x / norm
                    ray[r, c, 1] = y / norm
                    ray[r, c, 2] = z / norm
    keep = valid.copy()
    for r in range(height):
        for c in range(width):
            if not valid[r, c]:
                continue
            for dr, dc in ((1, 0), (0, 1)):
                edge = False
                for sign in (-1, 1):
                    k, m = r + sign * dr, c + sign * dc
                    if 0 <= k < height and 0 <= m < width and _edge(p, ray, r, c, k, m, cos_limit, min_jump)[0]:
                        edge = True
                if edge and not _kept_on_axis(p, rng, r, c, dr, dc, min_jump, smooth, slivers):
                    keep[r, c] = False
    return keep


def jump_edge_filter(
    valid: BoolImage,
    points: Points,
    max_angle_deg: float,
    min_jump_m: float = 0.0,
    smooth_tolerance: float = 0.0,
    keep_slivers: bool = False,
) -> BoolImage:
    """Drop flying pixels: a pixel goes when, towards any valid 4-neighbour, the vector to that neighbour
    lies within ``max_angle_deg`` of the pixel's line of sight and is longer than ``min_jump_m`` (shorter
    steps are range noise on a surface facing the camera; section 3.1.2, jump edges).

    A surface seen at grazing incidence has neighbour vectors close to the line of sight too: with the
    default 8 degrees, flat ground is kept out to ``height / tan(8 deg)`` from the camera, unless
    ``smooth_tolerance`` > 0: a pixel whose steps to its neighbours above and below stay alike (within that
    fraction of the longer) is on a smooth surface, kept. ``keep_slivers``:
    a pixel nearer than both its neighbours along the axis by more than the jump is kept (a thin upright).
    """
    if points.shape[0] < 2 or points.shape[1] < 2:
        return valid.copy()
    keep: BoolImage = _jump_edges(
        np.ascontiguousarray(valid),
        np.ascontiguousarray(points, dtype=np.float32),
        float(np.cos(np.deg2rad(max_angle_deg))),
        float(max(min_jump_m, 0.0)),
        float(max(smooth_tolerance, 0.0)),
        bool(keep_slivers),
    )
    return keep

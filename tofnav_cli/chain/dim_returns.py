"""Obstacle evidence among the returns that the amplitude filter removed (``dim_obstacle_sigmas``).

One compiled pass over the image that looks only at the removed returns (a few per cent of a bright
frame, most of a dark one), then a 3 x 3 support count over the candidates it found. The rule itself is
described in :func:`tofnav_cli.chain.stages.dim_obstacles`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import numpy.typing as npt
from numba import njit

from tofnav_cli.chain.average import pixel_noise
from tofnav_cli.config import AverageFilterConfig, PassThroughConfig, TraversabilityConfig

BoolImage = npt.NDArray[np.bool_]


class DimRule(NamedTuple):
    """The thresholds of the rule, in metres (heights in the base frame) and std of range noise."""

    sigmas: float
    min_error_m: float
    max_step_m: float
    robot_height_m: float
    support: int
    min_range_m: float
    max_range_m: float
    noise_scale: float
    noise_floor_m: float
    min_jump_m: float  # <= 0: no jump test


def dim_rule(
    t: TraversabilityConfig, noise: AverageFilterConfig, reach: PassThroughConfig, min_jump_m: float | None
) -> DimRule:
    """The rule's thresholds from the configuration; ``min_jump_m`` None when the jump-edge filter is off."""
    return DimRule(
        sigmas=t.dim_obstacle_sigmas,
        min_error_m=t.step_range_error_m,
        max_step_m=t.max_step_m,
        robot_height_m=t.robot_height_m,
        support=t.dim_obstacle_support,
        min_range_m=reach.min_m,
        max_range_m=reach.max_m,
        noise_scale=noise.noise_scale,
        noise_floor_m=noise.noise_floor_m,
        min_jump_m=-1.0 if min_jump_m is None else min_jump_m,
    )


class DimEvidence(NamedTuple):
    """The dim obstacle pixels, their camera points (float32) and base points (float64, only read at
    ``mask``: other pixels hold NaN or a candidate that lacked support)."""

    mask: BoolImage
    points: npt.NDArray[np.float32]
    base: npt.NDArray[np.float64]


@njit(cache=True, nogil=True, inline="always")
def _range32(points: npt.NDArray[np.float32], r: int, c: int) -> np.float32:
    x, y, z = points[r, c, 0], points[r, c, 1], points[r, c, 2]
    return np.float32(np.sqrt(x * x + y * y + z * z))  # float32, as numpy's norm of float32 points


@njit(cache=True, nogil=True, inline="always")
def _ranged(valid: BoolImage, points: npt.NDArray[np.float32], r: int, c: int) -> bool:
    p = points[r, c]
    return bool(valid[r, c]) and np.isfinite(p[0]) and np.isfinite(p[1]) and np.isfinite(p[2])


@njit(cache=True, nogil=True)
def _beside_a_jump(
    r: int,
    c: int,
    valid: BoolImage,
    returned: BoolImage,
    points: npt.NDArray[np.float32],
    own: np.float32,
    min_jump: np.float32,
) -> bool:
    """Has the pixel a kept 4-neighbour whose range differs from its own by more than ``min_jump``?"""
    height, width = valid.shape
    for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1)):
        rr, cc = r + dr, c + dc
        if not (0 <= rr < height and 0 <= cc < width and returned[rr, cc] and _ranged(valid, points, rr, cc)):
            continue
        if abs(_range32(points, rr, cc) - own) > min_jump:
            return True
    return False


@njit(cache=True, nogil=True, error_model="numpy")
def _candidates(
    valid: BoolImage,
    returned: BoolImage,
    points: npt.NDArray[np.float32],
    amplitude: npt.NDArray[np.floating],
    rot: npt.NDArray[np.float64],
    trans: npt.NDArray[np.float64],
    sigmas: float,
    min_error: float,
    max_step: float,
    robot_height: float,
    lo: float,
    hi: float,
    scale: float,
    floor_m: float,
    min_jump: float,
    base: npt.NDArray[np.float64],
) -> BoolImage:
    height, width = valid.shape
    found = np.zeros((height, width), np.bool_)
    lo32, hi32, jump32 = np.float32(lo), np.float32(hi), np.float32(min_jump)
    for r in range(height):
        for c in range(width):
            if returned[r, c] or not _ranged(valid, points, r, c):
                continue
            own = _range32(points, r, c)
            if min_jump > 0.0 and _beside_a_jump(r, c, valid, returned, points, own, jump32):
                continue
            if not (own >= lo32 and own <= hi32):
                continue
            px, py, pz = np.float64(points[r, c, 0]), np.float64(points[r, c, 1]), np.float64(points[r, c, 2])
            bx = rot[0, 0] * px + rot[0, 1] * py + rot[0, 2] * pz + trans[0]
            by = rot[1, 0] * px + rot[1, 1] * py + rot[1, 2] * pz + trans[1]
            bz = rot[2, 0] * px + rot[2, 1] * py + rot[2, 2] * pz + trans[2]
            if scale > 0.0:
                sigma = np.float64(np.float32(pixel_noise(np.float64(amplitude[r, c]), scale, floor_m)))
            else:
                sigma = np.float64(np.float32(floor_m))
            error = max(sigmas * sigma, min_error)
            dx, dy, dz = bx - trans[0], by - trans[1], bz - trans[2]  # from the camera, at trans in base
            length = np.sqrt(dx * dx + dy * dy + dz * dz)
            share = abs(dz) / length if length > 0.0 and np.isfinite(length) else 0.0
            if bz - error * share > max_step and bz < robot_height:
                found[r, c] = True
                base[r, c, 0], base[r, c, 1], base[r, c, 2] = bx, by, bz
    return found


@njit(cache=True, nogil=True)
def _supported(found: BoolImage, support: int) -> BoolImage:
    """The found pixels with at least ``support`` found pixels in their 3 x 3 neighbourhood (themselves too)."""
    height, width = found.shape
    out = np.zeros((height, width), np.bool_)
    for r in range(height):
        for c in range(width):
            if not found[r, c]:
                continue
            count = 0
            for rr in range(max(r - 1, 0), min(r + 2, height)):
                for cc in range(max(c - 1, 0), min(c + 2, width)):
                    count += found[rr, cc]
            out[r, c] = count >= support
    return out


def dim_obstacle_evidence(
    valid: BoolImage,
    returned: BoolImage,
    points: npt.NDArray[np.floating],
    amplitude: npt.NDArray[np.floating],
    base_from_camera: npt.NDArray[np.float64],
    rule: DimRule,
) -> DimEvidence:
    """The removed returns (``valid`` and not ``returned``) that the dim-return rule takes as obstacles.

    ``valid``: the frame's own validity; ``returned``: what the amplitude filter kept. The points are
    the frame's own (as float32), not a copy where they are float32 already.
    """
    pts = np.ascontiguousarray(points, np.float32)
    amp = np.ascontiguousarray(amplitude)
    if amp.dtype not in (np.float32, np.float64):
        amp = amp.astype(np.float64)
    m = np.asarray(base_from_camera, np.float64)
    height, width = valid.shape
    base = np.empty((height, width, 3))
    found = _candidates(
        np.ascontiguousarray(valid),
        np.ascontiguousarray(returned),
        pts,
        amp,
        np.ascontiguousarray(m[:3, :3]),
        np.ascontiguousarray(m[:3, 3]),
        float(rule.sigmas),
        float(rule.min_error_m),
        float(rule.max_step_m),
        float(rule.robot_height_m),
        float(rule.min_range_m),
        float(rule.max_range_m),
        float(rule.noise_scale),
        float(rule.noise_floor_m),
        float(rule.min_jump_m),
        base,
    )
    return DimEvidence(_supported(found, int(rule.support)), pts, base)

"""Classification in the gravity-aligned robot frame (base_footprint), section 3.3.

A point is an obstacle when its surface is steeper than the slope limit (and the surface rises more
than the climbable step within the normal's neighbourhood), when it stands higher than the climbable
step above the ground plane the robot stands on, or when it hangs over the ground below the robot's
height. Points below the ground by more than the ground tolerance see into a hole.

The thesis states its limit in the camera frame of Teo's mounting: a normal (oriented to the camera)
is traversable when n_y <= -0.2 (the x and z limits of 1 never bind a unit vector).
:func:`derived_slope_limit_deg` turns it into a slope: the largest tilt from vertical that the camera
limit accepts for every direction of tilt, for the given camera -> base rotation. The slope is the
robot's: :func:`slope_limit_deg` derives it for the camera orientation the limit was stated for
(``traversability.limit_camera_rpy``, Teo's), not for the recording's, so that the same ground is
traversable under every mounting (the camera limit alone accepts 63 deg slopes from a camera pitched
15 deg down).

Drivable slopes (figure 6 draws a slope as traversable): the height rule measures a point against the
ground plane, so a ramp the robot can drive up becomes an obstacle as soon as it rises above the step.
:func:`slope_supported` finds the points that the ground reaches over traversable surface: going up
the image (from near to far for an upright camera), a pixel is supported when a supported pixel of
the row below (the same column or a diagonal one) leads to it with a rise no steeper than the slope
limit and its normal, where it has one, is not steep; pixels within the step of the ground plane start
the chains, support passes on only from a pixel whose own normal is not steep, and no rise between
neighbours may exceed the climbable step (far from the camera neighbouring rows lie centimetres apart
on the ground, and a kerb's edge would read as a slope). A box top is reached only over its steep
face, so it stays an obstacle, also a kerb just above the step.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
from numba import njit

from tofnav_cli.core.arrays import FloatArray
from tofnav_cli.core.transforms import matrix_from_rpy
from tofnav_cli.io.labels import Label


def camera_limit_accepts(normal_camera: npt.NDArray[np.float64], limits: list[float]) -> npt.NDArray[np.bool_]:
    """The thesis test on camera-frame normals: |n_x| <= lx, n_y <= ly, |n_z| <= lz."""
    n = np.asarray(normal_camera, np.float64).reshape(-1, 3)
    lx, ly, lz = (float(v) for v in limits)
    ok: npt.NDArray[np.bool_] = (np.abs(n[:, 0]) <= lx) & (n[:, 1] <= ly) & (np.abs(n[:, 2]) <= lz)
    return ok


def derived_slope_limit_deg(limits: list[float], base_from_camera: npt.NDArray[np.float64], steps: int = 3601) -> float:
    """The steepest slope the camera-frame limits accept in every tilt direction (degrees)."""
    camera_from_base = base_from_camera[:3, :3].T
    azimuth = np.linspace(0.0, 2.0 * np.pi, 72, endpoint=False)
    tilt = np.linspace(0.0, np.pi / 2.0, steps)
    t, a = np.meshgrid(tilt, azimuth)
    up = np.stack([np.sin(t) * np.cos(a), np.sin(t) * np.sin(a), np.cos(t)], axis=-1).reshape(-1, 3)
    ok = camera_limit_accepts(up @ camera_from_base.T, limits).reshape(t.shape)
    # first rejected tilt per azimuth; the limit is the smallest over azimuths
    first_bad = np.where(ok.all(axis=1), steps - 1, np.argmin(ok, axis=1))
    worst = tilt[np.maximum(first_bad - 1, 0)].min()
    return float(np.degrees(worst))


def slope_limit_deg(max_slope_deg: float, limits: list[float], limit_camera_rpy: list[float]) -> float:
    """The configured slope limit, or (when negative) the one the camera-frame limits give for the
    camera orientation they were stated for (roll pitch yaw base -> camera)."""
    if max_slope_deg >= 0.0:
        return float(max_slope_deg)
    return derived_slope_limit_deg(limits, matrix_from_rpy([0.0, 0.0, 0.0], limit_camera_rpy))


@njit(cache=True, nogil=True)
def _supported_kernel(
    base: npt.NDArray[np.float64],
    flat_ok: npt.NDArray[np.bool_],
    max_rise_per_m: float,
    max_step_m: float,
    rise_tolerance_m: float,
) -> npt.NDArray[np.bool_]:
    h, w = flat_ok.shape
    out = np.zeros((h, w), np.bool_)
    for r in range(h - 1, -1, -1):
        for c in range(w):
            z = base[r, c, 2]
            if not np.isfinite(z):
                continue
            if z <= max_step_m:
                out[r, c] = True  # the ground the robot stands on, or a climbable step above it
                continue
            if r == h - 1 or not flat_ok[r, c]:
                continue
            for dc in range(-1, 2):
                k = c + dc
                # support passes only over traversable surface: a steep face's foot below the step
                # carries none, or every box just above the step would be reached over its face
                if k < 0 or k >= w or not out[r + 1, k] or not flat_ok[r + 1, k]:
                    continue
                dx = base[r, c, 0] - base[r + 1, k, 0]
                dy = base[r, c, 1] - base[r + 1, k, 1]
                rise = z - base[r + 1, k, 2]
                # a rise over the climbable step between neighbours is a step, however far apart they lie
                if rise <= max_step_m and rise <= max_rise_per_m * np.sqrt(dx * dx + dy * dy) + rise_tolerance_m:
                    out[r, c] = True
                    break
    return out


def slope_supported(
    base_points: FloatArray,
    normals_base: FloatArray,
    has_normal: npt.NDArray[np.bool_],
    max_slope_deg: float,
    max_step_m: float,
    rise_tolerance_m: float,
) -> npt.NDArray[np.bool_]:
    """H x W: the pixels (base-frame points H x W x 3, NaN where removed) that the ground reaches over
    traversable surface, row by row up the image (see the module's text)."""
    nz = np.abs(np.asarray(normals_base, np.float64)[..., 2])
    with np.errstate(invalid="ignore"):
        # a pixel without a normal (too few neighbours far away) is judged by its rise alone
        flat_ok = ~(np.asarray(has_normal, np.bool_) & (nz < math.cos(math.radians(max_slope_deg))))
    return _supported_kernel(
        np.ascontiguousarray(base_points, np.float64),
        np.ascontiguousarray(flat_ok),
        math.tan(math.radians(min(max_slope_deg, 89.9))),
        float(max_step_m),
        float(rise_tolerance_m),
    )


@njit(cache=True, nogil=True)
def _vertical_share(points: npt.NDArray[np.float64], origin: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """|z| / length of each ray from ``origin`` to a point (N x 3); 0 where the point is not finite."""
    n = points.shape[0]
    out = np.zeros(n)
    for i in range(n):
        dx = points[i, 0] - origin[0]
        dy = points[i, 1] - origin[1]
        dz = points[i, 2] - origin[2]
        length = np.sqrt(dx * dx + dy * dy + dz * dz)
        if length > 0.0 and np.isfinite(length):  # False for NaN
            out[i] = abs(dz) / length
    return out


def height_uncertainty(points_base: FloatArray, origin_base: FloatArray, range_error_m: float) -> FloatArray:
    """The height error of points (..., 3) that a range error of ``range_error_m`` along the line of sight
    from ``origin_base`` gives: the error times the vertical part of the unit ray.

    The nearest ground is seen steeply and takes most of a range error as height; the far ground, seen at
    grazing incidence, almost none.
    """
    pts = np.ascontiguousarray(points_base, np.float64)
    share = _vertical_share(pts.reshape(-1, 3), np.ascontiguousarray(origin_base, np.float64).reshape(3))
    out: FloatArray = range_error_m * share.reshape(pts.shape[:-1])
    return out


def classify(
    heights: FloatArray,
    normals_base: FloatArray,
    has_normal: npt.NDArray[np.bool_],
    span: FloatArray | None,
    max_slope_deg: float,
    max_step_m: float,
    robot_height_m: float,
    ground_tolerance_m: float,
    min_face_height_m: float | None = None,
    supported: npt.NDArray[np.bool_] | None = None,
    step_margin_m: FloatArray | float = 0.0,
) -> npt.NDArray[np.uint8]:
    """Labels (Label.NONE for NaN heights) of points with base-frame heights and base-frame normals.

    Works on any shape: ``heights`` (...), ``normals_base`` (..., 3), ``has_normal`` (...), ``span``
    (...) or None (then steep surfaces are obstacles whatever their extent, as the thesis).
    ``min_face_height_m``: steep points lower than this are not obstacle faces (None: no limit). An
    obstacle's face rises from the ground; a steep face below the ground plane is the wall of a hole.
    ``supported`` (...): points on a drivable slope (:func:`slope_supported`), which the height rule
    leaves traversable (None: every point above the step is an obstacle).
    ``step_margin_m`` (scalar or shaped as ``heights``): how far above the climbable step a point must
    stand, and its neighbourhood's height span reach, to be higher than the step: the uncertainty of
    its height (:func:`height_uncertainty`).
    """
    z = np.asarray(heights, np.float64)
    nz = np.abs(np.asarray(normals_base, np.float64)[..., 2])
    margin = np.asarray(step_margin_m, np.float64)
    labels = np.zeros(z.shape, np.uint8)
    finite = np.isfinite(z)
    with np.errstate(invalid="ignore"):
        steep = has_normal & (nz < np.cos(np.radians(max_slope_deg)))
        if span is not None:
            # the surface must rise above the climbable step within the neighbourhood (z + span >= its top)
            # and by more than its height's uncertainty: range noise alone spreads the nearest ground's heights
            steep &= (np.asarray(span) > max_step_m + margin) & (z + np.asarray(span) > max_step_m)
        if min_face_height_m is not None:
            steep &= z >= min_face_height_m
        high = z > max_step_m + margin
        if supported is not None:
            high &= ~np.asarray(supported, np.bool_)
        low = z < -ground_tolerance_m
        overhead = z >= robot_height_m
    labels[finite] = Label.GROUND
    labels[finite & (steep | high)] = Label.OBSTACLE
    labels[finite & low] = Label.HOLE
    labels[finite & overhead] = Label.OVERHEAD
    return labels

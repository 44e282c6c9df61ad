"""Classification in the gravity-aligned robot frame (base_footprint), section 3.3.

A point is an obstacle when its surface is steeper than the slope limit (and the surface rises more
than the climbable step within the normal's neighbourhood), when it stands higher than the climbable
step above the ground plane the robot stands on, or when it hangs over the ground below the robot's
height. Points below the ground by more than the ground tolerance see into a hole.

The thesis states its limit in the camera frame of Teo's mounting: a normal (oriented to the camera)
is traversable when n_y <= -0.2 (the x and z limits of 1 never bind a unit vector).
:func:`derived_slope_limit_deg` turns it into a slope: the largest tilt from vertical that the camera
limit accepts for every direction of tilt, for the given camera -> base rotation.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from tofnav_cli.core.arrays import FloatArray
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


def slope_limit_deg(max_slope_deg: float, limits: list[float], base_from_camera: npt.NDArray[np.float64]) -> float:
    """The configured slope limit, or the one derived from the camera-frame limits when negative."""
    if max_slope_deg >= 0.0:
        return float(max_slope_deg)
    return derived_slope_limit_deg(limits, base_from_camera)


def height_uncertainty(points_base: FloatArray, origin_base: FloatArray, range_error_m: float) -> FloatArray:
    """The height error of points (..., 3) that a range error of ``range_error_m`` along the line of sight
    from ``origin_base`` gives: the error times the vertical part of the unit ray.

    The nearest ground is seen steeply and takes most of a range error as height; the far ground, seen at
    grazing incidence, almost none.
    """
    ray = np.asarray(points_base, np.float64) - np.asarray(origin_base, np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        vertical = np.abs(ray[..., 2]) / np.linalg.norm(ray, axis=-1)
    out: FloatArray = range_error_m * np.nan_to_num(vertical, nan=0.0)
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
    step_margin_m: FloatArray | float = 0.0,
) -> npt.NDArray[np.uint8]:
    """Labels (Label.NONE for NaN heights) of points with base-frame heights and base-frame normals.

    Works on any shape: ``heights`` (...), ``normals_base`` (..., 3), ``has_normal`` (...), ``span``
    (...) or None (then steep surfaces are obstacles whatever their extent, as the thesis).
    ``min_face_height_m``: steep points lower than this are not obstacle faces (None: no limit). An
    obstacle's face rises from the ground; a steep face below the ground plane is the wall of a hole.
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
        low = z < -ground_tolerance_m
        overhead = z >= robot_height_m
    labels[finite] = Label.GROUND
    labels[finite & (steep | high)] = Label.OBSTACLE
    labels[finite & low] = Label.HOLE
    labels[finite & overhead] = Label.OVERHEAD
    return labels

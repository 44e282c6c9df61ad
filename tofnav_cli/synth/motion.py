"""The robot's true motion along a scene's waypoints and the wheel odometry that drifts away from it."""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from tofnav_cli.synth.scenes import OdometryDrift, Scene

Array = npt.NDArray[np.float64]
YAW_LOOKAHEAD_M = 0.25  # heading follows the path's direction over +-this arc length: smooth turns


def true_poses(scene: Scene, times_s: npt.ArrayLike) -> Array:
    """N x 3 poses (x, y, yaw) of base_footprint in the world at the given times (static: the start)."""
    t = np.asarray(times_s, np.float64)
    if not scene.driven:
        return np.tile(np.asarray(scene.start, np.float64), (t.size, 1))
    points = np.asarray(scene.waypoints, np.float64)
    cumulative = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    total = float(cumulative[-1])
    s = np.clip(t * scene.speed_mps, 0.0, total)

    def at(arc: Array) -> Array:
        return np.stack([np.interp(arc, cumulative, points[:, 0]), np.interp(arc, cumulative, points[:, 1])], axis=1)

    position = at(s)
    ahead = at(np.clip(s + YAW_LOOKAHEAD_M, 0.0, total))
    behind = at(np.clip(s - YAW_LOOKAHEAD_M, 0.0, total))
    delta = ahead - behind
    yaw = np.unwrap(np.arctan2(delta[:, 1], delta[:, 0]))
    return np.column_stack([position, yaw])


def odometry_poses(true: Array, drift: OdometryDrift, rng: np.random.Generator) -> Array:
    """Dead reckoning from the true start pose with scale error, heading bias and noise on every step."""
    out = np.empty_like(true)
    out[0] = true[0]
    for k in range(1, len(true)):
        step = true[k, :2] - true[k - 1, :2]
        heading = true[k - 1, 2]
        forward = float(step[0] * math.cos(heading) + step[1] * math.sin(heading))
        turn = float(true[k, 2] - true[k - 1, 2])
        noise = rng.standard_normal(2)
        moving = abs(forward) > 1e-9 or abs(turn) > 1e-9
        d = forward * (1.0 + drift.scale_error) + noise[0] * drift.linear_noise * abs(forward)
        w = turn + math.radians(drift.yaw_bias_deg_per_m) * abs(forward)
        if moving:
            w += noise[1] * math.radians(drift.angular_noise_deg)
        mid = out[k - 1, 2] + w / 2.0
        out[k, 0] = out[k - 1, 0] + d * math.cos(mid)
        out[k, 1] = out[k - 1, 1] + d * math.sin(mid)
        out[k, 2] = out[k - 1, 2] + w
    return out


def pose_matrix(pose: npt.ArrayLike) -> Array:
    """(x, y, yaw) -> 4x4 of base_footprint in the world."""
    x, y, yaw = (float(v) for v in np.asarray(pose, np.float64))
    m = np.eye(4)
    c, s = math.cos(yaw), math.sin(yaw)
    m[:2, :2] = [[c, -s], [s, c]]
    m[0, 3], m[1, 3] = x, y
    return m

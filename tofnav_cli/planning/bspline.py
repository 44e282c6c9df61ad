"""The kinematic B-spline of section 3.4.3: a cubic uniform B-spline from the start to the goal pose.

Control points from the robot kinematics (x' = x + v cos(theta) dt, y' = y + v sin(theta) dt):
P0 = start, P1 = start + v dt (start heading), P2 = goal - v dt (goal heading), P3 = goal.
Each segment is the matrix form of the thesis,

    S_i(t) = [t^3 t^2 t 1] (1/6) [[-1 3 -3 1], [3 -6 3 0], [-3 0 3 0], [1 4 1 0]] [P_i-1 P_i P_i+1 P_i+2]^T

for t in [0, 1]. A uniform cubic B-spline passes near, not through, its end control points, so P0 and
P3 are each repeated three times (the control polygon P0 P0 P0 P1 P2 P3 P3 P3, five segments): the curve
then starts at P0 leaving along P1 - P0 (the start heading) and ends at P3 arriving along P3 - P2 (the
goal heading).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

BASIS = np.array([[-1.0, 3.0, -3.0, 1.0], [3.0, -6.0, 3.0, 0.0], [-3.0, 0.0, 3.0, 0.0], [1.0, 4.0, 1.0, 0.0]]) / 6.0
DERIVATIVE = np.array([[3.0, 0.0, 0.0, 0.0], [0.0, 2.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]])

Points = npt.NDArray[np.float64]


def control_points(
    start: tuple[float, float, float], goal: tuple[float, float, float], speed: float, dt: float
) -> Points:
    """P0..P3 (4, 2) from the start and goal poses (x, y, yaw), the speed and the time step."""
    sx, sy, syaw = start
    gx, gy, gyaw = goal
    step = speed * dt
    return np.array(
        [
            [sx, sy],
            [sx + step * math.cos(syaw), sy + step * math.sin(syaw)],
            [gx - step * math.cos(gyaw), gy - step * math.sin(gyaw)],
            [gx, gy],
        ]
    )


def clamped_polygon(control: Points) -> Points:
    """The control polygon with the first and last points tripled."""
    return np.vstack([control[:1], control[:1], control, control[-1:], control[-1:]])


def segment(polygon: Points, i: int, t: npt.NDArray[np.float64]) -> Points:
    """Points of segment i (control points i-1 .. i+2 of ``polygon``) at parameters t in [0, 1]."""
    powers = np.stack([t**3, t**2, t, np.ones_like(t)], axis=1)
    out: Points = powers @ BASIS @ polygon[i - 1 : i + 3]
    return out


def segment_derivative(polygon: Points, i: int, t: npt.NDArray[np.float64]) -> Points:
    """dS_i/dt at parameters t."""
    powers = np.stack([t**2, t, np.ones_like(t)], axis=1)
    out: Points = powers @ DERIVATIVE @ BASIS @ polygon[i - 1 : i + 3]
    return out


def sample(control: Points, spacing: float) -> Points:
    """Points along the whole clamped spline, consecutive points at most ``spacing`` apart."""
    polygon = clamped_polygon(control)
    chunks = []
    for i in range(1, len(polygon) - 2):
        hull = float(np.sum(np.linalg.norm(np.diff(polygon[i - 1 : i + 3], axis=0), axis=1)))
        count = max(2, math.ceil(hull / max(spacing, 1e-9)) + 1)
        t = np.linspace(0.0, 1.0, count)
        chunks.append(segment(polygon, i, t if i == len(polygon) - 3 else t[:-1]))
    out: Points = np.vstack(chunks)
    return out

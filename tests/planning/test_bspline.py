import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.interpolate import BSpline

from tofnav_cli.planning.bspline import (
    BASIS,
    clamped_polygon,
    control_points,
    sample,
    segment,
    segment_derivative,
)

poses = st.tuples(st.floats(-5, 5), st.floats(-5, 5), st.floats(-math.pi, math.pi))


def test_basis_is_the_thesis_matrix() -> None:
    assert np.allclose(BASIS * 6, [[-1, 3, -3, 1], [3, -6, 3, 0], [-3, 0, 3, 0], [1, 4, 1, 0]])
    assert np.allclose(BASIS.sum(axis=1), [0, 0, 0, 1])  # partition of unity at every t


def test_control_points_from_kinematics() -> None:
    c = control_points((1.0, 2.0, math.pi / 2), (4.0, 0.0, 0.0), speed=1.0, dt=0.5)
    assert np.allclose(c, [[1, 2], [1, 2.5], [3.5, 0], [4, 0]])


@settings(max_examples=40, deadline=None)
@given(poses, poses, st.floats(0.1, 1.5))
def test_matrix_form_equals_scipy_bspline(start: tuple, goal: tuple, dt: float) -> None:
    control = control_points(start, goal, 1.0, dt)
    polygon = clamped_polygon(control)
    knots = np.arange(len(polygon) + 4, dtype=float)
    reference = BSpline(knots, polygon, 3)
    for i in range(1, len(polygon) - 2):
        t = np.linspace(0, 1, 7)
        assert np.allclose(segment(polygon, i, t), reference(i + 2 + t), atol=1e-9)
        assert np.allclose(segment_derivative(polygon, i, t), reference.derivative()(i + 2 + t), atol=1e-9)


@settings(max_examples=40, deadline=None)
@given(poses, poses)
def test_endpoints_and_tangents(start: tuple, goal: tuple) -> None:
    points = sample(control_points(start, goal, 1.0, 0.5), 0.01)
    assert np.allclose(points[0], start[:2]) and np.allclose(points[-1], goal[:2])
    lead = points[1] - points[0]
    tail = points[-1] - points[-2]
    assert abs(math.remainder(math.atan2(lead[1], lead[0]) - start[2], 2 * math.pi)) < 1e-6
    assert abs(math.remainder(math.atan2(tail[1], tail[0]) - goal[2], 2 * math.pi)) < 1e-6
    assert np.max(np.hypot(*np.diff(points, axis=0).T)) <= 0.01 + 1e-12


def test_longer_dt_pulls_further_along_the_heading() -> None:
    short = sample(control_points((0, 0, 0), (3, 3, math.pi / 2), 1.0, 0.25), 0.01)
    long = sample(control_points((0, 0, 0), (3, 3, math.pi / 2), 1.0, 1.0), 0.01)
    assert long[np.argmin(np.abs(long[:, 0] - 1.0)), 1] < short[np.argmin(np.abs(short[:, 0] - 1.0)), 1]

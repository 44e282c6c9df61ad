import math

import numpy as np
import pytest

from tofnav_cli.config import Config
from tofnav_cli.errors import WorkFailed
from tofnav_cli.mapping.inflation import INSCRIBED, LETHAL
from tofnav_cli.planning.grid import PlanningGrid
from tofnav_cli.planning.lattice import arc_points, dubins_path, plan_lattice, turning_radius
from tofnav_cli.planning.maps import inflate_grid

CONFIG = Config()


def _curvature(poses: np.ndarray) -> np.ndarray:
    step = np.hypot(*np.diff(poses[:, :2], axis=0).T)
    turn = np.abs(np.diff(np.unwrap(poses[:, 2])))
    ok = step > 1e-9
    return turn[ok] / step[ok]


def test_default_radius_when_the_robot_turns_in_place() -> None:
    assert CONFIG.robot.min_turning_radius_m == 0
    assert turning_radius(CONFIG.robot, CONFIG.global_planner) == CONFIG.global_planner.lattice_turning_radius_m
    robot = Config().robot
    robot.min_turning_radius_m = 1.5
    assert turning_radius(robot, CONFIG.global_planner) == 1.5


@pytest.mark.parametrize(
    ("start", "goal"), [((0, 0, 0), (3, 1, math.pi)), ((0, 0, 1), (-2, 2, -2)), ((0, 0, 0), (0.3, 0, 0))]
)
def test_dubins_paths_end_at_the_goal_pose_within_the_radius(start: tuple, goal: tuple) -> None:
    path = dubins_path(start, goal, 0.6, 0.01)
    assert path is not None
    assert np.allclose(path[-1, :2], goal[:2], atol=1e-6)
    assert abs(math.remainder(path[-1, 2] - goal[2], 2 * math.pi)) < 1e-6
    full = np.vstack([[start], path])
    assert _curvature(full).max() <= (1 / 0.6) * 1.001  # chords are a little shorter than arcs


def test_arc_points_keep_the_radius() -> None:
    arc = arc_points((1.0, 1.0, 0.0), 1 / 0.5, math.pi * 0.5, 0.01)
    centre = np.array([1.0, 1.5])
    assert np.allclose(np.hypot(*(arc[:, :2] - centre).T), 0.5)


@pytest.mark.parametrize(
    ("start", "goal"),
    [((0.0, 0.0, math.pi / 2), (5.0, -0.5, 0.0)), ((0.0, 0.0, 0.0), (-0.2, 4.0, math.pi / 2))],
)
def test_lattice_paths_are_feasible(courtyard: PlanningGrid, start: tuple, goal: tuple) -> None:
    plan = plan_lattice(courtyard, start, goal, CONFIG.global_planner, CONFIG.robot)
    radius = turning_radius(CONFIG.robot, CONFIG.global_planner)
    assert _curvature(plan.poses).max() <= (1 / radius) * 1.001
    assert np.all(courtyard.cost_at(plan.poses[:, :2]) < INSCRIBED)
    assert np.allclose(plan.poses[0], start) and np.allclose(plan.poses[-1, :2], goal[:2], atol=1e-6)
    assert abs(math.remainder(plan.poses[-1, 2] - goal[2], 2 * math.pi)) < 1e-6
    steps = np.hypot(*np.diff(plan.poses[:, :2], axis=0).T)
    assert steps.max() <= courtyard.resolution / 2 + 1e-9


def test_lattice_no_path() -> None:
    costs = np.zeros((60, 60), np.uint8)
    costs[:, 28:32] = LETHAL
    grid = inflate_grid(PlanningGrid(costs, 0.05, (0.0, 0.0)), CONFIG)
    with pytest.raises(WorkFailed, match="no path"):
        plan_lattice(grid, (0.2, 1.5, 0.0), (2.5, 1.5, 0.0), CONFIG.global_planner, CONFIG.robot)

import dataclasses
import math

import numpy as np
import pytest

from tofnav_cli.config import Config
from tofnav_cli.mapping.inflation import INSCRIBED, LETHAL
from tofnav_cli.planning.global_planner import plan_global, with_headings
from tofnav_cli.planning.grid import PlanningGrid
from tofnav_cli.planning.local_planner import CollisionChecker, follow_plan, footprint_outline, simulate
from tofnav_cli.planning.maps import inflate_grid

CONFIG = Config()


@pytest.mark.parametrize("mode", ["dwa", "rollout"])
def test_reaches_the_goal_without_collision(courtyard: PlanningGrid, mode: str) -> None:
    start, goal = (0.0, 0.0, math.pi / 2), (5.0, -0.5, 0.0)
    plan = plan_global(courtyard, start, goal, CONFIG.global_planner)
    result = follow_plan(courtyard, plan.poses, goal, CONFIG.robot, CONFIG.local_planner, mode=mode)
    m = result.metrics
    assert result.reached, m
    assert m["collisions"] == 0
    assert np.all(courtyard.cost_at(result.trajectory[:, 1:3]) < INSCRIBED)
    assert m["goal_distance_m"] <= CONFIG.local_planner.xy_goal_tolerance_m
    assert m["goal_heading_error_deg"] <= math.degrees(CONFIG.local_planner.yaw_goal_tolerance_rad) + 1e-6
    assert m["min_clearance_m"] > 0
    assert m["time_to_goal_s"] > plan.length_m / CONFIG.robot.max_vel_x
    cmds = result.commands
    assert np.all(cmds[:, 1] <= CONFIG.robot.max_vel_x + 1e-9) and np.all(
        np.abs(cmds[:, 2]) <= CONFIG.robot.max_vel_theta + 1e-9
    )
    period = 1 / CONFIG.local_planner.controller_frequency_hz
    assert np.all(np.abs(np.diff(cmds[:, 1])) <= CONFIG.robot.acc_lim_x * period + 1e-9)
    assert len(result.snapshots) >= 3


def test_stops_before_a_wall() -> None:
    costs = np.zeros((80, 160), np.uint8)
    free = inflate_grid(PlanningGrid(costs.copy(), 0.05, (0.0, 0.0)), CONFIG)
    start, goal = (1.0, 2.0, 0.0), (7.0, 2.0, 0.0)
    plan = plan_global(free, start, goal, CONFIG.global_planner)
    costs[:, 100:104] = LETHAL  # a wall across the plan, unknown to the global planner
    walled = inflate_grid(PlanningGrid(costs, 0.05, (0.0, 0.0)), CONFIG)
    params = dataclasses.replace(CONFIG.local_planner, stall_time_s=2.0)
    result = follow_plan(walled, plan.poses, goal, CONFIG.robot, params, mode="dwa")
    assert not result.reached
    assert result.outcome.startswith(("blocked", "stalled"))
    assert result.metrics["collisions"] == 0
    front = result.trajectory[:, 1] + CONFIG.robot.footprint[0][0]
    assert front.max() < 5.0  # the wall starts at x = 5.0 m
    assert result.commands[-1, 1] == 0.0


def test_simulation_is_the_unicycle_model() -> None:
    poses, _, _ = simulate((0.0, 0.0, 0.0), 0.0, 0.0, np.array([1.0]), np.array([0.5]), sim_time=2.0, steps=2000)
    end = poses[0, -1]
    r = 1.0 / 0.5
    assert end[2] == pytest.approx(1.0)
    assert end[0] == pytest.approx(r * math.sin(1.0), abs=1e-3)
    assert end[1] == pytest.approx(r * (1 - math.cos(1.0)), abs=1e-3)


def test_footprint_collision_against_lethal_cells() -> None:
    costs = np.zeros((40, 40), np.uint8)
    costs[20, 30] = LETHAL
    grid = PlanningGrid(costs, 0.05, (0.0, 0.0))
    checker = CollisionChecker(grid, CONFIG.robot.footprint, False)
    outline = footprint_outline(CONFIG.robot.footprint, 0.025)
    assert np.allclose(outline.max(axis=0), [0.56, 0.38])
    touching = np.array([[1.525 - 0.56, 1.025, 0.0]])
    clear = np.array([[1.525 - 0.56 - 0.1, 1.025, 0.0]])
    assert checker.collides(touching)[0]
    assert not checker.collides(clear)[0]


def test_headings_follow_the_direction_of_travel() -> None:
    poses = with_headings(np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]), 0.05)
    assert poses[0, 2] == pytest.approx(0.0)
    assert poses[-1, 2] == pytest.approx(math.pi / 2)

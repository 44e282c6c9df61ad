"""The compiled local planner gives the numpy planner's results bit for bit (tests/planning/local_planner_numpy.py)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy import ndimage

from tests.planning import local_planner_numpy as reference
from tofnav_cli.config import Config
from tofnav_cli.mapping.distance import distance_cells
from tofnav_cli.mapping.inflation import LETHAL
from tofnav_cli.planning.global_planner import plan_global
from tofnav_cli.planning.grid import PlanningGrid
from tofnav_cli.planning.local_planner import CollisionChecker, follow_plan, simulate
from tofnav_cli.planning.maps import inflate_grid

CONFIG = Config()


def _same(a: reference.LocalResult, b: reference.LocalResult) -> None:
    np.testing.assert_array_equal(a.trajectory, b.trajectory)
    np.testing.assert_array_equal(a.commands, b.commands)
    assert a.outcome == b.outcome and a.reached == b.reached
    assert len(a.snapshots) == len(b.snapshots)
    for x, y in zip(a.snapshots, b.snapshots, strict=True):
        np.testing.assert_array_equal(x.trajectories, y.trajectories)
        np.testing.assert_array_equal(x.costs, y.costs)
        np.testing.assert_array_equal(x.valid, y.valid)
        assert x.chosen == y.chosen
    assert a.metrics == b.metrics


@pytest.mark.parametrize("mode", ["dwa", "rollout"])
def test_following_a_plan_is_unchanged(courtyard: PlanningGrid, mode: str) -> None:
    start, goal = (0.0, 0.0, math.pi / 2), (5.0, -0.5, 0.0)
    plan = plan_global(courtyard, start, goal, CONFIG.global_planner)
    args = (courtyard, plan.poses, goal, CONFIG.robot, CONFIG.local_planner)
    _same(follow_plan(*args, mode=mode), reference.follow_plan(*args, mode=mode))


def test_a_wall_the_plan_did_not_know_is_unchanged() -> None:
    costs = np.zeros((80, 160), np.uint8)
    free = inflate_grid(PlanningGrid(costs.copy(), 0.05, (0.3, -0.2)), CONFIG)
    start, goal = (1.0, 2.0, 0.0), (7.0, 2.0, 0.0)
    plan = plan_global(free, start, goal, CONFIG.global_planner)
    costs[:, 100:104] = LETHAL
    walled = inflate_grid(PlanningGrid(costs, 0.05, (0.3, -0.2)), CONFIG)
    params = dataclasses.replace(CONFIG.local_planner, stall_time_s=2.0)
    args = (walled, plan.poses, goal, CONFIG.robot, params)
    _same(follow_plan(*args, mode="dwa"), reference.follow_plan(*args, mode="dwa"))


def test_rollouts_and_checks_on_random_poses(courtyard: PlanningGrid) -> None:
    rng = np.random.default_rng(3)
    v, w = rng.uniform(-0.2, 0.6, 40), rng.uniform(-1.0, 1.0, 40)
    for accel in ((None, None), (0.8, 1.5)):
        ours = simulate((0.4, -0.3, 1.1), 0.1, -0.2, v, w, sim_time=1.7, steps=23, acc_v=accel[0], acc_w=accel[1])
        theirs = reference.simulate(
            (0.4, -0.3, 1.1), 0.1, -0.2, v, w, sim_time=1.7, steps=23, acc_v=accel[0], acc_w=accel[1]
        )
        for a, b in zip(ours, theirs, strict=True):
            np.testing.assert_array_equal(a, b)
    poses = np.column_stack([rng.uniform(-1.5, 7.5, 5000), rng.uniform(-2.5, 6.5, 5000), rng.uniform(-4, 4, 5000)])
    ours_checker = CollisionChecker(courtyard, CONFIG.robot.footprint, False)
    theirs_checker = reference.CollisionChecker(courtyard, CONFIG.robot.footprint, False)
    hits = ours_checker.collides(poses.reshape(50, 100, 3))
    np.testing.assert_array_equal(hits, theirs_checker.collides(poses.reshape(50, 100, 3)))
    assert 0 < hits.sum() < hits.size
    np.testing.assert_array_equal(ours_checker.clearance(poses), theirs_checker.clearance(poses))


def test_a_rollout_drive_through_scattered_blocks_is_unchanged() -> None:
    rng = np.random.default_rng(8)
    costs = np.zeros((100, 120), np.uint8)
    for _ in range(8):
        r, c = rng.integers(10, 85), rng.integers(25, 95)
        costs[r : r + rng.integers(3, 12), c : c + rng.integers(3, 12)] = LETHAL
    grid = inflate_grid(PlanningGrid(costs, 0.05, (-0.5, 0.2)), CONFIG)
    start, goal = (0.3, 1.0, 0.4), (4.6, 4.2, -0.5)
    plan = plan_global(grid, start, goal, CONFIG.global_planner)
    args = (grid, plan.poses, goal, CONFIG.robot, CONFIG.local_planner)
    ours = follow_plan(*args, mode="rollout", start=start)
    _same(ours, reference.follow_plan(*args, mode="rollout", start=start))
    assert ours.reached


def test_distance_transforms_equal_scipy() -> None:
    rng = np.random.default_rng(2)
    for shape, density in (((57, 91), 0.002), ((300, 240), 0.0005), ((64, 64), 0.3)):
        mask = rng.random(shape) > density
        np.testing.assert_array_equal(distance_cells(mask), ndimage.distance_transform_edt(mask))
    wide = np.ones((10, 2100), bool)
    wide[3, 5] = False
    np.testing.assert_array_equal(distance_cells(wide), ndimage.distance_transform_edt(wide))
    full = np.ones((5, 6), bool)
    np.testing.assert_array_equal(distance_cells(full), ndimage.distance_transform_edt(full))

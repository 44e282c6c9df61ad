"""The compiled lattice planner gives the Python planner's plans bit for bit (tests/planning/lattice_python.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.planning import lattice_python as reference
from tofnav_cli.config import Config
from tofnav_cli.mapping.inflation import LETHAL
from tofnav_cli.planning.global_planner import cell_weights
from tofnav_cli.planning.grid import PlanningGrid
from tofnav_cli.planning.lattice import arc_points, dubins_path, plan_lattice
from tofnav_cli.planning.lattice_search import WORD_TURNS, path_cost
from tofnav_cli.planning.maps import inflate_grid

CONFIG = Config()


def _scattered() -> PlanningGrid:
    """7 x 6 m: a wall across with a 1.25 m gap, a block on each side of it."""
    costs = np.zeros((120, 140), np.uint8)
    costs[55:62, 20:140] = LETHAL
    costs[55:62, 55:80] = 0
    costs[20:35, 40:52] = LETHAL
    costs[85:95, 90:110] = LETHAL
    return inflate_grid(PlanningGrid(costs, 0.05, (0.4, -0.3)), CONFIG)


@pytest.mark.parametrize(
    "start, goal",
    [((0.0, 0.0, math.pi / 2), (5.0, -0.5, 0.0)), ((5.5, 4.5, -2.0), (-0.2, -1.2, 3.0))],
)
def test_lattice_plans_on_the_courtyard_are_unchanged(
    courtyard: PlanningGrid, start: tuple[float, float, float], goal: tuple[float, float, float]
) -> None:
    ours = plan_lattice(courtyard, start, goal, CONFIG.global_planner, CONFIG.robot)
    theirs = reference.plan_lattice(courtyard, start, goal, CONFIG.global_planner, CONFIG.robot)
    np.testing.assert_array_equal(ours.poses, theirs.poses)
    assert (ours.cost, ours.settled, ours.length_m) == (theirs.cost, theirs.settled, theirs.length_m)


def test_a_lattice_plan_through_a_gap_is_unchanged() -> None:
    grid = _scattered()
    start, goal = (1.0, 0.5, 0.3), (4.0, 4.5, 0.0)
    ours = plan_lattice(grid, start, goal, CONFIG.global_planner, CONFIG.robot)
    theirs = reference.plan_lattice(grid, start, goal, CONFIG.global_planner, CONFIG.robot)
    np.testing.assert_array_equal(ours.poses, theirs.poses)
    assert (ours.cost, ours.settled) == (theirs.cost, theirs.settled)
    assert ours.settled > 20


def test_a_search_that_gives_up_says_the_same() -> None:
    grid = _scattered()
    args = (grid, (1.0, 0.5, 0.3), (4.0, 4.5, 0.0), CONFIG.global_planner, CONFIG.robot)
    with pytest.raises(Exception) as ours:
        plan_lattice(*args, max_expansions=12)
    with pytest.raises(Exception) as theirs:
        reference.plan_lattice(*args, max_expansions=12)
    assert str(ours.value) == str(theirs.value) and "expanded 12 states" in str(ours.value)


def test_primitives_shots_and_costs_on_random_poses() -> None:
    rng = np.random.default_rng(5)
    grid = _scattered()
    weights = cell_weights(grid.costs, CONFIG.global_planner, False)
    finite = 0
    for _ in range(300):
        start = (float(rng.uniform(0.5, 7.0)), float(rng.uniform(-0.2, 5.5)), float(rng.uniform(-7, 7)))
        goal = (float(rng.uniform(0.5, 7.0)), float(rng.uniform(-0.2, 5.5)), float(rng.uniform(-7, 7)))
        curvature, length = float(rng.uniform(-3, 3)), float(rng.uniform(0.01, 2.0))
        np.testing.assert_array_equal(
            arc_points(start, curvature, length, 0.025), reference.arc_points(start, curvature, length, 0.025)
        )
        np.testing.assert_array_equal(
            arc_points(start, 0.0, length, 0.025), reference.arc_points(start, 0.0, length, 0.025)
        )
        ours, theirs = dubins_path(start, goal, 0.6, 0.025), reference.dubins_path(start, goal, 0.6, 0.025)
        assert theirs is not None and ours is not None
        np.testing.assert_array_equal(ours, theirs)
        cost = path_cost(ours, weights, 0.025, *grid.origin, grid.resolution)
        r, c = grid.cells_of(ours[:, :2])
        if grid.inside(ours[:, :2]).all() and np.isfinite(weights[r, c]).all():
            assert cost == float(np.mean(weights[r, c])) * (len(ours) * 0.025) / grid.resolution
            finite += 1
        else:
            assert cost == math.inf
    assert 0 < finite < 300
    assert WORD_TURNS.shape == (6, 3)

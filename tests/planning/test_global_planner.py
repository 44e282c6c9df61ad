import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.planning.test_search import reference_costs
from tofnav_cli.config import Config
from tofnav_cli.errors import InputError, WorkFailed
from tofnav_cli.mapping.inflation import INSCRIBED, LETHAL
from tofnav_cli.planning.global_planner import (
    cell_weights,
    end_offsets_cost,
    plan_global,
    polyline_cost,
    spline_mask,
)
from tofnav_cli.planning.grid import PlanningGrid
from tofnav_cli.planning.maps import inflate_grid

CONFIG = Config()


def _blocked_poses(grid: PlanningGrid, poses: np.ndarray) -> int:
    return int(np.sum(grid.cost_at(poses[:, :2]) >= INSCRIBED))


@pytest.mark.parametrize("planner", ["dijkstra", "astar"])
def test_bspline_plan_keeps_start_and_goal_headings(courtyard: PlanningGrid, planner: str) -> None:
    start, goal = (0.0, 0.0, math.pi / 2), (5.5, -0.5, 0.0)
    plan = plan_global(courtyard, start, goal, CONFIG.global_planner, planner)
    s_err, g_err = plan.heading_errors(start, goal)
    assert math.degrees(s_err) <= 5.0 and math.degrees(g_err) <= 5.0
    assert _blocked_poses(courtyard, plan.poses) == 0
    assert np.allclose(plan.poses[0, :2], start[:2]) and np.allclose(plan.poses[-1, :2], goal[:2])


def test_without_bspline_the_path_ignores_the_headings(courtyard: PlanningGrid) -> None:
    start, goal = (0.0, 0.0, math.pi / 2), (5.5, -0.5, math.pi / 2)
    plan = plan_global(courtyard, start, goal, CONFIG.global_planner, use_bspline=False)
    assert math.degrees(max(plan.heading_errors(start, goal))) > 20
    assert _blocked_poses(courtyard, plan.poses) == 0


def test_blocked_spline_is_followed_only_where_free() -> None:
    costs = np.zeros((100, 200), np.uint8)
    costs[45:55, 95:105] = LETHAL  # a 0.5 m block half way along the straight spline
    grid = inflate_grid(PlanningGrid(costs, 0.05, (0.0, 0.0)), CONFIG)
    start, goal = (1.0, 2.5, 0.0), (9.0, 2.5, 0.0)
    plan = plan_global(grid, start, goal, CONFIG.global_planner)
    assert plan.spline is not None
    assert 0.3 < plan.spline_fraction < 0.95
    assert _blocked_poses(grid, plan.poses) == 0
    assert max(plan.heading_errors(start, goal)) <= math.radians(5)
    assert np.max(np.abs(plan.poses[:, 1] - 2.5)) > 0.5  # it went round the block


def test_plan_cost_is_the_exact_optimum_with_the_spline(courtyard: PlanningGrid) -> None:
    start, goal = (0.5, 0.5, 0.3), (5.0, 4.5, 2.0)
    params = CONFIG.global_planner
    plan = plan_global(courtyard, start, goal, params)
    assert plan.spline is not None
    discount = np.where(spline_mask(courtyard, plan.spline), params.bspline_discount, 1.0)
    s_cell, g_cell = courtyard.cell_of(*start[:2]), courtyard.cell_of(*goal[:2])
    optimum = reference_costs(courtyard.costs, params.neutral_cost, params.cost_factor, s_cell, discount)[g_cell]
    assert plan.cost == pytest.approx(optimum, rel=1e-9)
    assert plan.smoothed_cost <= 1.01 * optimum


@st.composite
def inflated_maps(draw: st.DrawFn) -> tuple[PlanningGrid, tuple, tuple]:
    rng = np.random.default_rng(draw(st.integers(0, 2**31 - 1)))
    costs = np.zeros((40, 40), np.uint8)
    for _ in range(draw(st.integers(0, 6))):
        r, c = rng.integers(0, 40, 2)
        h, w = rng.integers(1, 8, 2)
        costs[r : r + h, c : c + w] = LETHAL
    config = Config()
    config.robot.footprint = [[0.1, 0.1], [0.1, -0.1], [-0.1, -0.1], [-0.1, 0.1]]
    config.costmap.inflation_radius_m = 0.4
    grid = inflate_grid(PlanningGrid(costs, 0.05, (0.0, 0.0)), config)
    free = np.argwhere(grid.costs < INSCRIBED)
    if len(free) < 2:
        free = np.array([[0, 0], [39, 39]])
        grid.costs[0, 0] = grid.costs[39, 39] = 0
    a, b = free[rng.integers(len(free))], free[rng.integers(len(free))]
    yaw = rng.uniform(-math.pi, math.pi, 2)
    start = (*grid.centre_of(int(a[0]), int(a[1])), float(yaw[0]))
    goal = (*grid.centre_of(int(b[0]), int(b[1])), float(yaw[1]))
    return grid, start, goal


@settings(max_examples=40, deadline=None)
@given(inflated_maps(), st.sampled_from(["dijkstra", "astar"]), st.booleans())
def test_plans_are_optimal_and_never_blocked(case: tuple, planner: str, bspline: bool) -> None:
    grid, start, goal = case
    params = CONFIG.global_planner
    s_cell, g_cell = grid.cell_of(*start[:2]), grid.cell_of(*goal[:2])
    try:
        plan = plan_global(grid, start, goal, params, planner, use_bspline=bspline)
    except WorkFailed as error:
        assert "no path" in str(error)
        assert not np.isfinite(reference_costs(grid.costs, params.neutral_cost, params.cost_factor, s_cell)[g_cell])
        return
    discount = None
    if bspline:
        assert plan.spline is not None
        discount = np.where(spline_mask(grid, plan.spline), params.bspline_discount, 1.0)
    optimum = reference_costs(grid.costs, params.neutral_cost, params.cost_factor, s_cell, discount)[g_cell]
    assert plan.cost == pytest.approx(optimum, rel=1e-9, abs=1e-9)
    # the smooth path runs from the exact start to the exact goal, the optimum between cell centres
    weights = cell_weights(grid.costs, params, False, None if discount is None else discount < 1.0)
    ends = end_offsets_cost(grid, weights, (s_cell, start[:2]), (g_cell, goal[:2]))
    assert plan.smoothed_cost <= 1.01 * optimum + ends
    # the poses sample the smooth path: on a path of a few cells, sampling adds up to about half a cell of
    # length at the neutral cost (a 0.43 m plan in the open: 234.1 against a bound of 233.6 without it)
    sampling = 0.5 * params.neutral_cost
    assert polyline_cost(grid, weights, plan.poses[:, :2]) <= 1.01 * optimum + ends + 1e-3 * optimum + sampling
    assert _blocked_poses(grid, plan.poses) == 0


def test_start_off_the_map(courtyard: PlanningGrid) -> None:
    with pytest.raises(InputError, match=r"start \(20, 0\) is off the map .*x -1\.\.7"):
        plan_global(courtyard, (20.0, 0.0, 0.0), (1.0, 1.0, 0.0), CONFIG.global_planner)


def test_goal_off_the_map(courtyard: PlanningGrid) -> None:
    with pytest.raises(InputError, match=r"goal \(1, -9\) is off the map"):
        plan_global(courtyard, (1.0, 1.0, 0.0), (1.0, -9.0, 0.0), CONFIG.global_planner)


def test_start_inside_an_obstacle(courtyard: PlanningGrid) -> None:
    with pytest.raises(InputError, match=r"start \(3, 2\) is in a lethal cell .*--tolerance moves only the goal"):
        plan_global(courtyard, (3.0, 2.0, 0.0), (0.0, 0.0, 0.0), CONFIG.global_planner)


def test_goal_inside_an_obstacle_and_tolerance(courtyard: PlanningGrid) -> None:
    goal = (3.0, 2.0, 0.0)
    with pytest.raises(InputError, match=r"goal \(3, 2\) is in a lethal cell .*--tolerance 0\.\d+ would plan"):
        plan_global(courtyard, (0.0, 0.0, 0.0), goal, CONFIG.global_planner)
    plan = plan_global(courtyard, (0.0, 0.0, 0.0), goal, CONFIG.global_planner, tolerance=1.2)
    assert math.dist(plan.goal_used, goal[:2]) <= 1.2
    assert _blocked_poses(courtyard, plan.poses) == 0


def test_no_path_says_where_the_search_ended() -> None:
    costs = np.zeros((60, 60), np.uint8)
    costs[:, 28:32] = LETHAL
    grid = inflate_grid(PlanningGrid(costs, 0.05, (0.0, 0.0)), CONFIG)
    with pytest.raises(
        WorkFailed, match=r"no path to the goal \(2.5, 1.5\): the search settled \d+ cells and ended at"
    ):
        plan_global(grid, (0.2, 1.5, 0.0), (2.5, 1.5, 0.0), CONFIG.global_planner)

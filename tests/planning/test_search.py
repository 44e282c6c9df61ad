"""The compiled propagation against an independent shortest path (scipy.sparse.csgraph)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from tofnav_cli.config import GlobalPlannerConfig
from tofnav_cli.planning.global_planner import cell_weights
from tofnav_cli.planning.search import shortest_paths


def reference_costs(
    costs: np.ndarray,
    neutral: float,
    factor: float,
    source: tuple[int, int],
    discount: np.ndarray | None = None,
) -> np.ndarray:
    """Cost function written out again: cell weight neutral + factor * cost (times the B-spline
    discount where given), 253+ blocked, steps of length 1 / sqrt(2) times the mean weight of the two
    cells, diagonals only between two passable cells."""
    rows, cols = costs.shape
    weight = neutral + factor * costs.astype(float)
    if discount is not None:
        weight = weight * discount
    passable = costs < 253
    idx = np.arange(rows * cols).reshape(rows, cols)
    src, dst, val = [], [], []
    for r in range(rows):
        for c in range(cols):
            if not passable[r, c]:
                continue
            for dr in (-1, 0, 1):
                for dc in (-1, 0, 1):
                    nr, nc = r + dr, c + dc
                    if (dr, dc) == (0, 0) or not (0 <= nr < rows and 0 <= nc < cols) or not passable[nr, nc]:
                        continue
                    if dr and dc and not (passable[r, nc] and passable[nr, c]):
                        continue
                    src.append(idx[r, c])
                    dst.append(idx[nr, nc])
                    val.append(math.hypot(dr, dc) * (weight[r, c] + weight[nr, nc]) / 2)
    graph = coo_matrix((val, (src, dst)), shape=(rows * cols, rows * cols)).tocsr()
    return dijkstra(graph, indices=idx[source]).reshape(rows, cols)


@st.composite
def random_maps(draw: st.DrawFn) -> tuple[np.ndarray, tuple[int, int], tuple[int, int]]:
    rows = draw(st.integers(4, 14))
    cols = draw(st.integers(4, 14))
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    costs = rng.integers(0, 253, (rows, cols)).astype(np.uint8)
    costs[rng.random((rows, cols)) < draw(st.floats(0.0, 0.4))] = 254
    start = (int(rng.integers(rows)), int(rng.integers(cols)))
    goal = (int(rng.integers(rows)), int(rng.integers(cols)))
    costs[start] = 0
    costs[goal] = 0
    return costs, start, goal


@settings(max_examples=60, deadline=None)
@given(random_maps(), st.booleans())
def test_optimum_matches_scipy(case: tuple[np.ndarray, tuple[int, int], tuple[int, int]], astar: bool) -> None:
    costs, start, goal = case
    params = GlobalPlannerConfig()
    weights = cell_weights(costs, params, allow_unknown=False)
    run = shortest_paths(weights, [start], goal, astar=astar)
    expected = reference_costs(costs, params.neutral_cost, params.cost_factor, start)[goal]
    got = run.potential[goal]
    if not np.isfinite(expected):
        assert not np.isfinite(got)
        return
    assert got == pytest.approx(expected, rel=1e-9)
    cells = run.cells_to_source(goal)[::-1]
    assert tuple(cells[0]) == start and tuple(cells[-1]) == goal
    assert np.all(costs[cells[:, 0], cells[:, 1]] < 253)
    assert np.all(np.abs(np.diff(cells, axis=0)) <= 1)


def test_full_propagation_matches_scipy_everywhere() -> None:
    rng = np.random.default_rng(3)
    costs = rng.integers(0, 253, (20, 25)).astype(np.uint8)
    costs[rng.random(costs.shape) < 0.2] = 254
    costs[0, 0] = 0
    params = GlobalPlannerConfig()
    run = shortest_paths(cell_weights(costs, params, False), [(0, 0)], None, astar=False)
    expected = reference_costs(costs, params.neutral_cost, params.cost_factor, (0, 0))
    finite = np.isfinite(expected)
    assert np.array_equal(finite, np.isfinite(run.potential))
    assert np.allclose(run.potential[finite], expected[finite], rtol=1e-9)


def test_unknown_cells_follow_allow_unknown() -> None:
    costs = np.zeros((5, 5), np.uint8)
    costs[:, 2] = 255
    params = GlobalPlannerConfig()
    assert not shortest_paths(cell_weights(costs, params, False), [(0, 0)], (0, 4), False).reached((0, 4))
    assert shortest_paths(cell_weights(costs, params, True), [(0, 0)], (0, 4), False).reached((0, 4))

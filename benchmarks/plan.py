"""Global planning time on 500x500, 1000x1000 and 2000x2000 costmaps against scipy's Dijkstra.

Each costmap holds random rectangular obstacles inflated with the costmap_2d rule of tofnav (Teo's
footprint, 0.05 m cells), and the plan runs corner to corner, so the search settles nearly every cell.
tofnav's times are the best of three runs after one warm-up call (numba's compiled code is cached on
disk); scipy.sparse.csgraph.dijkstra gets the same 8-connected graph with the same edge costs, built
beforehand (building it is not timed), and runs once from the start with the target given.

    python benchmarks/plan.py [--sizes 500 1000 2000]
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Callable

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from tofnav_cli.config import Config
from tofnav_cli.mapping.inflation import LETHAL
from tofnav_cli.planning.global_planner import cell_weights, plan_global
from tofnav_cli.planning.grid import PlanningGrid
from tofnav_cli.planning.maps import inflate_grid
from tofnav_cli.planning.search import SQRT2, shortest_paths


def costmap(size: int, seed: int = 0) -> PlanningGrid:
    rng = np.random.default_rng(seed)
    costs = np.zeros((size, size), np.uint8)
    for _ in range(size // 10):
        r, c = rng.integers(0, size, 2)
        h, w = rng.integers(2, max(3, size // 25), 2)
        costs[r : r + h, c : c + w] = LETHAL
    margin = 20
    costs[:margin, :margin] = 0
    costs[-margin:, -margin:] = 0
    return inflate_grid(PlanningGrid(costs, 0.05, (0.0, 0.0)), Config())


def graph(weights: np.ndarray) -> csr_matrix:
    rows, cols = weights.shape
    ok = np.isfinite(weights)
    index = np.arange(rows * cols).reshape(rows, cols)
    src, dst, val = [], [], []
    for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1), (0, -1), (-1, 0), (-1, -1), (-1, 1)):
        r0, r1 = max(0, -dr), rows - max(0, dr)
        c0, c1 = max(0, -dc), cols - max(0, dc)
        a = (slice(r0, r1), slice(c0, c1))
        b = (slice(r0 + dr, r1 + dr), slice(c0 + dc, c1 + dc))
        valid = ok[a] & ok[b]
        if dr and dc:
            valid &= ok[r0:r1, c0 + dc : c1 + dc] & ok[r0 + dr : r1 + dr, c0:c1]
        step = SQRT2 if dr and dc else 1.0
        src.append(index[a][valid])
        dst.append(index[b][valid])
        val.append(step * 0.5 * (weights[a][valid] + weights[b][valid]))
    n = rows * cols
    return csr_matrix((np.concatenate(val), (np.concatenate(src), np.concatenate(dst))), shape=(n, n))


def best_of(runs: int, func: Callable[..., object], *args: object, **kwargs: object) -> float:
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        func(*args, **kwargs)
        times.append(time.perf_counter() - t0)
    return min(times) * 1000.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[500, 1000, 2000])
    args = parser.parse_args()
    config = Config()
    params = config.global_planner
    header = [("dijkstra ms", 12), ("astar ms", 9), ("plan ms", 8), ("scipy ms", 9)]
    header += [("speed-up", 9), ("cost diff", 10)]
    print(f"{'cells':>11} " + " ".join(f"{name:>{width}}" for name, width in header))
    for size in args.sizes:
        grid = costmap(size)
        weights = cell_weights(grid.costs, params, allow_unknown=False)
        start, goal = (5, 5), (size - 6, size - 6)
        shortest_paths(weights, [start], goal, astar=False)
        shortest_paths(weights, [start], goal, astar=True)
        ours = best_of(3, shortest_paths, weights, [start], goal, astar=False)
        astar = best_of(3, shortest_paths, weights, [start], goal, astar=True)
        s_pose = (*grid.centre_of(*start), math.pi / 4)
        g_pose = (*grid.centre_of(*goal), math.pi / 4)
        plan_ms = best_of(1, plan_global, grid, s_pose, g_pose, params)
        g = graph(weights)
        flat_s, flat_g = start[0] * size + start[1], goal[0] * size + goal[1]
        t0 = time.perf_counter()
        reference = dijkstra(g, indices=flat_s, min_only=True)
        scipy_ms = (time.perf_counter() - t0) * 1000.0
        cost = shortest_paths(weights, [start], goal, astar=False).potential[goal]
        diff = abs(cost - reference[flat_g]) / reference[flat_g]
        print(
            f"{size}x{size:<6} {ours:12.1f} {astar:9.1f} {plan_ms:8.1f} {scipy_ms:9.1f} "
            f"{scipy_ms / ours:8.1f}x {diff:10.1e}"
        )


if __name__ == "__main__":
    main()

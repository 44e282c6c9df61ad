"""``tofnav plan --map`` on a warehouse-sized map: global plan and local simulation against scipy's Dijkstra.

The map has the size and resolution of Nav2's warehouse map (1674 x 1006 cells of 0.05 m): outer
walls and rows of shelves with cross aisles, written as a map_server YAML + PGM. The plan runs from
one corner of the floor to the opposite one. Each phase is timed after one warm-up run (numba's
compiled code is cached on disk): the global plan alone and with each local simulation (dwa, rollout);
scipy.sparse.csgraph.dijkstra runs on the same 8-connected graph, graph build included, as
the yardstick (best of the same number of runs), and every plan is given as a ratio to it. With
``--lattice N`` the lattice planner searches from the start towards the goal for at most N expansions
(its time per expansion; the corner-to-corner warehouse plan is beyond its reach). The whole command
is timed too (`tofnav plan --map ... --json`, start-up included), with its own planning_ms.

    python benchmarks/plan_map.py [--map WAREHOUSE.yaml --start x,y,yaw --goal x,y,yaw] [--local none dwa rollout]
        [--repeat R] [--lattice N] [--no-command]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from plan import graph
from scipy.sparse.csgraph import dijkstra

from tofnav_cli.app.plan import parse_pose, plan_on_grid
from tofnav_cli.config import Config
from tofnav_cli.errors import WorkFailed
from tofnav_cli.mapping.inflation import LETHAL
from tofnav_cli.planning.global_planner import Pose, cell_weights
from tofnav_cli.planning.grid import PlanningGrid
from tofnav_cli.planning.lattice import plan_lattice
from tofnav_cli.planning.map_files import load_map_yaml, write_map_server
from tofnav_cli.planning.maps import inflate_grid
from tofnav_cli.planning.outcome import PlanOptions

ROWS, COLS, RESOLUTION = 1006, 1674, 0.05


def warehouse(rows: int = ROWS, cols: int = COLS) -> PlanningGrid:
    """Walls round the floor, shelf rows 0.8 m deep with 3 m aisles, a cross aisle every 12 m."""
    costs = np.zeros((rows, cols), np.uint8)
    wall = 4
    costs[:wall], costs[-wall:], costs[:, :wall], costs[:, -wall:] = LETHAL, LETHAL, LETHAL, LETHAL
    shelf, aisle, cross, block = 16, 60, 70, 240
    for r in range(120, rows - 120, shelf + aisle):
        for c in range(160, cols - 160, block + cross):
            costs[r : r + shelf, c : min(c + block, cols - 160)] = LETHAL
    return PlanningGrid(costs, RESOLUTION, (0.0, 0.0))


def best_of(runs: int, func: Callable[[], object]) -> tuple[float, float, object]:
    """Best wall-clock ms and best CPU ms (this process) of ``runs`` calls, and the last result. On a
    shared machine the CPU time is the steadier figure."""
    times, cpu, out = [], [], None
    for _ in range(runs):
        t0, c0 = time.perf_counter(), time.process_time()
        out = func()
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return min(times) * 1000.0, min(cpu) * 1000.0, out


def lattice_attempt(grid: PlanningGrid, start: Pose, goal: Pose, config: Config, expansions: int) -> int:
    """Expansions of a lattice search from ``start`` to ``goal`` cut at ``expansions`` (or its plan's)."""
    try:
        plan = plan_lattice(grid, start, goal, config.global_planner, config.robot, max_expansions=expansions)
    except WorkFailed as failed:
        return int(str(failed).split("expanded ")[1].split()[0])
    return plan.settled


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--map", type=Path, help="a map_server YAML (default: the generated warehouse)")
    parser.add_argument("--start", default="1.5,1.5,0.0")
    parser.add_argument("--goal", default=f"{COLS * RESOLUTION - 1.5},{ROWS * RESOLUTION - 1.5},0.0")
    parser.add_argument("--repeat", type=int, default=1, help="timed runs of each, after the warm-up run")
    parser.add_argument("--local", nargs="+", default=["none", "dwa", "rollout"])
    parser.add_argument("--lattice", type=int, default=0, help="expansions of a lattice search (0: none)")
    parser.add_argument("--no-command", action="store_true", help="leave out the timing of `tofnav plan --map`")
    args = parser.parse_args()
    config = Config()
    with tempfile.TemporaryDirectory() as tmp:
        map_yaml = args.map
        if map_yaml is None:
            map_yaml = write_map_server(warehouse(), Path(tmp) / "warehouse.yaml")
        grid = inflate_grid(load_map_yaml(map_yaml), config)
        start, goal = parse_pose(args.start, "start"), parse_pose(args.goal, "goal")
        print(f"map {map_yaml.name}: {grid.shape[1]} x {grid.shape[0]} cells; load average {os.getloadavg()}")
        weights = cell_weights(grid.costs, config.global_planner, allow_unknown=False)
        r0, c0 = grid.cells_of(np.array([start[:2]]))
        flat = int(r0[0]) * grid.shape[1] + int(c0[0])
        scipy_ms, scipy_cpu, _ = best_of(args.repeat, lambda: dijkstra(graph(weights), indices=flat, min_only=True))
        print(f"scipy dijkstra (graph build included) {scipy_ms:9.1f} ms, CPU {scipy_cpu:9.1f} ms")
        for local in args.local:
            options = PlanOptions(planner="dijkstra", local=local)
            plan_on_grid(grid, start, goal, config, options)
            plan = lambda o=options: plan_on_grid(grid, start, goal, config, o, warm=False)  # type: ignore[misc]  # noqa: E731
            ms, cpu, outcome = best_of(args.repeat, plan)
            local_s = outcome.local.metrics.get("simulated_s") if outcome.local is not None else None  # type: ignore[attr-defined]
            print(
                f"plan dijkstra local {local:8} {ms:9.1f} ms {ms / scipy_ms:5.2f}x scipy, "
                f"CPU {cpu:9.1f} ms {cpu / scipy_cpu:5.2f}x scipy (simulated {local_s} s)"
            )
        if args.lattice:
            search = lambda: lattice_attempt(grid, start, goal, config, args.lattice)  # noqa: E731
            search()
            ms, cpu, expanded = best_of(args.repeat, search)
            each = cpu / max(1, int(expanded)) * 1000  # type: ignore[call-overload]
            print(f"lattice search, {expanded} expansions {ms:9.1f} ms, CPU {cpu:9.1f} ms ({each:.1f} us each)")
        if args.no_command:
            return
        command = [sys.executable, "-m", "tofnav_cli", "plan", "--map", str(map_yaml), "--start", args.start]
        command += ["--goal", args.goal, "-o", str(Path(tmp) / "plan.mcap"), "--json", "--force"]
        t0 = time.perf_counter()
        done = subprocess.run(command, capture_output=True, text=True, check=True)
        wall = time.perf_counter() - t0
        summary = json.loads(done.stdout)
        print(f"tofnav plan --map (start-up included) {wall * 1000.0:9.1f} ms; summary {json.dumps(summary)[:300]}")
        assert math.isfinite(wall)


if __name__ == "__main__":
    main()

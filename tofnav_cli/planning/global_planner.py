"""The global planner of section 3.4.3: navfn-style Dijkstra / A* with the kinematic B-spline.

Cost function. A cell of costmap value ``c`` (0..252) weighs ``neutral_cost + cost_factor * c``
(navfn's 50 + 0.8 c); inscribed (253) and lethal (254) cells are impassable, unknown (255) cells
too unless allowed, then they weigh as the value ``unknown_cost``. Cells the kinematic B-spline passes
through weigh ``bspline_discount`` times as much, so the cheapest route follows the spline wherever it
is free and leaves it only around what blocks it (figure 26). A step between 8-neighbours costs its
length in cells times the mean weight of its two cells (:mod:`tofnav_cli.planning.search`).

Path extraction. The optimal cell chain is turned into a smooth path in two ways: where it runs along
the spline's cells, the spline's own points replace the cells (when that costs no more than the cells,
up to the offset of the run's ends from their cell centres, and as long as the whole path stays within
0.5 % of the optimum, else the cells are smoothed as below); elsewhere a line-of-sight shortcut
replaces a stretch of cells only if its cells are all passable, none costs more than the costliest
cell of the stretch, and its cost (the line integral of the weights along it) is not above the
stretch's.
The orientation of every pose is the direction of travel.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
from scipy import ndimage

from tofnav_cli.config import GlobalPlannerConfig
from tofnav_cli.errors import InputError, WorkFailed
from tofnav_cli.mapping.inflation import INSCRIBED, LETHAL, UNKNOWN
from tofnav_cli.planning.bspline import control_points, sample
from tofnav_cli.planning.grid import PlanningGrid
from tofnav_cli.planning.search import Propagation, shortest_paths

Pose = tuple[float, float, float]
PLANNERS = ("dijkstra", "astar", "lattice")


def wrap_angle(a: float | npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    out: npt.NDArray[np.float64] = (np.asarray(a, dtype=np.float64) + np.pi) % (2 * np.pi) - np.pi
    return out


@dataclass
class GlobalPlan:
    """A global plan: poses (N, 3) x y yaw in the grid frame, its cost and how it was found."""

    poses: npt.NDArray[np.float64]
    cost: float
    length_m: float
    planning_ms: float
    settled: int
    planner: str
    goal_used: tuple[float, float]
    cells: npt.NDArray[np.int64] = field(default_factory=lambda: np.zeros((0, 2), np.int64))
    spline: npt.NDArray[np.float64] | None = None
    smoothed_cost: float = 0.0
    spline_fraction: float = 0.0

    def heading_errors(self, start: Pose, goal: Pose) -> tuple[float, float]:
        """|path direction - requested yaw| at the start and at the goal, radians."""
        return (
            abs(float(wrap_angle(self.poses[0, 2] - start[2]))),
            abs(float(wrap_angle(self.poses[-1, 2] - goal[2]))),
        )

    def summary(self, start: Pose, goal: Pose) -> dict[str, float | int | str]:
        s_err, g_err = self.heading_errors(start, goal)
        return {
            "planner": self.planner,
            "cost": self.cost,
            "smoothed_cost": self.smoothed_cost,
            "length_m": self.length_m,
            "planning_ms": self.planning_ms,
            "settled_cells": self.settled,
            "poses": len(self.poses),
            "start_heading_error_deg": math.degrees(s_err),
            "goal_heading_error_deg": math.degrees(g_err),
            "bspline_fraction": self.spline_fraction,
        }


def cell_weights(
    costs: npt.NDArray[np.uint8],
    params: GlobalPlannerConfig,
    allow_unknown: bool,
    spline_cells: npt.NDArray[np.bool_] | None = None,
) -> npt.NDArray[np.float64]:
    """Per-cell weights of the cost function above (``inf`` = impassable)."""
    values = costs.astype(np.float64)
    unknown = costs == UNKNOWN
    values[unknown] = float(params.unknown_cost)
    weights = params.neutral_cost + params.cost_factor * values
    blocked = (costs >= INSCRIBED) & ~unknown
    if not allow_unknown:
        blocked |= unknown
    if spline_cells is not None:
        weights = np.where(spline_cells, weights * params.bspline_discount, weights)
    weights[blocked] = np.inf
    return weights


def describe_cell(grid: PlanningGrid, x: float, y: float) -> str:
    value = int(grid.cost_at([[x, y]])[0])
    name = {LETHAL: "lethal", INSCRIBED: "inscribed", UNKNOWN: "unknown"}.get(value, "free")
    return f"{name} cell (cost {value})"


def check_pose(grid: PlanningGrid, pose: Pose, what: str, allow_unknown: bool, tolerance: float) -> bool:
    """Raise InputError for a pose off the map (or a blocked start); True when the pose is blocked."""
    x, y, _ = pose
    if not grid.contains(x, y):
        rows, cols = grid.shape
        x1 = grid.origin[0] + cols * grid.resolution
        y1 = grid.origin[1] + rows * grid.resolution
        raise InputError(
            f"{what} ({x:g}, {y:g}) is off the map {grid.source}".rstrip()
            + f" (x {grid.origin[0]:g}..{x1:g}, y {grid.origin[1]:g}..{y1:g} m in frame {grid.frame_id})"
        )
    row, col = grid.cell_of(x, y)
    blocked = grid.blocked(allow_unknown)
    if not blocked[row, col]:
        return False
    free_distance = ndimage.distance_transform_edt(blocked)[row, col] * grid.resolution
    where = f"{what} ({x:g}, {y:g}) is in a {describe_cell(grid, x, y)}"
    if what == "start":
        raise InputError(
            f"{where}: the robot cannot start inside an obstacle or its inscribed radius "
            f"(--tolerance moves only the goal; the nearest free cell is {free_distance:.2f} m away)"
        )
    if tolerance <= 0.0 or free_distance > tolerance + 1e-9:
        hint = f"--tolerance {math.ceil(free_distance * 100) / 100:g} would plan to the nearest free cell"
        raise InputError(f"{where} ({hint}, {free_distance:.2f} m away)")
    return True


def spline_mask(grid: PlanningGrid, points: npt.NDArray[np.float64]) -> npt.NDArray[np.bool_]:
    mask = np.zeros(grid.shape, dtype=bool)
    inside = grid.inside(points)
    rows, cols = grid.cells_of(points[inside])
    mask[rows, cols] = True
    return mask


def segment_cells(
    grid: PlanningGrid, a: npt.NDArray[np.float64], b: npt.NDArray[np.float64]
) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64], float]:
    """Cells under a straight segment (sampled at a quarter cell) and its length in cells."""
    length = float(np.hypot(*(b - a))) / grid.resolution
    count = max(2, math.ceil(length * 4) + 1)
    t = np.linspace(0.0, 1.0, count)[:, None]
    pts = a[None, :] * (1 - t) + b[None, :] * t
    rows, cols = grid.cells_of(pts)
    return rows, cols, length


def segment_cost(
    grid: PlanningGrid,
    weights: npt.NDArray[np.float64],
    a: npt.NDArray[np.float64],
    b: npt.NDArray[np.float64],
) -> float:
    """Line integral of the weight along a segment, in cells (midpoint rule, eight samples per cell)."""
    length = float(np.hypot(*(b - a))) / grid.resolution
    count = max(1, math.ceil(length * 8))
    t = ((np.arange(count) + 0.5) / count)[:, None]
    rows, cols = grid.cells_of(a[None, :] * (1 - t) + b[None, :] * t)
    return length * float(np.mean(weights[rows, cols]))


def _subdivide(
    points: npt.NDArray[np.float64], per_unit: float, midpoints: bool
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    """Points on every segment, ceil(length * per_unit) of them (mid-intervals or up to the end)."""
    deltas = np.diff(points, axis=0)
    lengths = np.hypot(deltas[:, 0], deltas[:, 1])
    counts = np.maximum(1, np.ceil(lengths * per_unit - 1e-9).astype(np.int64))
    segment = np.repeat(np.arange(len(deltas)), counts)
    local = np.arange(int(counts.sum())) - np.repeat(np.cumsum(counts) - counts, counts)
    t = (local + (0.5 if midpoints else 1.0)) / counts[segment]
    out = points[:-1][segment] + t[:, None] * deltas[segment]
    return out, segment, counts


def polyline_cost(grid: PlanningGrid, weights: npt.NDArray[np.float64], points: npt.NDArray[np.float64]) -> float:
    """The line integral of the cell weights along a polyline (length in cells times weight)."""
    if len(points) < 2:
        return 0.0
    samples, segment, counts = _subdivide(points, 8.0 / grid.resolution, midpoints=True)
    rows, cols = grid.cells_of(samples)
    mean = np.bincount(segment, weights=weights[rows, cols], minlength=len(counts)) / counts
    lengths = np.hypot(*np.diff(points, axis=0).T) / grid.resolution
    return float(np.sum(lengths * mean))


def _shortcut(
    grid: PlanningGrid,
    weights: npt.NDArray[np.float64],
    potential: npt.NDArray[np.float64],
    cells: npt.NDArray[np.int64],
) -> list[int]:
    """Indices of the cells kept by the greedy line-of-sight shortcut."""
    centres = np.column_stack(
        [
            grid.origin[0] + (cells[:, 1] + 0.5) * grid.resolution,
            grid.origin[1] + (cells[:, 0] + 0.5) * grid.resolution,
        ]
    )
    cell_cost = grid.costs[cells[:, 0], cells[:, 1]].astype(np.int64)

    def valid(i: int, j: int) -> bool:
        rows, cols, _ = segment_cells(grid, centres[i], centres[j])
        w = weights[rows, cols]
        if not np.all(np.isfinite(w)):
            return False
        if int(grid.costs[rows, cols].max()) > int(cell_cost[i : j + 1].max()):
            return False
        section = potential[cells[j, 0], cells[j, 1]] - potential[cells[i, 0], cells[i, 1]]
        return bool(segment_cost(grid, weights, centres[i], centres[j]) <= section + 1e-9)

    keep = [0]
    i = 0
    last = len(cells) - 1
    while i < last:
        good = i + 1
        step = 1
        bad = -1
        while good < last:
            cand = min(last, good + step)
            if valid(i, cand):
                good = cand
                step *= 2
            else:
                bad = cand
                break
        while bad > good + 1:
            mid = (good + bad) // 2
            if valid(i, mid):
                good = mid
            else:
                bad = mid
        keep.append(good)
        i = good
    return keep


def extract_path(
    grid: PlanningGrid,
    weights: npt.NDArray[np.float64],
    run: Propagation,
    cells: npt.NDArray[np.int64],
    spline: npt.NDArray[np.float64] | None,
    *,
    start: Pose,
    end_xy: tuple[float, float],
) -> tuple[npt.NDArray[np.float64], float]:
    """Smooth points from the start to the end along the optimal cells, and the fraction on the spline."""
    if spline is not None:
        s_rows, s_cols = grid.cells_of(spline)
        first_index: dict[tuple[int, int], int] = {}
        last_index: dict[tuple[int, int], int] = {}
        inside = grid.inside(spline)
        for k, key in enumerate(zip(s_rows.tolist(), s_cols.tolist(), strict=True)):
            if inside[k]:
                first_index.setdefault(key, k)
                last_index[key] = k
        sample_ok = np.isfinite(weights[s_rows, s_cols]) & inside
        arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(spline, axis=0).T))])
        max_jump = 4.0 * grid.resolution
    pieces: list[npt.NDArray[np.float64]] = []
    on_spline = 0.0
    i = 0
    n = len(cells)
    while i < n:
        if spline is not None:
            k0 = first_index.get((int(cells[i, 0]), int(cells[i, 1])))
            if k0 is not None:
                j = i
                k_end = k0
                while j + 1 < n:
                    k_next = first_index.get((int(cells[j + 1, 0]), int(cells[j + 1, 1])))
                    if (
                        k_next is None
                        or k_next < k_end
                        or arc[k_next] - arc[k_end] > max_jump
                        or not sample_ok[k_end : k_next + 1].all()
                    ):
                        break
                    j += 1
                    k_end = k_next
                if j > i:
                    if j == n - 1:
                        k_last = last_index[(int(cells[j, 0]), int(cells[j, 1]))]
                        if sample_ok[k_end : k_last + 1].all() and arc[k_last] - arc[k_end] <= max_jump:
                            k_end = k_last
                    piece = spline[k0 : k_end + 1]
                    section = run.potential[cells[j, 0], cells[j, 1]] - run.potential[cells[i, 0], cells[i, 1]]
                    ends = 0.75 * (weights[cells[i, 0], cells[i, 1]] + weights[cells[j, 0], cells[j, 1]])
                    if polyline_cost(grid, weights, piece) <= section + ends:
                        pieces.append(piece)
                        on_spline += j - i
                        i = j + 1
                        continue
        j = i
        while j + 1 < n and (spline is None or first_index.get((int(cells[j + 1, 0]), int(cells[j + 1, 1]))) is None):
            j += 1
        stretch = cells[i : j + 1]
        keep = _shortcut(grid, weights, run.potential, stretch)
        kept = stretch[keep]
        pieces.append(
            np.column_stack(
                [
                    grid.origin[0] + (kept[:, 1] + 0.5) * grid.resolution,
                    grid.origin[1] + (kept[:, 0] + 0.5) * grid.resolution,
                ]
            )
        )
        i = j + 1
    points = np.vstack(pieces)
    points[0] = start[:2]
    end_rows, end_cols = grid.cells_of(np.array([end_xy, points[-1]]))
    if (end_rows[0], end_cols[0]) == (end_rows[1], end_cols[1]) and len(points) > 1:
        points[-1] = end_xy
    else:
        points = np.vstack([points, [end_xy]])
    keep_mask = np.ones(len(points), dtype=bool)
    keep_mask[1:] = np.hypot(*np.diff(points, axis=0).T) > 1e-9
    keep_mask[-1] = True
    points = points[keep_mask]
    return points, on_spline / max(n - 1, 1)


def with_headings(points: npt.NDArray[np.float64], spacing: float) -> npt.NDArray[np.float64]:
    """The polyline resampled every ``spacing`` (vertices kept) with the direction of travel as yaw."""
    dense, _, _ = _subdivide(points, 1.0 / spacing, midpoints=False)
    xy = np.vstack([points[:1], dense])
    gaps = np.hypot(*np.diff(xy, axis=0).T)
    direction = np.arctan2(*np.diff(xy, axis=0).T[::-1])
    turn = np.abs(wrap_angle(np.diff(direction)))
    kept = [0]
    run = 0.0
    for k, gap in enumerate(gaps[:-1], start=1):
        run += gap
        if run >= 0.5 * spacing or turn[k - 1] > math.radians(5):
            kept.append(k)
            run = 0.0
    kept.append(len(xy) - 1)
    xy = xy[kept]
    if len(xy) == 1:
        return np.array([[xy[0, 0], xy[0, 1], 0.0]])
    d = np.empty_like(xy)
    d[1:-1] = xy[2:] - xy[:-2]
    d[0] = xy[1] - xy[0]
    d[-1] = xy[-1] - xy[-2]
    yaw = np.arctan2(d[:, 1], d[:, 0])
    return np.column_stack([xy, yaw])


def path_length(poses: npt.NDArray[np.float64]) -> float:
    return float(np.sum(np.hypot(*np.diff(poses[:, :2], axis=0).T))) if len(poses) > 1 else 0.0


def tolerance_goal(grid: PlanningGrid, run: Propagation, goal: Pose, tolerance: float) -> tuple[int, int] | None:
    """The reachable cell nearest the goal within the tolerance (lowest cost among equals)."""
    rows, cols = grid.shape
    gr, gc = grid.cell_of(goal[0], goal[1])
    reach = math.ceil(tolerance / grid.resolution)
    r0, r1 = max(0, gr - reach), min(rows, gr + reach + 1)
    c0, c1 = max(0, gc - reach), min(cols, gc + reach + 1)
    rr, cc = np.mgrid[r0:r1, c0:c1]
    cx = grid.origin[0] + (cc + 0.5) * grid.resolution
    cy = grid.origin[1] + (rr + 0.5) * grid.resolution
    distance = np.hypot(cx - goal[0], cy - goal[1])
    pot = run.potential[r0:r1, c0:c1]
    ok = np.isfinite(pot) & (distance <= tolerance + 1e-9)
    if not ok.any():
        return None
    order = np.lexsort((pot[ok], np.round(distance[ok], 9)))
    best = order[0]
    return int(rr[ok][best]), int(cc[ok][best])


def no_path(grid: PlanningGrid, run: Propagation, goal: Pose, what: str) -> WorkFailed:
    reached = np.isfinite(run.potential)
    rr, cc = np.nonzero(reached)
    cx = grid.origin[0] + (cc + 0.5) * grid.resolution
    cy = grid.origin[1] + (rr + 0.5) * grid.resolution
    d = np.hypot(cx - goal[0], cy - goal[1])
    k = int(np.argmin(d))
    return WorkFailed(
        f"no path to the {what} ({goal[0]:g}, {goal[1]:g}): the search settled {run.settled} cells and ended "
        f"at ({cx[k]:.2f}, {cy[k]:.2f}), {d[k]:.2f} m from it"
    )


def end_offsets_cost(
    grid: PlanningGrid,
    weights: npt.NDArray[np.float64],
    *ends: tuple[tuple[int, int], tuple[float, float]],
) -> float:
    """Cost from the cell centres to exact (cell, point) ends such as the start and the goal."""
    total = 0.0
    for cell, xy in ends:
        cx, cy = grid.centre_of(*cell)
        total += math.hypot(xy[0] - cx, xy[1] - cy) / grid.resolution * float(weights[cell])
    return total


def plan_global(
    grid: PlanningGrid,
    start: Pose,
    goal: Pose,
    params: GlobalPlannerConfig,
    planner: str = "dijkstra",
    *,
    use_bspline: bool = True,
    allow_unknown: bool | None = None,
    tolerance: float | None = None,
) -> GlobalPlan:
    """Plan from ``start`` to ``goal`` (x, y, yaw in the grid frame) on an inflated grid.

    Raises InputError for a start or goal off the map or blocked (the goal may be moved within the
    tolerance), WorkFailed when no path exists.
    """
    if planner not in ("dijkstra", "astar"):
        raise InputError(f"--planner {planner}: expected dijkstra or astar here (lattice has its own search)")
    unknown_ok = params.allow_unknown if allow_unknown is None else allow_unknown
    tol = params.tolerance_m if tolerance is None else tolerance
    t0 = time.perf_counter()
    check_pose(grid, start, "start", unknown_ok, tol)
    goal_blocked = check_pose(grid, goal, "goal", unknown_ok, tol)
    spline = None
    mask = None
    if use_bspline:
        spline = sample(control_points(start, goal, params.bspline_speed_mps, params.bspline_dt_s), grid.resolution / 4)
        mask = spline_mask(grid, spline)
    weights = cell_weights(grid.costs, params, unknown_ok, mask)
    start_cell = grid.cell_of(start[0], start[1])
    goal_cell = grid.cell_of(goal[0], goal[1])
    target = None if goal_blocked else goal_cell
    run = shortest_paths(weights, [start_cell], target, astar=planner == "astar")
    end_cell: tuple[int, int] | None = goal_cell
    if goal_blocked or not run.reached(goal_cell):
        if tol > 0:
            if target is not None:
                run = shortest_paths(weights, [start_cell], None, astar=False)
            end_cell = tolerance_goal(grid, run, goal, tol)
        else:
            end_cell = None
    if end_cell is None:
        raise no_path(grid, run, goal, "goal")
    cells = run.cells_to_source(end_cell)[::-1]
    end_xy = (goal[0], goal[1]) if end_cell == goal_cell else grid.centre_of(*end_cell)
    points, fraction = extract_path(grid, weights, run, cells, spline, start=start, end_xy=end_xy)
    smoothed = polyline_cost(grid, weights, points)
    ends = end_offsets_cost(grid, weights, (start_cell, start[:2]), (end_cell, end_xy))
    if spline is not None and smoothed > 1.005 * float(run.potential[end_cell]) + ends:
        points, fraction = extract_path(grid, weights, run, cells, None, start=start, end_xy=end_xy)
        smoothed = polyline_cost(grid, weights, points)
    poses = with_headings(points, grid.resolution)
    elapsed = (time.perf_counter() - t0) * 1000.0
    return GlobalPlan(
        poses=poses,
        cost=float(run.potential[end_cell]),
        length_m=path_length(poses),
        planning_ms=elapsed,
        settled=run.settled,
        planner=planner + ("+bspline" if use_bspline else ""),
        goal_used=end_xy,
        cells=cells,
        spline=spline,
        smoothed_cost=smoothed,
        spline_fraction=fraction,
    )

"""A lattice planner over (x, y, heading) whose paths the robot can drive (section 5.1, future work).

Headings take ``lattice_headings`` discrete values. From every state three motion primitives leave:
straight ahead, and arcs left and right of the minimum turning radius R that turn exactly one heading
step (arc length R * 2 pi / headings; the straight one has the same length). Positions stay
continuous; a state is closed per (cell bin, heading), with bins half a primitive wide. A primitive
costs its length in cells times the mean weight of the cells under it (the weights of the grid
planner, no B-spline), and is dropped when any of its points is in an impassable cell.

The search is A* with the grid planner's exact cost-to-goal (Dijkstra from the goal on the
8-connected graph, scaled by 0.9 since that graph overestimates straight diagonals by up to 8 %)
as the heuristic. Every few expansions it tries to finish with the shortest Dubins path (curves of
radius R and straight lines) to the goal pose and stops at the first one that is free. Every path is
a chain of arcs of radius >= R and straight lines: kinematically feasible by construction, including
the goal heading. It is not guaranteed optimal.
"""

from __future__ import annotations

import math
import time

import numpy as np
import numpy.typing as npt

from tofnav_cli.config import GlobalPlannerConfig, RobotConfig
from tofnav_cli.errors import WorkFailed
from tofnav_cli.planning import lattice_search
from tofnav_cli.planning.global_planner import GlobalPlan, Pose, cell_weights, check_pose, path_length
from tofnav_cli.planning.grid import PlanningGrid
from tofnav_cli.planning.lattice_search import WORD_TURNS
from tofnav_cli.planning.search import shortest_paths

Array = npt.NDArray[np.float64]
TWO_PI = 2.0 * math.pi
HEURISTIC_SCALE = 0.9


def turning_radius(robot: RobotConfig, params: GlobalPlannerConfig) -> float:
    """The robot's minimum turning radius, or the lattice default when it turns in place (0)."""
    return robot.min_turning_radius_m if robot.min_turning_radius_m > 0 else params.lattice_turning_radius_m


def arc_points(pose: Pose, curvature: float, length: float, spacing: float) -> Array:
    """Poses (K, 3) along a constant-curvature arc from ``pose`` (the start excluded)."""
    return lattice_search.arc(float(pose[0]), float(pose[1]), float(pose[2]), curvature, length, spacing)


def dubins_path(start: Pose, goal: Pose, radius: float, spacing: float) -> Array | None:
    """Poses along the shortest Dubins path (those whose end meets the goal pose), start excluded."""
    path = lattice_search.dubins(
        float(start[0]), float(start[1]), float(start[2]), np.asarray(goal, np.float64), radius, spacing, WORD_TURNS
    )
    return path if len(path) else None


def plan_lattice(
    grid: PlanningGrid,
    start: Pose,
    goal: Pose,
    params: GlobalPlannerConfig,
    robot: RobotConfig,
    *,
    allow_unknown: bool | None = None,
    max_expansions: int = 200_000,
) -> GlobalPlan:
    """A kinematically feasible plan from ``start`` to ``goal`` on an inflated grid."""
    unknown_ok = params.allow_unknown if allow_unknown is None else allow_unknown
    t0 = time.perf_counter()
    check_pose(grid, start, "start", unknown_ok, 0.0)
    check_pose(grid, goal, "goal", unknown_ok, 0.0)
    radius = turning_radius(robot, params)
    headings = params.lattice_headings
    dtheta = TWO_PI / headings
    step = radius * dtheta
    spacing = grid.resolution / 2
    weights = cell_weights(grid.costs, params, unknown_ok)
    goal_cell = grid.cell_of(goal[0], goal[1])
    to_goal = shortest_paths(weights, [goal_cell], None, astar=False).potential
    bin_size = max(grid.resolution, step / 2)
    r0, c0 = grid.cell_of(start[0], start[1])
    if not math.isfinite(float(to_goal[r0, c0])):
        raise WorkFailed(f"no path to the goal ({goal[0]:g}, {goal[1]:g}): the goal cannot be reached from the start")
    poses, total, expanded, closest = lattice_search.search(
        np.array(start, np.float64),
        round(lattice_search.mod2pi(start[2]) / dtheta) % headings,
        np.array(goal, np.float64),
        weights,
        to_goal,
        HEURISTIC_SCALE,
        radius,
        headings,
        spacing,
        bin_size,
        max_expansions,
        float(grid.origin[0]),
        float(grid.origin[1]),
        float(grid.resolution),
        WORD_TURNS,
    )
    if not len(poses):
        raise WorkFailed(
            f"no path to the goal ({goal[0]:g}, {goal[1]:g}) with turning radius {radius:g} m: "
            f"the lattice search expanded {expanded} states and ended at "
            f"({closest[1]:.2f}, {closest[2]:.2f}), {closest[0]:.2f} m from it"
        )
    poses[:, 2] = np.arctan2(np.sin(poses[:, 2]), np.cos(poses[:, 2]))
    return GlobalPlan(
        poses=poses,
        cost=total,
        length_m=path_length(poses),
        planning_ms=(time.perf_counter() - t0) * 1000.0,
        settled=expanded,
        planner="lattice",
        goal_used=(goal[0], goal[1]),
        smoothed_cost=total,
        spline_fraction=0.0,
    )

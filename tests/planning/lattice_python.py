"""The lattice planner in plain Python: the reference that the compiled one must equal bit for bit.

The former ``tofnav_cli/planning/lattice.py``, unchanged but for this paragraph:
a lattice planner over (x, y, heading) whose paths the robot can drive (section 5.1, future work).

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

import heapq
import math
import time

import numpy as np
import numpy.typing as npt

from tofnav_cli.config import GlobalPlannerConfig, RobotConfig
from tofnav_cli.errors import WorkFailed
from tofnav_cli.planning.global_planner import GlobalPlan, Pose, cell_weights, check_pose, path_length
from tofnav_cli.planning.grid import PlanningGrid
from tofnav_cli.planning.search import shortest_paths

Array = npt.NDArray[np.float64]
TWO_PI = 2.0 * math.pi
HEURISTIC_SCALE = 0.9


def turning_radius(robot: RobotConfig, params: GlobalPlannerConfig) -> float:
    """The robot's minimum turning radius, or the lattice default when it turns in place (0)."""
    return robot.min_turning_radius_m if robot.min_turning_radius_m > 0 else params.lattice_turning_radius_m


def _mod2pi(a: float) -> float:
    return a - TWO_PI * math.floor(a / TWO_PI)


def arc_points(pose: Pose, curvature: float, length: float, spacing: float) -> Array:
    """Poses (K, 3) along a constant-curvature arc from ``pose`` (the start excluded)."""
    count = max(1, math.ceil(length / spacing))
    s = np.linspace(0.0, length, count + 1)[1:]
    x, y, yaw = pose
    if abs(curvature) < 1e-12:
        return np.column_stack([x + s * math.cos(yaw), y + s * math.sin(yaw), np.full_like(s, yaw)])
    r = 1.0 / curvature
    th = yaw + s * curvature
    return np.column_stack([x + r * (np.sin(th) - math.sin(yaw)), y - r * (np.cos(th) - math.cos(yaw)), th])


def _dubins_words(alpha: float, beta: float, d: float) -> list[tuple[str, float, float, float]]:
    sa, sb, ca, cb = math.sin(alpha), math.sin(beta), math.cos(alpha), math.cos(beta)
    cab = math.cos(alpha - beta)
    words: list[tuple[str, float, float, float]] = []
    p2 = 2 + d * d - 2 * cab + 2 * d * (sa - sb)
    if p2 >= 0:
        tmp = math.atan2(cb - ca, d + sa - sb)
        words.append(("LSL", _mod2pi(-alpha + tmp), math.sqrt(p2), _mod2pi(beta - tmp)))
    p2 = 2 + d * d - 2 * cab + 2 * d * (sb - sa)
    if p2 >= 0:
        tmp = math.atan2(ca - cb, d - sa + sb)
        words.append(("RSR", _mod2pi(alpha - tmp), math.sqrt(p2), _mod2pi(-beta + tmp)))
    p2 = -2 + d * d + 2 * cab + 2 * d * (sa + sb)
    if p2 >= 0:
        p = math.sqrt(p2)
        tmp = math.atan2(-ca - cb, d + sa + sb) - math.atan2(-2.0, p)
        words.append(("LSR", _mod2pi(-alpha + tmp), p, _mod2pi(-_mod2pi(beta) + tmp)))
    p2 = d * d - 2 + 2 * cab - 2 * d * (sa + sb)
    if p2 >= 0:
        p = math.sqrt(p2)
        tmp = math.atan2(ca + cb, d - sa - sb) - math.atan2(2.0, p)
        words.append(("RSL", _mod2pi(alpha - tmp), p, _mod2pi(beta - tmp)))
    c = (6.0 - d * d + 2 * cab + 2 * d * (sa - sb)) / 8.0
    if abs(c) <= 1:
        p = _mod2pi(TWO_PI - math.acos(c))
        t = _mod2pi(alpha - math.atan2(ca - cb, d - sa + sb) + p / 2)
        words.append(("RLR", t, p, _mod2pi(alpha - beta - t + p)))
    c = (6.0 - d * d + 2 * cab + 2 * d * (sb - sa)) / 8.0
    if abs(c) <= 1:
        p = _mod2pi(TWO_PI - math.acos(c))
        t = _mod2pi(-alpha - math.atan2(ca - cb, d + sa - sb) + p / 2)
        words.append(("LRL", t, p, _mod2pi(_mod2pi(beta) - alpha - t + p)))
    return words


def dubins_path(start: Pose, goal: Pose, radius: float, spacing: float) -> Array | None:
    """Poses along the shortest Dubins path (those whose end meets the goal pose), start excluded."""
    dx, dy = goal[0] - start[0], goal[1] - start[1]
    d = math.hypot(dx, dy) / radius
    phi = math.atan2(dy, dx)
    alpha, beta = _mod2pi(start[2] - phi), _mod2pi(goal[2] - phi)
    best: Array | None = None
    best_length = math.inf
    for word, *lengths in sorted(_dubins_words(alpha, beta, d), key=lambda w: w[1] + w[2] + w[3]):
        total = sum(lengths) * radius
        if total >= best_length:
            continue
        pose = start
        chunks = []
        for kind, length in zip(word, lengths, strict=True):
            if length * radius < 1e-9:
                continue
            curvature = {"L": 1.0 / radius, "R": -1.0 / radius, "S": 0.0}[kind]
            chunk = arc_points(pose, curvature, length * radius, spacing)
            chunks.append(chunk)
            pose = (float(chunk[-1, 0]), float(chunk[-1, 1]), float(chunk[-1, 2]))
        if not chunks:
            continue
        end_error = math.hypot(pose[0] - goal[0], pose[1] - goal[1])
        if end_error > 1e-6 * max(1.0, radius) or abs(math.remainder(pose[2] - goal[2], TWO_PI)) > 1e-6:
            continue
        best = np.vstack(chunks)
        best_length = total
    return best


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
    rows, cols = grid.shape
    bin_size = max(grid.resolution, step / 2)

    def heuristic(x: float, y: float) -> float:
        r, c = grid.cell_of(x, y)
        if not (0 <= r < rows and 0 <= c < cols):
            return math.inf
        return HEURISTIC_SCALE * float(to_goal[r, c])

    def cost_of(points: Array) -> float:
        r, c = grid.cells_of(points[:, :2])
        inside = grid.inside(points[:, :2])
        w = weights[r, c]
        if not inside.all() or not np.all(np.isfinite(w)):
            return math.inf
        return float(np.mean(w)) * (len(points) * spacing) / grid.resolution

    def key(x: float, y: float, h: int) -> tuple[int, int, int]:
        return (math.floor((x - grid.origin[0]) / bin_size), math.floor((y - grid.origin[1]) / bin_size), h)

    h0 = round(_mod2pi(start[2]) / dtheta) % headings
    start_state = (start[0], start[1], start[2])
    if not math.isfinite(heuristic(start[0], start[1])):
        raise WorkFailed(f"no path to the goal ({goal[0]:g}, {goal[1]:g}): the goal cannot be reached from the start")
    nodes: list[tuple[Pose, int, int, Array | None, float]] = [(start_state, h0, -1, None, 0.0)]
    open_heap: list[tuple[float, int]] = [(heuristic(start[0], start[1]), 0)]
    closed: set[tuple[int, int, int]] = set()
    finish: tuple[int, Array, float] | None = None
    expanded = 0
    closest = (math.inf, start[0], start[1])
    while open_heap and expanded < max_expansions:
        _, index = heapq.heappop(open_heap)
        pose, h, _, _, g = nodes[index]
        k = key(pose[0], pose[1], h)
        if k in closed:
            continue
        closed.add(k)
        expanded += 1
        dist = math.hypot(goal[0] - pose[0], goal[1] - pose[1])
        if dist < closest[0]:
            closest = (dist, pose[0], pose[1])
        if expanded % 4 == 1 or dist < 4 * radius:
            shot = dubins_path(pose, goal, radius, spacing)
            if shot is not None:
                c = cost_of(shot)
                if math.isfinite(c):
                    finish = (index, shot, g + c)
                    break
        for turn in (0, 1, -1):
            points = arc_points(pose, turn / radius, step, spacing)
            c = cost_of(points)
            if not math.isfinite(c):
                continue
            nh = (h + turn) % headings
            end = (float(points[-1, 0]), float(points[-1, 1]), float(points[-1, 2]))
            if key(end[0], end[1], nh) in closed:
                continue
            hv = heuristic(end[0], end[1])
            if not math.isfinite(hv):
                continue
            nodes.append((end, nh, index, points, g + c))
            heapq.heappush(open_heap, (g + c + hv, len(nodes) - 1))
    if finish is None:
        raise WorkFailed(
            f"no path to the goal ({goal[0]:g}, {goal[1]:g}) with turning radius {radius:g} m: "
            f"the lattice search expanded {expanded} states and ended at "
            f"({closest[1]:.2f}, {closest[2]:.2f}), {closest[0]:.2f} m from it"
        )
    index, shot, total = finish
    chunks: list[Array] = [shot]
    while index >= 0:
        _, _, parent, primitive, _ = nodes[index]
        if primitive is not None:
            chunks.append(primitive)
        index = parent
    chunks.append(np.array([[start[0], start[1], start[2]]]))
    poses = np.vstack(chunks[::-1])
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

"""The local planner of section 3.4.4, run in simulation: DWA or trajectory rollout along a global plan.

Every control period (1 / controller_frequency) the planner samples (v, w) pairs, simulates each for
``sim_time`` with the differential-drive / skid-steer model (x' = v cos(theta), y' = v sin(theta),
theta' = w), drops those that collide and drives the cheapest for one period. As in ROS's
base_local_planner:

- ``dwa``: the samples are the velocities reachable within one control period under the
  acceleration limits, each simulated at constant velocity;
- ``rollout``: the samples are those reachable within the whole simulation time, and each trajectory
  accelerates from the current velocity towards its sample at the acceleration limits.

Cost of a trajectory = path_distance_bias * (distance of its end to the global plan, m)
+ goal_distance_bias * (distance of its end to the local goal, m) + occdist_scale * (highest cell cost
along it, 0..252). The local goal is the farthest plan pose inside the local window, ahead of the
robot's progress along the plan. A trajectory collides when a pose's centre is in an inscribed,
lethal (or disallowed unknown) cell or the footprint polygon touches a lethal cell. Within the goal
distance tolerance the robot turns in place to the goal heading.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from tofnav_cli.config import LocalPlannerConfig, RobotConfig
from tofnav_cli.core.arrays import Table
from tofnav_cli.errors import InputError
from tofnav_cli.mapping.distance import distance_cells
from tofnav_cli.mapping.inflation import INSCRIBED, LETHAL, footprint_radii
from tofnav_cli.planning import rollout
from tofnav_cli.planning.grid import PlanningGrid

LOCAL_PLANNERS = ("dwa", "rollout")
Array = npt.NDArray[np.float64]
Metric = float | int | str | bool | None  # a value of the trajectory metrics (JSON)


@dataclass
class Snapshot:
    """The sampled trajectories of one control step (figure 25)."""

    time_s: float
    pose: tuple[float, float, float]
    trajectories: Array
    costs: Array
    valid: npt.NDArray[np.bool_]
    chosen: int


@dataclass
class LocalResult:
    """Executed trajectory (t, x, y, yaw), velocity commands (t, v, w), snapshots and the outcome."""

    trajectory: Array
    commands: Array
    snapshots: list[Snapshot] = field(default_factory=list)
    reached: bool = False
    outcome: str = ""
    metrics: dict[str, Metric] = field(default_factory=dict)


def footprint_outline(footprint: list[list[float]], spacing: float) -> Array:
    """Points along the footprint polygon's edges, at most ``spacing`` apart (robot frame)."""
    poly = np.asarray(footprint, dtype=np.float64)
    points = []
    for a, b in zip(poly, np.roll(poly, -1, axis=0), strict=True):
        count = max(1, math.ceil(float(np.hypot(*(b - a))) / spacing))
        t = np.arange(count)[:, None] / count
        points.append(a[None, :] * (1 - t) + b[None, :] * t)
    out: Array = np.vstack(points)
    return out


class CollisionChecker:
    """Centre against inscribed / lethal cells, footprint outline against lethal cells."""

    def __init__(self, grid: PlanningGrid, footprint: list[list[float]], allow_unknown: bool) -> None:
        self.grid = grid
        self.blocked = grid.blocked(allow_unknown)
        self.outline = footprint_outline(footprint, grid.resolution / 2)
        self.pieces = rollout.outline_pieces(self.outline, grid.resolution)
        _, self.circumscribed = footprint_radii(footprint)
        lethal = grid.costs == LETHAL
        self.lethal = lethal
        if lethal.any():
            self.distance: Array = distance_cells(~lethal) * grid.resolution
        else:
            self.distance = np.full(grid.shape, np.inf)
        self.placement = (float(grid.origin[0]), float(grid.origin[1]), float(grid.resolution))

    def lookup(self, xy: Array, table: Table, outside: float) -> Array:
        """``table`` at the cells of the points ``xy`` (..., 2), ``outside`` beyond the grid, as float64."""
        flat = xy.reshape(-1, 2)
        x, y = np.ascontiguousarray(flat[:, 0]), np.ascontiguousarray(flat[:, 1])
        values = np.asarray(table, np.float64)
        out = rollout.lookup_cells(x, y, values, float(outside), *self.placement)
        return out.reshape(xy.shape[:-1])

    def highest_cost(self, poses: Array, table: Array, outside: float) -> Array:
        """Per trajectory of ``poses`` (S, K, 3), the highest ``table`` value along it."""
        x, y = np.ascontiguousarray(poses[..., 0]), np.ascontiguousarray(poses[..., 1])
        return rollout.highest_along(x, y, table, float(outside), *self.placement)

    def clearance(self, poses: Array) -> Array:
        """Distance from each pose's footprint outline to the nearest lethal cell centre, metres."""
        c = np.cos(poses[..., 2])[..., None]
        s = np.sin(poses[..., 2])[..., None]
        ox, oy = self.outline[:, 0], self.outline[:, 1]
        xy = np.stack([poses[..., 0, None] + c * ox - s * oy, poses[..., 1, None] + s * ox + c * oy], axis=-1)
        return np.asarray(self.lookup(xy, self.distance, 0.0).min(axis=-1), dtype=np.float64)

    def collides(self, poses: Array) -> npt.NDArray[np.bool_]:
        """Per pose: True where the robot would be in collision (poses (..., 3))."""
        flat = poses.reshape(-1, 3)
        x, y = np.ascontiguousarray(flat[:, 0]), np.ascontiguousarray(flat[:, 1])
        near_m = self.circumscribed + self.grid.resolution
        out = rollout.footprint_collides(
            x,
            y,
            np.cos(flat[:, 2]),
            np.sin(flat[:, 2]),
            self.outline,
            self.pieces,
            self.blocked,
            self.distance,
            self.lethal,
            near_m,
            *self.placement,
        )
        return out.reshape(poses.shape[:-1])


class Rollouts:
    """One control step's samples simulated, checked and measured: two compiled calls around numpy's
    cosines and sines of the headings (the same values the positions and the footprint checks use)."""

    def __init__(
        self,
        checker: CollisionChecker,
        path_distance: Array,
        costs: Array,
        *,
        sim_time: float,
        steps: int,
        acc_v: float | None = None,
        acc_w: float | None = None,
    ) -> None:
        self.checker = checker
        self.path_distance = path_distance
        self.costs = costs
        self.steps = steps
        self.dt = sim_time / steps
        self.ramp = acc_v is not None and acc_w is not None
        self.v_step = acc_v * self.dt if acc_v is not None else 0.0
        self.w_step = acc_w * self.dt if acc_w is not None else 0.0
        self.near_m = checker.circumscribed + checker.grid.resolution

    def score(
        self, pose: tuple[float, float, float], v0: float, w0: float, v: Array, w: Array
    ) -> tuple[Array, Array, npt.NDArray[np.bool_], Array, Array, Array, Array]:
        """Every pair of the speed samples ``v`` and the turn-rate samples ``w`` (speed-major): positions
        x, y (S, steps + 1); per pair: collides, path distance at the end, highest cost along it,
        first-step speed and turn rate."""
        vel, first_v, first_w, yaw = rollout.sample_rollouts(
            float(v0), float(w0), float(pose[2]), v, w, self.v_step, self.w_step, self.steps, self.ramp, self.dt
        )
        check = self.checker
        xs, ys, collide, end_distance, highest = rollout.score_rollouts(
            float(pose[0]),
            float(pose[1]),
            vel,
            np.cos(yaw),
            np.sin(yaw),
            self.dt,
            check.outline,
            check.pieces,
            check.blocked,
            check.distance,
            check.lethal,
            self.near_m,
            self.path_distance,
            self.costs,
            float(INSCRIBED - 1),
            *check.placement,
        )
        return xs, ys, collide, end_distance, highest, np.repeat(first_v, w.size), np.tile(first_w, v.size)


def simulate(
    pose: tuple[float, float, float],
    v0: float,
    w0: float,
    v: Array,
    w: Array,
    *,
    sim_time: float,
    steps: int,
    acc_v: float | None = None,
    acc_w: float | None = None,
) -> tuple[Array, Array, Array]:
    """Poses (S, steps + 1, 3) for samples (v, w); with accelerations, ramps from (v0, w0) to them."""
    dt = sim_time / steps
    ramp = acc_v is not None and acc_w is not None
    v_step = acc_v * dt if acc_v is not None else 0.0
    w_step = acc_w * dt if acc_w is not None else 0.0
    vel, first_v = rollout.ramp_velocities(float(v0), np.asarray(v, np.float64), v_step, steps, ramp)
    rot, first_w = rollout.ramp_velocities(float(w0), np.asarray(w, np.float64), w_step, steps, ramp)
    yaw = rollout.headings(float(pose[2]), rot, dt)
    before = yaw[:, :-1]
    xs, ys = rollout.positions(float(pose[0]), float(pose[1]), vel, np.cos(before), np.sin(before), dt)
    out: Array = np.stack([xs, ys, yaw], axis=-1)
    return out, first_v, first_w


def _samples(low: float, high: float, count: int, extra: list[float]) -> Array:
    values = np.linspace(low, high, max(count, 1)) if high > low else np.array([low])
    add = [e for e in extra if low - 1e-12 <= e <= high + 1e-12]
    return np.unique(np.concatenate([values, np.asarray(add, dtype=np.float64)]))


def follow_plan(
    grid: PlanningGrid,
    plan: Array,
    goal: tuple[float, float, float],
    robot: RobotConfig,
    params: LocalPlannerConfig,
    *,
    mode: str = "dwa",
    allow_unknown: bool = False,
    snapshot_every_s: float = 1.0,
    start: tuple[float, float, float] | None = None,
) -> LocalResult:
    """Drive the simulated robot from ``start`` (default: the plan's first pose) along ``plan``."""
    if mode not in LOCAL_PLANNERS:
        raise InputError(f"--local {mode}: expected dwa or rollout")
    checker = CollisionChecker(grid, robot.footprint, allow_unknown)
    period = 1.0 / params.controller_frequency_hz
    sim_time = params.sim_time_s
    plan_xy = plan[:, :2]
    plan_mask = np.zeros(grid.shape, dtype=bool)
    rows, cols = grid.cells_of(plan_xy)
    plan_mask[rows, cols] = True
    path_distance = distance_cells(~plan_mask) * grid.resolution
    costs = grid.costs.astype(np.float64)
    costs[costs > LETHAL - 2] = INSCRIBED - 1
    state = (float(plan[0, 0]), float(plan[0, 1]), float(plan[0, 2])) if start is None else start
    v0 = w0 = 0.0
    t = 0.0
    progress = 0
    half = params.window_m / 2
    trajectory = [(t, *state)]
    commands: list[tuple[float, float, float]] = []
    snapshots: list[Snapshot] = []
    next_snapshot = 0.0
    blocked_steps = 0
    outcome = "time limit"
    reached = False
    vmax_step = max(robot.max_vel_x, 1e-6)
    steps = max(
        2,
        math.ceil(vmax_step * sim_time / params.sim_granularity_m),
        math.ceil(robot.max_vel_theta * sim_time / 0.05),
    )
    rollouts = Rollouts(
        checker,
        path_distance,
        costs,
        sim_time=sim_time,
        steps=steps,
        acc_v=robot.acc_lim_x if mode == "rollout" else None,
        acc_w=robot.acc_lim_theta if mode == "rollout" else None,
    )
    plan_x, plan_y = np.ascontiguousarray(plan_xy[:, 0]), np.ascontiguousarray(plan_xy[:, 1])
    window = max(1, int(4 * half / grid.resolution))
    best_distance = math.inf
    best_time = 0.0
    while t < params.max_sim_time_s:
        x, y, yaw = state
        dist_goal = math.hypot(goal[0] - x, goal[1] - y)
        if dist_goal < best_distance - 0.1:
            best_distance, best_time = dist_goal, t
        if dist_goal > params.xy_goal_tolerance_m and t - best_time > params.stall_time_s:
            outcome = f"stalled: the goal came no closer for {params.stall_time_s:g} s"
            commands.append((t, 0.0, 0.0))
            break
        if dist_goal <= params.xy_goal_tolerance_m:
            err = float(math.remainder(goal[2] - yaw, 2 * math.pi))
            if abs(err) <= params.yaw_goal_tolerance_rad and abs(v0) < 1e-3:
                reached = True
                outcome = "goal reached"
                break
            v_cmd = max(0.0, v0 - robot.acc_lim_x * period)
            want = float(np.clip(2.0 * err, -robot.max_vel_theta, robot.max_vel_theta))
            w_cmd = float(np.clip(want, w0 - robot.acc_lim_theta * period, w0 + robot.acc_lim_theta * period))
            if abs(err) <= params.yaw_goal_tolerance_rad:
                w_cmd = 0.0 if abs(w0) <= robot.acc_lim_theta * period else w_cmd
            poses, _, _ = simulate(state, v0, w0, np.array([v_cmd]), np.array([w_cmd]), sim_time=period, steps=4)
            if checker.collides(poses).any():
                v_cmd, w_cmd = 0.0, 0.0
                poses, _, _ = simulate(state, v0, w0, np.array([0.0]), np.array([0.0]), sim_time=period, steps=4)
        else:
            near = int(np.argmin(np.hypot(plan_x[progress:][:window] - x, plan_y[progress:][:window] - y)))
            progress += near
            local_goal = plan_xy[progress + rollout.window_end(plan_x, plan_y, progress, x, y, half) - 1]
            horizon = sim_time if mode == "rollout" else period
            v_lo = max(robot.min_vel_x, v0 - robot.acc_lim_x * horizon)
            v_hi = min(robot.max_vel_x, v0 + robot.acc_lim_x * horizon)
            w_lo = max(-robot.max_vel_theta, w0 - robot.acc_lim_theta * horizon)
            w_hi = min(robot.max_vel_theta, w0 + robot.acc_lim_theta * horizon)
            vs = _samples(v_lo, v_hi, params.vx_samples, [v0])
            ws = _samples(w_lo, w_hi, params.vtheta_samples, [0.0, w0])
            vv, ww = np.repeat(vs, ws.size), np.tile(ws, vs.size)
            xs, ys, collide, pdist, occ, first_v, first_w = rollouts.score(state, v0, w0, vs, ws)
            gdist = np.hypot(xs[:, -1] - local_goal[0], ys[:, -1] - local_goal[1])
            score = params.path_distance_bias * pdist + params.goal_distance_bias * gdist + params.occdist_scale * occ
            score[collide] = np.inf
            moving = (np.abs(vv) > 1e-6) | (np.abs(ww) > 1e-6)
            score[~moving & np.isfinite(score)] += 1e-6
            best = int(np.argmin(score))
            if t >= next_snapshot:
                snapshots.append(
                    Snapshot(t, state, np.stack([xs, ys], axis=-1), score.copy(), np.logical_not(collide), best)
                )
                next_snapshot += snapshot_every_s
            if not np.isfinite(score[best]):
                blocked_steps += 1
                v_cmd = max(0.0, v0 - robot.acc_lim_x * period)
                w_cmd = 0.0
                if blocked_steps * period >= 2.0 and v_cmd == 0.0:
                    outcome = "blocked: every sampled trajectory collides"
                    commands.append((t, 0.0, 0.0))
                    break
            else:
                blocked_steps = 0
                v_cmd, w_cmd = float(first_v[best]), float(first_w[best])
            poses, _, _ = simulate(state, v0, w0, np.array([v_cmd]), np.array([w_cmd]), sim_time=period, steps=4)
        commands.append((t, v_cmd, w_cmd))
        state = (
            float(poses[0, -1, 0]),
            float(poses[0, -1, 1]),
            float(math.remainder(poses[0, -1, 2], 2 * math.pi)),
        )
        v0, w0 = v_cmd, w_cmd
        t += period
        trajectory.append((t, *state))
    traj = np.asarray(trajectory, dtype=np.float64)
    cmds = np.asarray(commands, dtype=np.float64).reshape(-1, 3)
    result = LocalResult(traj, cmds, snapshots, reached, outcome)
    result.metrics = trajectory_metrics(result, goal, checker)
    return result


def trajectory_metrics(
    result: LocalResult, goal: tuple[float, float, float], checker: CollisionChecker
) -> dict[str, Metric]:
    """Time to goal, minimum clearance, length, curvature, goal heading error, in-place rotations."""
    traj = result.trajectory
    xy = traj[:, 1:3]
    steps = np.hypot(*np.diff(xy, axis=0).T) if len(xy) > 1 else np.zeros(0)
    turn = np.abs(np.diff(np.unwrap(traj[:, 3]))) if len(traj) > 1 else np.zeros(0)
    moving = steps > 1e-4
    curvature = turn[moving] / steps[moving] if moving.any() else np.zeros(0)
    cmds = result.commands
    rotating = (np.abs(cmds[:, 1]) < 1e-3) & (np.abs(cmds[:, 2]) > 0.05) if len(cmds) else np.zeros(0, bool)
    episodes = int(np.sum(rotating[1:] & ~rotating[:-1]) + (1 if len(rotating) and rotating[0] else 0))
    clearance = checker.clearance(traj[:, 1:4][:, [0, 1, 2]])
    return {
        "reached": result.reached,
        "outcome": result.outcome,
        "time_to_goal_s": float(traj[-1, 0]) if result.reached else None,
        "simulated_s": float(traj[-1, 0]),
        "min_clearance_m": float(np.min(clearance)) if clearance.size else None,
        "length_m": float(np.sum(steps)),
        "mean_curvature_1pm": float(np.mean(curvature)) if curvature.size else 0.0,
        "max_curvature_1pm": float(np.max(curvature)) if curvature.size else 0.0,
        "goal_distance_m": float(math.hypot(goal[0] - traj[-1, 1], goal[1] - traj[-1, 2])),
        "goal_heading_error_deg": abs(math.degrees(math.remainder(goal[2] - traj[-1, 3], 2 * math.pi))),
        "in_place_rotations": episodes,
        "collisions": int(checker.collides(traj[:, 1:4]).sum()),
    }

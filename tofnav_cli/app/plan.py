"""``tofnav plan`` without the terminal: plan on a grid, follow the plan, replan along a recording.

:func:`plan_on_grid` is the one call for a single costmap (a map file, or one costmap of a processed
run), :func:`replan_along` the one for all the costmaps of a run; :func:`write_plan_recording` writes
either result as MCAP.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np

from tofnav_cli.app.warmup import warm_planning, warm_pose_pair
from tofnav_cli.config import Config
from tofnav_cli.errors import InputError, TofnavError, WorkFailed
from tofnav_cli.planning.global_planner import GlobalPlan, Pose, plan_global
from tofnav_cli.planning.grid import PlanningGrid
from tofnav_cli.planning.lattice import plan_lattice
from tofnav_cli.planning.local_planner import follow_plan
from tofnav_cli.planning.maps import inflate_grid
from tofnav_cli.planning.outcome import PlanOptions, PlanOutcome, ReplanEvent, Replanning


def parse_pose(text: str, what: str) -> Pose:
    """``x,y,yaw`` (metres, metres, radians) as given to --start / --goal."""
    parts = [p.strip() for p in text.split(",")]
    try:
        values = [float(p) for p in parts]
    except ValueError:
        values = []
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise InputError(f"--{what} {text!r}: expected x,y,yaw (metres, metres, radians), e.g. 1.0,2.5,0.0")
    return values[0], values[1], values[2]


def global_plan(grid: PlanningGrid, start: Pose, goal: Pose, config: Config, options: PlanOptions) -> GlobalPlan:
    """The global plan of the chosen planner on an inflated grid."""
    method = options.global_method(config.global_planner)
    if method == "lattice":
        return plan_lattice(grid, start, goal, config.global_planner, config.robot, allow_unknown=options.allow_unknown)
    return plan_global(
        grid,
        start,
        goal,
        config.global_planner,
        method,
        use_bspline=options.use_bspline,
        allow_unknown=options.allow_unknown,
        tolerance=options.tolerance,
    )


def plan_on_grid(
    grid: PlanningGrid,
    start: Pose,
    goal: Pose,
    config: Config,
    options: PlanOptions,
    *,
    inflated: bool = True,
    warm: bool = True,
) -> PlanOutcome:
    """Plan on one costmap (inflated unless ``inflated`` is False) and follow the plan in simulation.

    With ``warm``, the same planners run on a small grid first, so that planning_ms holds no compilation.
    """
    options.check(config.global_planner, config.local_planner)
    if not inflated:
        grid = inflate_grid(grid, config)
    if warm:
        warm_planners(config, options, grid.resolution)
    plan = global_plan(grid, start, goal, config, options)
    reference = None
    if options.global_method(config.global_planner) == "lattice":
        reference = plan_global(
            grid, start, goal, config.global_planner, "dijkstra", allow_unknown=options.allow_unknown
        )
    local = None
    mode = options.local_method(config.local_planner)
    if mode is not None:
        unknown_ok = config.global_planner.allow_unknown if options.allow_unknown is None else options.allow_unknown
        end_goal = (plan.goal_used[0], plan.goal_used[1], goal[2])
        local = follow_plan(
            grid,
            plan.poses,
            end_goal,
            config.robot,
            config.local_planner,
            mode=mode,
            allow_unknown=unknown_ok,
            start=start,
        )
    return PlanOutcome(grid, start, goal, plan, local, reference)


def warm_planners(config: Config, options: PlanOptions, resolution: float) -> None:
    """The chosen planners once on a small free grid: their kernels loaded before any planning_ms."""
    start, goal = warm_pose_pair(resolution)
    warm_planning(config, lambda grid: plan_on_grid(grid, start, goal, config, options, warm=False), resolution)


def plan_blocked(plan: GlobalPlan, grid: PlanningGrid, allow_unknown: bool) -> bool:
    """True when a pose of the plan lies in a cell the new costmap blocks."""
    xy = plan.poses[:, :2]
    inside = grid.inside(xy)
    if not inside.any():
        return False
    rows, cols = grid.cells_of(xy[inside])
    return bool(grid.blocked(allow_unknown)[rows, cols].any())


def replan_along(
    grids: list[PlanningGrid],
    start: Pose,
    goal: Pose,
    config: Config,
    options: PlanOptions,
    robot_pose: Callable[[int], Pose] | None = None,
) -> Replanning:
    """Plan on the first costmap and again at every costmap that blocks the plan in force.

    With ``robot_pose`` (the run's odometry at a stamp) every plan starts where the robot was when its
    costmap was published, and the local planner starts from the robot's pose at the last costmap; the
    given ``start`` is then used only where the odometry has no answer.
    """
    options.check(config.global_planner, config.local_planner)
    unknown_ok = config.global_planner.allow_unknown if options.allow_unknown is None else options.allow_unknown
    inflated = [inflate_grid(g, config) for g in grids]
    if inflated:
        warm_planners(config, options, inflated[0].resolution)
    result = Replanning(inflated)
    current: GlobalPlan | None = None
    last_grid: PlanningGrid | None = None
    for grid in inflated:
        if current is not None and not plan_blocked(current, grid, unknown_ok):
            continue
        reason = "first costmap" if current is None and not result.events else "plan blocked"
        if current is None and result.events:
            reason = "no plan yet"
        here = robot_pose(grid.stamp_ns) if robot_pose is not None else start
        try:
            current = global_plan(grid, here, goal, config, options)
        except TofnavError as error:
            result.events.append(ReplanEvent(grid.stamp_ns, reason, planned=False, error=str(error)))
            current = None
            continue
        last_grid = grid
        result.plans.append((grid.stamp_ns, current))
        result.events.append(ReplanEvent(grid.stamp_ns, reason, planned=True, length_m=current.length_m))
    if current is None or last_grid is None:
        detail = (result.events[-1].error if result.events else None) or "no costmap"
        raise WorkFailed(f"no path on the last costmap of the run (stamp {inflated[-1].stamp_ns}): {detail}")
    final_grid = inflated[-1]
    final_start = robot_pose(final_grid.stamp_ns) if robot_pose is not None else start
    if robot_pose is not None and last_grid is not final_grid:
        # the robot has driven on since the plan in force: the local planner starts from where it is now
        current = global_plan(final_grid, final_start, goal, config, options)
        result.plans.append((final_grid.stamp_ns, current))
        result.events.append(
            ReplanEvent(final_grid.stamp_ns, "robot pose at the last costmap", planned=True, length_m=current.length_m)
        )
    local = None
    mode = options.local_method(config.local_planner)
    if mode is not None:
        local = follow_plan(
            final_grid,
            current.poses,
            (current.goal_used[0], current.goal_used[1], goal[2]),
            config.robot,
            config.local_planner,
            mode=mode,
            allow_unknown=unknown_ok,
            start=final_start,
        )
    result.final = PlanOutcome(final_grid, final_start, goal, current, local)
    return result


def write_plan_recording(
    path: Path,
    outcomes: list[tuple[int, GlobalPlan]],
    grids: list[PlanningGrid],
    final: PlanOutcome,
    config: Config,
    *,
    metadata: dict[str, str],
) -> dict[str, int]:
    """MCAP with /tofnav/plan, /tofnav/trajectory, /tofnav/cmd_vel, /tofnav/costmap, /tf_static, /tf."""
    from tofnav_cli.core.frames import StampedTransform
    from tofnav_cli.core.transforms import quaternion_from_yaw, static_chain
    from tofnav_cli.io.writer import RecordingWriter
    from tofnav_cli.mapping.inflation import to_occupancy

    frame = final.grid.frame_id
    base = config.frames.base_frame
    with RecordingWriter(path, metadata=metadata) as writer:
        msgs = writer.msgs
        first = min([g.stamp_ns for g in grids] + [s for s, _ in outcomes])
        statics = static_chain(config.frames.tf_chain, first)
        writer.write("/tf_static", "tf2_msgs/msg/TFMessage", msgs.tf_message(statics), first)
        for grid in grids:
            writer.write(
                "/tofnav/costmap",
                "nav_msgs/msg/OccupancyGrid",
                msgs.occupancy_grid(
                    grid.stamp_ns, grid.frame_id, to_occupancy(grid.costs), grid.resolution, grid.origin
                ),
                grid.stamp_ns,
            )
        for stamp, plan in outcomes:
            writer.write("/tofnav/plan", "nav_msgs/msg/Path", msgs.path(stamp, frame, plan.poses), stamp)
        local = final.local
        if local is not None:
            t0 = final.grid.stamp_ns
            traj = local.trajectory
            end = t0 + round(float(traj[-1, 0]) * 1e9)
            writer.write("/tofnav/trajectory", "nav_msgs/msg/Path", msgs.path(end, frame, traj[:, 1:4]), end)
            for t, v, w in local.commands:
                stamp = t0 + round(float(t) * 1e9)
                writer.write(
                    "/tofnav/cmd_vel",
                    "geometry_msgs/msg/TwistStamped",
                    msgs.twist_stamped(stamp, base, v, w),
                    stamp,
                )
            for t, x, y, yaw in traj:
                stamp = t0 + round(float(t) * 1e9)
                tf = StampedTransform(stamp, frame, base, np.array([x, y, 0.0]), quaternion_from_yaw(float(yaw)))
                writer.write("/tf", "tf2_msgs/msg/TFMessage", msgs.tf_message([tf]), stamp)
        counts = writer.counts
    return counts

"""The HTML report of ``tofnav plan``: costmap with the paths, local trajectories (figure 25), metrics."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from tofnav_cli.planning.global_planner import GlobalPlan
from tofnav_cli.planning.grid import PlanningGrid
from tofnav_cli.planning.outcome import PlanOutcome, Replanning
from tofnav_cli.report.html import Figure, Section, Table, figure_png, grid_extent, new_figure, render_report
from tofnav_cli.text import for_figure


def _costmap_axes(ax: Any, grid: PlanningGrid) -> None:
    extent = grid_extent(grid.origin, grid.shape, grid.resolution)
    shown = np.ma.masked_equal(grid.costs.astype(np.float64), 255)
    ax.set_facecolor("#c8c8e0")
    ax.imshow(shown, origin="lower", extent=extent, cmap="Greys", vmin=0, vmax=254, interpolation="nearest")
    ax.set_xlabel(f"x [m] ({for_figure(grid.frame_id)})")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal")


def _pose_arrow(ax: Any, pose: tuple[float, float, float], color: str, label: str) -> None:
    ax.annotate(
        "",
        xy=(pose[0] + 0.4 * math.cos(pose[2]), pose[1] + 0.4 * math.sin(pose[2])),
        xytext=(pose[0], pose[1]),
        arrowprops={"arrowstyle": "->", "color": color, "lw": 2},
    )
    ax.plot([pose[0]], [pose[1]], "o", color=color, label=label)


def _zoom(ax: Any, outcome: PlanOutcome, margin: float = 1.5) -> None:
    pts = [outcome.plan.poses[:, :2]]
    if outcome.local is not None:
        pts.append(outcome.local.trajectory[:, 1:3])
    xy = np.vstack(pts)
    ax.set_xlim(xy[:, 0].min() - margin, xy[:, 0].max() + margin)
    ax.set_ylim(xy[:, 1].min() - margin, xy[:, 1].max() + margin)


def paths_figure(outcome: PlanOutcome, title: str = "Costmap, global plan, B-spline and executed trajectory") -> Figure:
    fig = new_figure(7.0, 6.0)
    ax = fig.add_subplot(1, 1, 1)
    _costmap_axes(ax, outcome.grid)
    plan = outcome.plan
    ax.plot(
        plan.poses[:, 0],
        plan.poses[:, 1],
        "-",
        color="tab:blue",
        lw=2.5,
        label=f"global plan ({plan.planner})",
    )
    if plan.spline is not None:
        ax.plot(
            plan.spline[:, 0],
            plan.spline[:, 1],
            "--",
            color="tab:orange",
            lw=1.2,
            label="kinematic B-spline",
            zorder=5,
        )
    if outcome.reference is not None:
        ref = outcome.reference
        ax.plot(ref.poses[:, 0], ref.poses[:, 1], "-", color="tab:purple", lw=1.2, label=f"{ref.planner} plan")
    if outcome.local is not None:
        traj = outcome.local.trajectory
        ax.plot(traj[:, 1], traj[:, 2], "-", color="tab:green", lw=1.5, label="executed trajectory")
    _pose_arrow(ax, outcome.start, "tab:red", "start")
    _pose_arrow(ax, outcome.goal, "tab:cyan", "goal")
    _zoom(ax, outcome)
    ax.legend(loc="best", fontsize=8)
    return Figure(title, figure_png(fig), "Grey levels: costmap_2d cost (black lethal); blue-grey: unknown.")


def local_figure(outcome: PlanOutcome, count: int = 4) -> Figure | None:
    local = outcome.local
    if local is None or not local.snapshots:
        return None
    picks = np.unique(np.linspace(0, len(local.snapshots) - 1, min(count, len(local.snapshots))).round().astype(int))
    fig = new_figure(4.0 * len(picks), 4.2)
    for k, index in enumerate(picks, start=1):
        snap = local.snapshots[int(index)]
        ax = fig.add_subplot(1, len(picks), k)
        _costmap_axes(ax, outcome.grid)
        finite = np.isfinite(snap.costs)
        if finite.any():
            lo, hi = float(snap.costs[finite].min()), float(snap.costs[finite].max())
            cmap = __import__("matplotlib").colormaps["viridis_r"]
            for traj, cost, ok in zip(snap.trajectories, snap.costs, snap.valid, strict=True):
                if ok:
                    ax.plot(traj[:, 0], traj[:, 1], color=cmap((cost - lo) / max(hi - lo, 1e-9)), lw=0.8)
                else:
                    ax.plot(traj[:, 0], traj[:, 1], color="tab:red", lw=0.5, alpha=0.5)
        ax.plot(outcome.plan.poses[:, 0], outcome.plan.poses[:, 1], "-", color="tab:blue", lw=1)
        best = snap.trajectories[snap.chosen]
        ax.plot(best[:, 0], best[:, 1], "-", color="black", lw=2)
        x, y, _ = snap.pose
        ax.set_xlim(x - 2.2, x + 2.2)
        ax.set_ylim(y - 2.2, y + 2.2)
        ax.set_title(f"t = {snap.time_s:.1f} s", fontsize=9)
    return Figure(
        "Local planner: sampled trajectories (figure 25)",
        figure_png(fig),
        "Pseudo-colour from the best (yellow) to the worst (purple) score; red: colliding; black: chosen; blue: plan.",
    )


def commands_figure(outcome: PlanOutcome) -> Figure | None:
    if outcome.local is None or not len(outcome.local.commands):
        return None
    cmds = outcome.local.commands
    fig = new_figure(7.0, 3.0)
    ax = fig.add_subplot(1, 1, 1)
    ax.plot(cmds[:, 0], cmds[:, 1], label="v [m/s]")
    ax.plot(cmds[:, 0], cmds[:, 2], label="w [rad/s]")
    ax.set_xlabel("t [s]")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return Figure("Velocity commands", figure_png(fig))


def replan_figure(replanning: Replanning) -> Figure:
    count = min(len(replanning.plans), 4)
    fig = new_figure(4.2 * count, 4.2)
    chosen = replanning.plans[-count:]
    by_stamp = {g.stamp_ns: g for g in replanning.grids}
    for k, (stamp, plan) in enumerate(chosen, start=1):
        ax = fig.add_subplot(1, count, k)
        _costmap_axes(ax, by_stamp.get(stamp, replanning.grids[-1]))
        if plan.spline is not None:
            ax.plot(plan.spline[:, 0], plan.spline[:, 1], "--", color="tab:orange", lw=1)
        ax.plot(plan.poses[:, 0], plan.poses[:, 1], "-", color="tab:blue", lw=2)
        ax.set_title(f"plan at {stamp / 1e9:.2f} s", fontsize=9)
    return Figure("Replanning along the run (figure 26)", figure_png(fig), "Each plan on the costmap that caused it.")


def _plan_rows(plan: GlobalPlan, outcome: PlanOutcome) -> list[list[Any]]:
    return [[k, v] for k, v in plan.summary(outcome.start, outcome.goal).items()]


def write_plan_report(
    directory: Path, outcome: PlanOutcome, header: dict[str, str], replanning: Replanning | None = None
) -> Path:
    """``DIR/plan.html``: figures and tables of one planning run."""
    from tofnav_cli.io.writer import AtomicFile

    figures = [paths_figure(outcome)]
    for extra in (local_figure(outcome), commands_figure(outcome)):
        if extra is not None:
            figures.append(extra)
    tables = [Table("Global plan", ["quantity", "value"], _plan_rows(outcome.plan, outcome))]
    if outcome.local is not None:
        tables.append(Table("Local planner", ["metric", "value"], [[k, v] for k, v in outcome.local.metrics.items()]))
    sections = [Section("Plan", "", tables, figures)]
    if outcome.reference is not None:
        ref = outcome.reference
        keys = ["length_m", "cost", "planning_ms", "start_heading_error_deg", "goal_heading_error_deg"]
        lattice = outcome.plan.summary(outcome.start, outcome.goal)
        spline = ref.summary(outcome.start, outcome.goal)
        rows = [[k, lattice[k], spline[k]] for k in keys]
        rows.append(["max curvature [1/m]", _max_curvature(outcome.plan), _max_curvature(ref)])
        sections.append(
            Section(
                "Lattice vs B-spline planner",
                "The lattice path is built from arcs no tighter than the turning radius; "
                "the B-spline plan is the grid plan with the kinematic B-spline discount.",
                [Table("Comparison", ["quantity", "lattice", ref.planner], rows)],
            )
        )
    if replanning is not None and replanning.plans:
        events = [
            [e.stamp_ns, e.reason, e.planned, e.length_m if e.length_m is not None else (e.error or "")]
            for e in replanning.events
        ]
        sections.append(
            Section(
                "Replanning",
                "",
                [Table("Plans", ["stamp_ns", "reason", "planned", "length / error"], events)],
                [replan_figure(replanning)],
            )
        )
    html = render_report("tofnav plan", header, sections)
    target = directory / "plan.html"
    with AtomicFile(target) as handle:
        handle.write(html)
    return target


def _max_curvature(plan: GlobalPlan) -> float:
    poses = plan.poses
    if len(poses) < 3:
        return 0.0
    step = np.hypot(*np.diff(poses[:, :2], axis=0).T)
    turn = np.abs(np.diff(np.unwrap(poses[:, 2])))
    ok = step > 1e-6
    return float(np.max(turn[ok] / step[ok])) if ok.any() else 0.0

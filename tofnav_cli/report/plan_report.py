"""The HTML report of ``tofnav plan``: costmap with the paths, local trajectories (figure 25), metrics."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from tofnav_cli.mapping.inflation import INSCRIBED, UNKNOWN
from tofnav_cli.planning.global_planner import GlobalPlan
from tofnav_cli.planning.grid import PlanningGrid
from tofnav_cli.planning.outcome import PlanOutcome, Replanning
from tofnav_cli.report.html import (
    UNKNOWN_COLOUR,
    Figure,
    Section,
    Table,
    colour_bar_beside,
    grid_extent,
    make_figure,
    new_figure,
    render_report,
)
from tofnav_cli.text import for_figure


def _fixed(digits: int) -> Callable[[Any], Any]:
    def show(value: Any) -> Any:
        if isinstance(value, bool) or not isinstance(value, float | int):
            return value
        return f"{round(float(value), digits) + 0.0:.{digits}f}"  # + 0.0: no "-0.0"

    return show


def _percent(value: Any) -> Any:
    return f"{100.0 * float(value):.0f} %" if isinstance(value, float | int) else value


# the plan's and the drive's quantities (their JSON keys) as a reader reads them: words, unit, rounding
QUANTITIES: dict[str, tuple[str, Callable[[Any], Any]]] = {
    "planner": ("planner", str),
    "cost": ("cost of the cell path (navfn units)", _fixed(0)),
    "smoothed_cost": ("cost of the smoothed path (navfn units)", _fixed(0)),
    "length_m": ("length [m]", _fixed(2)),
    "planning_ms": ("planning time [ms]", _fixed(1)),
    "settled_cells": ("cells settled by the search", _fixed(0)),
    "poses": ("poses", _fixed(0)),
    "start_heading_error_deg": ("heading error at the start [deg]", _fixed(1)),
    "goal_heading_error_deg": ("heading error at the goal [deg]", _fixed(1)),
    "bspline_fraction": ("share of the path on the kinematic B-spline", _percent),
    "max_curvature": ("largest curvature [1/m]", _fixed(2)),
    "reached": ("goal reached", lambda v: "yes" if v else "no"),
    "outcome": ("outcome", str),
    "time_to_goal_s": ("time to the goal [s]", _fixed(1)),
    "simulated_s": ("simulated time [s]", _fixed(1)),
    "min_clearance_m": ("smallest clearance to a lethal cell [m]", _fixed(2)),
    "mean_curvature_1pm": ("mean curvature [1/m]", _fixed(2)),
    "max_curvature_1pm": ("largest curvature [1/m]", _fixed(2)),
    "goal_distance_m": ("distance left to the goal [m]", _fixed(2)),
    "in_place_rotations": ("rotations in place", _fixed(0)),
    "collisions": ("poses in collision", _fixed(0)),
}


def quantity_rows(values: Mapping[str, Any], keys: list[str] | None = None) -> list[list[Any]]:
    """``[words with unit, rounded value]`` for each key of ``values`` (or of ``keys``, in that order)."""
    rows = []
    for key in keys if keys is not None else list(values):
        label, show = QUANTITIES.get(key, (key.replace("_", " "), lambda v: v))
        value = values.get(key)
        rows.append([label, "\u2014" if value is None else show(value)])
    return rows


def quantity_label(key: str) -> str:
    return QUANTITIES.get(key, (key.replace("_", " "), str))[0]


def quantity_value(key: str, value: Any) -> Any:
    return "\u2014" if value is None else QUANTITIES.get(key, ("", lambda v: v))[1](value)


def _costmap_axes(ax: Any, grid: PlanningGrid) -> Any:
    extent = grid_extent(grid.origin, grid.shape, grid.resolution)
    shown = np.ma.masked_equal(grid.costs.astype(np.float64), 255)
    ax.set_facecolor(UNKNOWN_COLOUR)
    image = ax.imshow(shown, origin="lower", extent=extent, cmap="Greys", vmin=0, vmax=254, interpolation="nearest")
    ax.set_xlabel(f"x [m] ({for_figure(grid.frame_id)})")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal")
    return image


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
    image = _costmap_axes(ax, outcome.grid)
    colour_bar_beside(fig, ax, image, "costmap_2d cost (0 free, 254 lethal)")
    ax.fill([], [], color=UNKNOWN_COLOUR, label="unknown")
    plan = outcome.plan
    ax.plot(
        plan.poses[:, 0],
        plan.poses[:, 1],
        "-",
        color="tab:blue",
        lw=2.5,
        label=f"global plan ({plan.planner})",
    )
    spline_lines(ax, outcome.grid, plan, lw=1.2)
    if outcome.reference is not None:
        ref = outcome.reference
        ax.plot(ref.poses[:, 0], ref.poses[:, 1], "-", color="tab:purple", lw=1.2, label=f"{ref.planner} plan")
    if outcome.local is not None:
        traj = outcome.local.trajectory
        ax.plot(traj[:, 1], traj[:, 2], "-", color="tab:green", lw=1.5, label="executed trajectory")
    _pose_arrow(ax, outcome.start, "tab:red", "start")
    _pose_arrow(ax, outcome.goal, "tab:cyan", "goal")
    _zoom(ax, outcome)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=2, fontsize=8)
    return make_figure(
        fig,
        title,
        "Grey levels: costmap_2d cost (black lethal); blue-grey: unknown. The kinematic B-spline from the start to "
        "the goal pose only discounts the cells it crosses: where it runs through an inscribed or lethal cell it is "
        "drawn red and the plan goes around.",
    )


def blocked_points(grid: PlanningGrid, points: npt.NDArray[np.float64]) -> npt.NDArray[np.bool_]:
    """Which of ``points`` (N x 2) lie in an inscribed or lethal cell of ``grid``."""
    costs = grid.cost_at(points[:, :2]).astype(np.int64)
    out: npt.NDArray[np.bool_] = (costs >= INSCRIBED) & (costs != UNKNOWN)
    return out


def spline_lines(ax: Any, grid: PlanningGrid, plan: GlobalPlan, lw: float, share: bool = True) -> None:
    """The plan's kinematic B-spline: dashed orange where free, red dotted where it runs through an
    obstacle (the planner rejects those stretches); with ``share`` its label gives the share of the plan
    that follows it."""
    if plan.spline is None:
        return
    spline = plan.spline
    blocked = blocked_points(grid, spline)
    if not share:
        free_label = "kinematic B-spline"
    elif plan.spline_fraction > 0:
        free_label = f"kinematic B-spline (the plan follows {100.0 * plan.spline_fraction:.0f} %)"
    else:
        free_label = "kinematic B-spline: rejected (the plan follows none of it)"
    ax.plot(
        *np.where(blocked[:, None], np.nan, spline).T,
        "--",
        color="tab:orange",
        lw=lw,
        label=free_label,
        zorder=5,
    )
    if blocked.any():
        # each blocked stretch with the free points next to it, so that the two lines meet
        grown = blocked | np.roll(blocked, 1) | np.roll(blocked, -1)
        ax.plot(
            *np.where(grown[:, None], spline, np.nan).T,
            ":",
            color="tab:red",
            lw=lw + 0.6,
            label="B-spline through obstacles: rejected",
            zorder=5,
        )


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
    return make_figure(
        fig,
        "Local planner: sampled trajectories (figure 25)",
        "Pseudo-colour from the best (yellow) to the worst (purple) score; red: colliding; black: chosen; blue: plan.",
    )


def commands_figure(outcome: PlanOutcome) -> Figure | None:
    if outcome.local is None or not len(outcome.local.commands):
        return None
    cmds = outcome.local.commands
    fig = new_figure(7.0, 3.0)
    ax = fig.add_subplot(1, 1, 1)
    ax.plot(cmds[:, 0], cmds[:, 1], label="linear v [m/s]")
    ax.plot(cmds[:, 0], cmds[:, 2], label="angular w [rad/s]")
    ax.set_xlabel("time since the start of the drive [s]")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return make_figure(fig, "Velocity commands")


def replan_figure(replanning: Replanning) -> Figure:
    count = min(len(replanning.plans), 4)
    fig = new_figure(4.2 * count, 3.6)
    fig.set_layout_engine("constrained")  # room for the legend below the panels
    chosen = replanning.plans[-count:]
    by_stamp = {g.stamp_ns: g for g in replanning.grids}
    first = _first_stamp(replanning)
    for k, (stamp, plan) in enumerate(chosen, start=1):
        ax = fig.add_subplot(1, count, k)
        grid = by_stamp.get(stamp, replanning.grids[-1])
        _costmap_axes(ax, grid)
        spline_lines(ax, grid, plan, lw=1.0, share=False)
        ax.plot(plan.poses[:, 0], plan.poses[:, 1], "-", color="tab:blue", lw=2, label="plan")
        ax.set_title(f"plan at {(stamp - first) / 1e9:.2f} s", fontsize=9)
    entries = {label: handle for ax in fig.axes for handle, label in zip(*ax.get_legend_handles_labels(), strict=True)}
    fig.legend(list(entries.values()), list(entries), loc="outside lower center", ncol=3, fontsize=8)
    return make_figure(
        fig,
        "Replanning along the run (figure 26)",
        "Each plan on the costmap that caused it; times since the run's first costmap.",
    )


def _first_stamp(replanning: Replanning) -> int:
    return min(g.stamp_ns for g in replanning.grids) if replanning.grids else 0


def write_plan_report(
    directory: Path, outcome: PlanOutcome, header: dict[str, str], replanning: Replanning | None = None
) -> Path:
    """``DIR/plan.html``: figures and tables of one planning run."""
    from tofnav_cli.io.writer import AtomicFile

    figures = [paths_figure(outcome)]
    for extra in (local_figure(outcome), commands_figure(outcome)):
        if extra is not None:
            figures.append(extra)
    tables = [
        Table("Global plan", ["quantity", "value"], quantity_rows(outcome.plan.summary(outcome.start, outcome.goal)))
    ]
    if outcome.local is not None:
        tables.append(Table("Local planner", ["metric", "value"], quantity_rows(outcome.local.metrics)))
    sections = [Section("Plan", "", tables, figures)]
    if outcome.reference is not None:
        ref = outcome.reference
        keys = ["length_m", "cost", "planning_ms", "start_heading_error_deg", "goal_heading_error_deg"]
        lattice = outcome.plan.summary(outcome.start, outcome.goal)
        spline = ref.summary(outcome.start, outcome.goal)
        rows = [[quantity_label(k), quantity_value(k, lattice[k]), quantity_value(k, spline[k])] for k in keys]
        curvatures = (_max_curvature(outcome.plan), _max_curvature(ref))
        rows.append([quantity_label("max_curvature"), *(quantity_value("max_curvature", c) for c in curvatures)])
        sections.append(
            Section(
                "Lattice vs B-spline planner",
                "The lattice path is built from arcs no tighter than the turning radius; "
                "the B-spline plan is the grid plan with the kinematic B-spline discount.",
                [Table("Comparison", ["quantity", "lattice", ref.planner], rows)],
            )
        )
    if replanning is not None and replanning.plans:
        first = _first_stamp(replanning)
        events = [
            [
                f"{(e.stamp_ns - first) / 1e9:.2f}",
                e.reason,
                e.planned,
                quantity_value("length_m", e.length_m) if e.length_m is not None else (e.error or ""),
            ]
            for e in replanning.events
        ]
        sections.append(
            Section(
                "Replanning",
                "",
                [
                    Table(
                        "Plans",
                        ["time since the first costmap [s]", "reason", "planned", "length [m] or error"],
                        events,
                    )
                ],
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

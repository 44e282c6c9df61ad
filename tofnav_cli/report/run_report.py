"""The HTML report of one processed run: summary, parameters, points and time per stage, costmap with
the trajectory, a few frames (amplitude beside the per-pixel classification) and the hole events."""

from __future__ import annotations

import json
from typing import TYPE_CHECKING, Any

import numpy as np

from tofnav_cli.io.labels import LABEL_NAMES, Label
from tofnav_cli.report.html import Figure, Section, Table, figure_png, grid_extent, new_figure, render_report

if TYPE_CHECKING:
    from tofnav_cli.chain.run_record import RunRecord
    from tofnav_cli.chain.run_summary import RunSummary
    from tofnav_cli.config import Config

LABEL_COLOURS = np.array(
    [[0.15, 0.15, 0.15], [0.30, 0.75, 0.30], [0.85, 0.20, 0.15], [0.85, 0.25, 0.75], [0.95, 0.65, 0.10]]
)


def _summary_table(summary: RunSummary) -> Table:
    calib = summary.calibration
    rows: list[list[Any]] = [
        ["input", summary.input],
        ["format", summary.format],
        ["output", summary.output],
        ["frames", summary.frames],
        ["frames per second (whole run)", summary.frames_per_s],
        ["mean ms per frame (stages)", summary.mean_ms_total],
        ["obstacle points (all frames)", summary.obstacle_points],
        ["frames with hole cells", summary.hole_frames],
        ["lethal cells seen (odometry frame)", summary.lethal_cells_seen],
        ["intrinsics", calib.intrinsics],
        ["camera transform", calib.camera_transform],
        ["odometry", calib.odometry],
        ["skipped stages", ", ".join(summary.skipped_stages) or "none"],
    ]
    return Table("Run", ["item", "value"], rows)


def _stage_table(summary: RunSummary) -> Table:
    rows = [[name, summary.mean_points.get(name, 0.0), summary.mean_ms.get(name, 0.0)] for name in summary.stages]
    return Table("Stages (means per frame)", ["stage", "points left", "ms"], rows)


def _parameter_table(config: Config) -> Table:
    rows: list[list[Any]] = []
    for section, values in config.to_dict().items():
        if section in ("global_planner", "local_planner"):
            continue
        for key, value in values.items():
            rows.append([section, key, json.dumps(value) if isinstance(value, list | dict) else value])
    return Table("Parameters", ["section", "parameter", "value"], rows)


def _series_figure(record: RunRecord, prefix: str, title: str, ylabel: str) -> Figure:
    fig = new_figure(7.5, 3.6)
    ax = fig.add_subplot(111)
    t = record.column("stamp_s")
    t = t - t[0] if t.size else t
    names = (["input"] if prefix == "points_" else []) + record.stage_names
    for name in names:
        values = record.column(prefix + name)
        if values.size:
            ax.plot(t, values, label=name, linewidth=1.0)
    ax.set_xlabel("time since the first frame [s]")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=3)
    return Figure(title, figure_png(fig))


def _costmap_figure(record: RunRecord) -> Figure:
    fig = new_figure(6.5, 6.0)
    ax = fig.add_subplot(111)
    grid = record.final_costmap
    if grid is not None:
        costs = grid.costs.astype(np.float64)
        shown = np.where(costs == 255, np.nan, costs)
        extent = grid_extent(grid.origin_xy, costs.shape, grid.resolution)
        ax.imshow(shown, origin="lower", extent=extent, cmap="viridis", vmin=0, vmax=254, interpolation="nearest")
    lethal = record.lethal_xy()
    if lethal.size:
        ax.scatter(lethal[:, 0], lethal[:, 1], s=2, c="red", marker="s", label="lethal cells over the run")
    traj = record.trajectory_xy()
    if traj.size:
        ax.plot(traj[:, 0], traj[:, 1], "w-", linewidth=1.5, label="robot (odometry)")
        ax.plot(traj[-1, 0], traj[-1, 1], "wo")
    ax.set_xlabel("x (odometry) [m]")
    ax.set_ylabel("y (odometry) [m]")
    ax.set_aspect("equal")
    ax.legend(fontsize=7, loc="upper right")
    return Figure(
        "Costmap",
        figure_png(fig),
        "The last costmap (colour: cost 0..254, unknown blank), every lethal cell of the run (red) and the trajectory.",
    )


def _frame_figures(record: RunRecord) -> list[Figure]:
    figures = []
    for snap in record.snapshots.values():
        fig = new_figure(8.0, 3.8)
        left, right = fig.add_subplot(121), fig.add_subplot(122)
        amp = np.where(np.isfinite(snap.amplitude), snap.amplitude, 0.0)
        left.imshow(amp, cmap="gray", vmin=0, vmax=float(np.percentile(amp, 99)) or 1.0)
        left.set_title("amplitude")
        right.imshow(LABEL_COLOURS[np.clip(snap.labels, 0, max(Label))], interpolation="nearest")
        right.set_title("classification")
        for ax in (left, right):
            ax.set_xticks([])
            ax.set_yticks([])
        handles = [
            right.scatter([], [], c=[LABEL_COLOURS[i]], marker="s", label=name) for i, name in enumerate(LABEL_NAMES)
        ]
        right.legend(handles=handles, fontsize=6, loc="lower right")
        holes = ", ".join(zone for zone, on in snap.holes.items() if on) or "none"
        figures.append(
            Figure(
                f"Frame {snap.index} ({snap.why})",
                figure_png(fig),
                f"t = {snap.stamp_ns / 1e9:.3f} s; obstacle pixels {snap.obstacles}; hole zones: {holes}.",
            )
        )
    return figures


def _hole_figure(record: RunRecord) -> Figure:
    fig = new_figure(7.5, 2.6)
    ax = fig.add_subplot(111)
    t = record.column("stamp_s")
    t = t - t[0] if t.size else t
    for i, zone in enumerate(("left", "centre", "right")):
        on = record.column(f"points_hole_{zone}") > 0
        ax.scatter(t[on], np.full(int(on.sum()), i), s=10, marker="|")
    cells = record.column("points_hole_cells") > 0
    ax.scatter(t[cells], np.full(int(cells.sum()), 3), s=10, marker="|", c="purple")
    ax.set_yticks(range(4), ["left zone", "centre zone", "right zone", "hole cells"])
    ax.set_xlabel("time since the first frame [s]")
    ax.set_ylim(-0.5, 3.5)
    ax.grid(alpha=0.3)
    return Figure(
        "Hole events",
        figure_png(fig),
        "Frames whose zones (section 3.3.1) or missing-ground cells reported a hole.",
    )


def _amplitude_line(amplitude: dict[str, Any]) -> str:
    """The amplitude filter as the run applied it: skipped and why, or its threshold and where it came from."""
    if not amplitude["applied"]:
        return f"skipped: {amplitude['reason']}"
    line = f"threshold {amplitude['threshold']:g} (mode {amplitude['mode']}; {amplitude['reason']})"
    model = amplitude.get("noise_model")
    if model is not None:
        line += (
            f"; range noise of the first {model['frames']} frames: hypot({model['scale']:g} / amplitude, "
            f"{model['floor_m']:g} m), {model['limit_m']:g} m at the threshold"
        )
    return line


def render_run_report(summary: RunSummary, record: RunRecord, provenance: dict[str, str], config: Config) -> str:
    """The whole report as one self-contained HTML string."""
    header = dict(provenance)
    if summary.amplitude_filter is not None:
        header["amplitude filter"] = _amplitude_line(summary.amplitude_filter)
    sections = [
        Section("Summary", tables=[_summary_table(summary), _stage_table(summary)]),
        Section(
            "Points and time per stage",
            figures=[
                _series_figure(record, "points_", "Points left after each stage", "points"),
                _series_figure(record, "ms_", "Time per stage", "ms"),
            ],
        ),
        Section("Costmap", figures=[_costmap_figure(record)]),
        Section("Frames", figures=_frame_figures(record)),
        Section("Holes", figures=[_hole_figure(record)]),
        Section("Parameters", tables=[_parameter_table(config)]),
    ]
    return render_report(f"tofnav process: {summary.input}", header, sections)

"""The HTML report of one processed run: summary, parameters, points and time per stage, costmap with
the trajectory, a few frames (amplitude beside the per-pixel classification) and the hole events.

Every time in the report is in seconds since the start of the recording (its first message)."""

from __future__ import annotations

import json
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from tofnav_cli.io.labels import LABEL_NAMES, Label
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

if TYPE_CHECKING:
    from tofnav_cli.chain.run_record import RunRecord
    from tofnav_cli.chain.run_summary import RunSummary
    from tofnav_cli.config import Config

LABEL_COLOURS = np.array(
    [[0.15, 0.15, 0.15], [0.30, 0.75, 0.30], [0.85, 0.20, 0.15], [0.85, 0.25, 0.75], [0.95, 0.65, 0.10]]
)
HOLE_OUTLINE = "cyan"
# a leading frame this many times slower than the run's median frame is still compiling kernels
WARM_UP_FACTOR = 5.0


def stage_words(name: str) -> str:
    """A stage name as the report's tables and legends write it."""
    return name.replace("_", " ")


def warm_up_frames(record: RunRecord) -> int:
    """How many leading frames spent time compiling (or loading) the chain's numba kernels.

    The first frame always does; later leading frames count while their stages took more than
    ``WARM_UP_FACTOR`` times the median frame of the run.
    """
    columns = [record.column(f"ms_{name}") for name in record.stage_names]
    total = np.sum(columns, axis=0) if columns else np.zeros(0)
    if total.size < 2:
        return 0
    typical = float(np.median(total[1:]))
    count = 1
    while count < total.size - 1 and total[count] > WARM_UP_FACTOR * typical:
        count += 1
    return count


def _warm_up_note(skipped: int) -> str:
    if skipped == 0:
        return "every frame is counted"
    if skipped == 1:
        return "the first frame left out: its time includes compiling the chain's kernels"
    return f"the first {skipped} frames left out: their time includes compiling the chain's kernels"


def _median_ms(record: RunRecord, name: str, skipped: int) -> float:
    values = record.column(f"ms_{name}")[skipped:]
    return float(np.median(values)) if values.size else 0.0


def _summary_table(summary: RunSummary, record: RunRecord) -> Table:
    calib = summary.calibration
    skipped = warm_up_frames(record)
    stage_ms = sum(_median_ms(record, name, skipped) for name in record.stage_names)
    rows: list[list[Any]] = [
        ["input", summary.input],
        ["format", summary.format],
        ["output", summary.output],
        ["frames", summary.frames],
        ["frames per second (whole run, compilation included)", summary.frames_per_s],
        [f"time per frame in the stages, median [ms] ({_warm_up_note(skipped)})", stage_ms],
        ["obstacle points (all frames)", summary.obstacle_points],
        ["frames with hole cells", summary.hole_frames],
        ["lethal cells over the run (odometry frame)", summary.lethal_cells_seen],
        ["of them marked by obstacles", summary.lethal_cells_seen - summary.lethal_cells_from_holes],
        ["of them marked by holes", summary.lethal_cells_from_holes],
        ["intrinsics", calib.intrinsics],
        ["camera transform", calib.camera_transform],
        ["odometry", calib.odometry],
        ["skipped stages", ", ".join(stage_words(s) for s in summary.skipped_stages) or "none"],
    ]
    return Table("Run", ["item", "value"], rows)


def _stage_table(summary: RunSummary, record: RunRecord) -> Table:
    skipped = warm_up_frames(record)
    rows = [
        [stage_words(name), summary.mean_points.get(name, 0.0), _median_ms(record, name, skipped)]
        for name in summary.stages
    ]
    return Table(
        "Stages",
        ["stage", "points left (mean per frame)", "time per frame, median [ms]"],
        rows,
    )


def _parameter_table(config: Config) -> Table:
    rows: list[list[Any]] = []
    for section, values in config.to_dict().items():
        if section in ("global_planner", "local_planner"):
            continue
        for key, value in values.items():
            rows.append([section, key, json.dumps(value) if isinstance(value, list | dict) else value])
    return Table("Parameters (as written in a --config TOML file)", ["section", "parameter", "value"], rows)


def _line_style(i: int) -> dict[str, str]:
    """The i-th stage's line: ten colours, then the same colours dashed, so that no two stages look alike."""
    return {"color": f"C{i % 10}", "linestyle": "-" if i < 10 else "--"}


def _points_figure(record: RunRecord) -> Figure:
    fig = new_figure(8.5, 3.8)
    ax = fig.add_subplot(111)
    t = record.seconds()
    for i, name in enumerate(["input", *record.stage_names]):
        values = record.column("points_" + name)
        if values.size:
            ax.plot(t, values, label=stage_words(name), linewidth=1.0, **_line_style(i))
    # symmetric log: a stage that keeps a hundred points stays apart from one that keeps none
    ax.set_yscale("symlog", linthresh=1.0)
    ax.set_ylim(bottom=0)
    ax.set_xlabel(time_axis(record))
    ax.set_ylabel("points left (log scale)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return make_figure(
        fig,
        "Points left after each stage",
        "Per frame; for classify the obstacle pixels, for voxel the voxels, for holes the hole cells, "
        "for costmap the cells that obstacles made lethal.",
    )


def _time_figure(record: RunRecord) -> Figure:
    fig = new_figure(8.5, 3.8)
    ax = fig.add_subplot(111)
    skipped = warm_up_frames(record)
    t = record.seconds()[skipped:]
    for i, name in enumerate(record.stage_names, start=1):
        values = record.column("ms_" + name)[skipped:]
        if values.size:
            ax.plot(t, np.where(values > 0, values, np.nan), label=stage_words(name), linewidth=1.0, **_line_style(i))
    ax.set_yscale("log")
    ax.set_xlabel(time_axis(record))
    ax.set_ylabel("ms per frame (log scale)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return make_figure(fig, "Time per stage", f"Per frame; {_warm_up_note(skipped)}.")


def _costmap_figure(record: RunRecord) -> Figure:
    from matplotlib.patches import Patch

    fig = new_figure(7.2, 6.0)
    ax = fig.add_subplot(111)
    ax.set_facecolor(UNKNOWN_COLOUR)
    grid = record.final_costmap
    handles: list[Any] = []
    if grid is not None:
        shown = np.ma.masked_equal(grid.costs.astype(np.float64), 255)
        extent = grid_extent(grid.origin_xy, shown.shape, grid.resolution)
        image = ax.imshow(shown, origin="lower", extent=extent, cmap="Greys", vmin=0, vmax=254, interpolation="nearest")
        colour_bar_beside(fig, ax, image, "cost of the last costmap (0 free, 254 lethal)")
        handles.append(Patch(facecolor=UNKNOWN_COLOUR, edgecolor="grey", label="unknown"))
    for holes, colour, label in ((False, "tab:red", "obstacle"), (True, "magenta", "hole")):
        cells = record.lethal_xy(holes=holes)
        if cells.size:
            handles.append(
                ax.scatter(cells[:, 0], cells[:, 1], s=2, c=colour, marker="s", label=f"lethal ({label}) over the run")
            )
    traj = record.trajectory_xy()
    if traj.size:
        (line,) = ax.plot(traj[:, 0], traj[:, 1], "-", color="tab:orange", linewidth=2.0, label="robot path (odometry)")
        handles.append(line)
        handles.append(ax.plot(traj[-1, 0], traj[-1, 1], "o", color="tab:orange", mec="black", label="last pose")[0])
    _zoom_to_seen(ax, record)
    ax.set_xlabel("x (odometry) [m]")
    ax.set_ylabel("y (odometry) [m]")
    ax.set_aspect("equal")
    if handles:
        ax.legend(handles=handles, fontsize=7, loc="upper right", framealpha=0.9)
    return make_figure(
        fig,
        "Costmap",
        "The last costmap (grey levels: cost; blue-grey: unknown), every cell that an obstacle (red) or a hole "
        "(magenta) made lethal during the run, and the robot's path.",
    )


def _zoom_to_seen(ax: Any, record: RunRecord, margin_m: float = 1.0) -> None:
    """Limits around what the run saw (known cells of the last costmap, lethal cells, the path)."""
    parts = [record.trajectory_xy(), record.lethal_xy(), record.lethal_xy(holes=True)]
    grid = record.final_costmap
    if grid is not None:
        parts.append(grid.cell_centres(grid.costs != 255))
    xy = np.vstack([p for p in parts if p.size]) if any(p.size for p in parts) else np.zeros((0, 2))
    if xy.size:
        lo, hi = xy.min(axis=0) - margin_m, xy.max(axis=0) + margin_m
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])


def seconds_of(record: RunRecord, stamp_ns: int) -> float:
    """A frame stamp in the report's convention: seconds since the record's time origin."""
    return stamp_ns / 1e9 - record.time_origin()[0]


def time_axis(record: RunRecord) -> str:
    return f"time since {record.time_origin()[1]} [s]"


def _outline(ax: Any, mask: npt.NDArray[np.bool_]) -> None:
    if mask.any() and not mask.all():
        ax.contour(mask.astype(np.float64), levels=[0.5], colors=HOLE_OUTLINE, linewidths=1.0)


def _frame_figures(record: RunRecord) -> list[Figure]:
    from matplotlib.lines import Line2D

    figures = []
    reasons: dict[int, list[str]] = {}
    for snap in record.snapshots.values():
        reasons.setdefault(snap.index, []).append(snap.why)
    shown: set[int] = set()
    for snap in sorted(record.snapshots.values(), key=lambda kept: kept.index):
        if snap.index in shown:
            continue
        shown.add(snap.index)
        fig = new_figure(9.0, 3.6)
        fig.set_layout_engine("constrained")
        left, right = fig.add_subplot(121), fig.add_subplot(122)
        amp = np.where(np.isfinite(snap.amplitude), snap.amplitude, 0.0)
        top = float(np.percentile(amp, 99)) if amp.size else 0.0
        image = left.imshow(amp, cmap="gray", vmin=0, vmax=top if top > 0 else 1.0)
        fig.colorbar(image, ax=left, fraction=0.046, pad=0.02, label="amplitude")
        left.set_title("amplitude")
        right.imshow(LABEL_COLOURS[np.clip(snap.labels, 0, max(Label))], interpolation="nearest")
        right.set_title("classification")
        for ax in (left, right):
            _outline(ax, snap.hole_pixels)
            ax.set_xticks([])
            ax.set_yticks([])
        handles = [
            right.scatter([], [], c=[LABEL_COLOURS[i]], marker="s", label=name) for i, name in enumerate(LABEL_NAMES)
        ]
        if snap.hole_pixels.any():
            handles.append(Line2D([], [], color=HOLE_OUTLINE, label="hole seen (outline)"))
        right.legend(handles=handles, fontsize=6, loc="upper left", bbox_to_anchor=(1.02, 1.0))
        zones = ", ".join(zone for zone, on in snap.holes.items() if on) or "none"
        figures.append(
            make_figure(
                fig,
                f"Frame {snap.index} ({', '.join(reasons[snap.index])})",
                f"t = {seconds_of(record, snap.stamp_ns):.2f} s; obstacle pixels {snap.obstacles}; "
                f"hole cells {snap.hole_cells}; hole zones: {zones}; pixels that saw into a hole or missed "
                f"the ground: {int(snap.hole_pixels.sum())}.",
            )
        )
    return figures


def _frames_section(record: RunRecord) -> Section:
    figures = _frame_figures(record)
    if figures:
        return Section("Frames", figures=figures)
    return Section(
        "Frames",
        "No frame is shown: the recording's frames are unorganized clouds (one row of points), "
        "which have no image to draw.",
    )


def _hole_figure(record: RunRecord) -> Figure:
    fig = new_figure(7.5, 2.6)
    ax = fig.add_subplot(111)
    t = record.seconds()
    for i, zone in enumerate(("left", "centre", "right")):
        on = record.column(f"points_hole_{zone}") > 0
        ax.scatter(t[on], np.full(int(on.sum()), i), s=10, marker="|")
    cells = record.column("points_hole_cells") > 0
    ax.scatter(t[cells], np.full(int(cells.sum()), 3), s=10, marker="|", c="purple")
    ax.set_yticks(range(4), ["left zone", "centre zone", "right zone", "hole cells"])
    ax.set_xlabel(time_axis(record))
    ax.set_ylim(-0.5, 3.5)
    ax.grid(alpha=0.3)
    return make_figure(
        fig,
        "Hole events",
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


def _time_note(record: RunRecord) -> str:
    origin = record.time_origin()[1]
    if origin == "the first frame" and record.start_ns is not None:
        return "Times are seconds since the first frame: the frames' stamps come before the recording's first message."
    return f"Times are seconds since {origin}."


def render_run_report(summary: RunSummary, record: RunRecord, provenance: dict[str, str], config: Config) -> str:
    """The whole report as one self-contained HTML string."""
    header = dict(provenance)
    if summary.amplitude_filter is not None:
        header["amplitude filter"] = _amplitude_line(summary.amplitude_filter)
    sections = [
        Section(
            "Summary",
            _time_note(record),
            tables=[_summary_table(summary, record), _stage_table(summary, record)],
        ),
        Section("Points and time per stage", figures=[_points_figure(record), _time_figure(record)]),
        Section("Costmap", figures=[_costmap_figure(record)]),
        _frames_section(record),
        Section("Holes", figures=[_hole_figure(record)]),
        Section("Parameters", tables=[_parameter_table(config)]),
    ]
    return render_report(f"tofnav process: {summary.input}", header, sections)

"""HTML reports of the three calibrations: the figures a person checks before trusting a calibration file."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from tofnav_cli.calibration.extrinsic import ExtrinsicResult
from tofnav_cli.calibration.intrinsics import IntrinsicsResult, undistorted_example
from tofnav_cli.calibration.target_free import AXES, TargetFreeResult
from tofnav_cli.core.depth_correction import DepthCorrection
from tofnav_cli.core.transforms import apply
from tofnav_cli.report.html import Figure, Section, Table, figure_png, new_figure, render_report


def _write(directory: Path, name: str, html: str) -> Path:
    from tofnav_cli.io.writer import AtomicFile

    path = Path(directory) / name
    with AtomicFile(path) as handle:
        handle.write(html)
    return path


def intrinsics_report(
    directory: Path, result: IntrinsicsResult, example: npt.NDArray[Any], header: dict[str, str]
) -> Path:
    cam = result.camera
    fig = new_figure(12.0, 4.2)
    axes = fig.subplots(1, 3)
    for view in result.views:
        if view.used and view.corners is not None and view.residuals is not None:
            axes[0].quiver(
                view.corners[:, 0],
                view.corners[:, 1],
                view.residuals[:, 0],
                -view.residuals[:, 1],
                angles="xy",
                scale_units="xy",
                scale=0.01,
                width=0.003,
            )
            axes[1].plot(view.corners[:, 0], view.corners[:, 1], ".", ms=2)
    for ax, title in zip(axes[:2], ("residuals x 100", "corners of the used views"), strict=True):
        ax.set_xlim(0, cam.width)
        ax.set_ylim(cam.height, 0)
        ax.set_aspect("equal")
        ax.set_title(title)
    axes[2].imshow(undistorted_example(example, cam), cmap="gray")
    axes[2].set_title("undistorted example")
    figure = Figure("Residuals, coverage, undistortion", figure_png(fig))
    rows = [
        [v.name, "yes" if v.used else "no", v.rms_px if v.rms_px is not None else "", v.reason] for v in result.views
    ]
    summary = Table(
        "Result",
        ["quantity", "value"],
        [
            ["fx, fy (px)", f"{cam.fx:.3f}, {cam.fy:.3f}"],
            ["cx, cy (px)", f"{cam.cx:.3f}, {cam.cy:.3f}"],
            ["distortion", ", ".join(f"{d:.6f}" for d in cam.distortion)],
            ["distortion terms", result.model],
            ["RMS reprojection (px)", f"{result.rms_px:.4f}"],
            ["coverage of the image", f"{result.coverage:.0%}"],
            ["spread of board normals (deg)", f"{result.view_normals_spread_deg:.1f}"],
        ],
    )
    sections = [
        Section("Intrinsics", tables=[summary], figures=[figure]),
        Section("Views", tables=[Table("Views", ["view", "used", "RMS (px)", "why not"], rows)]),
    ]
    return _write(directory, "intrinsics.html", render_report("Intrinsic calibration", header, sections))


def depth_report(
    directory: Path, correction: DepthCorrection, check: dict[str, Any] | None, header: dict[str, str]
) -> Path:
    fig = new_figure(8.0, 4.0)
    ax = fig.add_subplot(1, 1, 1)
    for label, stats in (("fit data", correction.fit), ("check capture", check)):
        if not stats:
            continue
        d = stats["true_distance_m"]
        ax.plot(d, 1000 * np.asarray(stats["mean_error_before_m"]), ".", label=f"{label}: before")
        ax.plot(d, 1000 * np.asarray(stats["mean_error_after_m"]), ".", label=f"{label}: after")
    ax.set_xlabel("wall distance (m)")
    ax.set_ylabel("median error over the image (mm)")
    ax.legend()
    figs = [Figure("Distance error before and after correction", figure_png(fig))]
    if correction.pixel_offset_m is not None:
        fig2 = new_figure(5.0, 4.0)
        ax2 = fig2.add_subplot(1, 1, 1)
        im = ax2.imshow(1000 * correction.pixel_offset_m, cmap="coolwarm")
        fig2.colorbar(im, ax=ax2, label="mm")
        figs.append(Figure("Per-pixel offset (fixed pattern)", figure_png(fig2)))
    rows = [
        ["fit: RMS before (mm)", 1000 * correction.fit["rms_before_m"]],
        ["fit: RMS after (mm)", 1000 * correction.fit["rms_after_m"]],
    ]
    if check:
        rows += [
            ["check: RMS before (mm)", 1000 * check["rms_before_m"]],
            ["check: RMS after (mm)", 1000 * check["rms_after_m"]],
        ]
    sections = [
        Section("Depth correction", tables=[Table("Systematic error", ["quantity", "value"], rows)], figures=figs)
    ]
    return _write(directory, "depth.html", render_report("Depth calibration", header, sections))


def _top_views(
    initial: npt.NDArray[np.float64],
    refined: npt.NDArray[np.float64],
    draw: Callable[[Any, npt.NDArray[np.float64]], None],
) -> tuple[Any, Any]:
    """Two top views of the laser frame side by side, sharing their axes: ``draw(ax, laser_from_camera)``
    through the initial transform, then through the estimated one."""
    fig = new_figure(12.0, 5.0)
    axes = fig.subplots(1, 2, sharex=True, sharey=True)
    for ax, m, title in ((axes[0], initial, "before (initial transform)"), (axes[1], refined, "after")):
        draw(ax, m)
        ax.set_title(title)
        ax.set_xlabel("x laser (m)")
        ax.set_aspect("equal")
    axes[0].set_ylabel("y laser (m)")
    return fig, axes


def extrinsic_report(directory: Path, result: ExtrinsicResult, header: dict[str, str]) -> Path:
    def draw(ax: Any, m: npt.NDArray[np.float64]) -> None:
        for obs in result.observations:
            if not obs.used:
                continue
            board = apply(m, obs.board_points)
            ax.plot(board[:, 0], board[:, 1], ",", color="0.6")
            near = np.abs(board[:, 2]) < 0.02
            ax.plot(board[near, 0], board[near, 1], ".", ms=1, color="tab:green")
            ax.plot(obs.laser_points[obs.on_board, 0], obs.laser_points[obs.on_board, 1], ".", ms=2, color="black")

    fig, _ = _top_views(result.initial, result.laser_to_camera, draw)
    note = (
        "Grey: ToF board points in the laser frame; green: those within 2 cm of the scan plane; "
        "black: laser points on the board. After calibration black lies on green."
    )
    figure = Figure("Laser points over the ToF cloud", figure_png(fig), note)
    summary = result.summary()
    rows = [
        [i, p["used"], p["laser_points"], "" if p["rms_m"] != p["rms_m"] else 1000 * p["rms_m"], p["reason"]]
        for i, p in enumerate(summary["poses"])
    ]
    table = Table(
        "Result",
        ["quantity", "value"],
        [
            ["translation (m)", ", ".join(f"{v:.4f}" for v in summary["translation"])],
            ["rpy (rad)", ", ".join(f"{v:.5f}" for v in summary["rotation_rpy"])],
            ["RMS along the laser beams (mm)", 1000 * summary["rms_m"]],
            [
                "translation std (mm)",
                ", ".join(f"{1000 * v:.2f}" for v in summary["uncertainty"]["translation_std_m"]),
            ],
            ["rotation std (deg)", ", ".join(f"{v:.3f}" for v in summary["uncertainty"]["rotation_std_deg"])],
            [
                "normal singular values",
                ", ".join(f"{v:.3f}" for v in summary["conditioning"]["normal_singular_values"]),
            ],
        ],
    )
    sections = [
        Section("Extrinsic", tables=[table], figures=[figure]),
        Section("Poses", tables=[Table("Poses", ["pose", "used", "laser points", "RMS (mm)", "why not"], rows)]),
    ]
    return _write(directory, "extrinsic.html", render_report("Laser to ToF camera calibration", header, sections))


def _gap_histogram(result: TargetFreeResult, reach_m: float = 0.1) -> Figure:
    """Distance (seen from above) from each laser return to the nearest steep ToF point, before and after."""
    from scipy.spatial import cKDTree

    fig = new_figure(7.0, 3.5)
    ax = fig.subplots()
    bins = np.linspace(0.0, 1000.0 * reach_m, 41)
    for m, label, colour in ((result.initial, "before", "tab:grey"), (result.laser_to_camera, "after", "tab:blue")):
        gaps = [
            cKDTree(apply(m, f.tof_points)[:, :2]).query(f.laser_points[:, :2], distance_upper_bound=reach_m)[0]
            for f in result.frames
            if len(f.tof_points) and len(f.laser_points)
        ]
        near = np.concatenate(gaps) if gaps else np.zeros(0)
        near = 1000.0 * near[np.isfinite(near)]
        median = f"median {np.median(near):.1f} mm" if near.size else "none"
        ax.hist(near, bins=bins, histtype="step", color=colour, label=f"{label} ({near.size} returns, {median})")
    ax.set_xlabel("laser return to the nearest steep ToF point, from above (mm)")
    ax.set_ylabel("returns")
    ax.legend()
    note = f"Laser returns within {1000 * reach_m:.0f} mm of a steep ToF point, through each transform."
    return Figure("Gap between the laser and the ToF surfaces", figure_png(fig), note)


def target_free_report(directory: Path, result: TargetFreeResult, header: dict[str, str]) -> Path:
    """Top view of the laser returns over the steep ToF surfaces, through the initial and the refined transform."""

    def draw(ax: Any, m: npt.NDArray[np.float64]) -> None:
        for frame in result.frames:
            if len(frame.tof_points):
                tof = apply(m, frame.tof_points)
                ax.plot(tof[:, 0], tof[:, 1], ",", color="tab:green")
            ax.plot(frame.laser_points[:, 0], frame.laser_points[:, 1], ".", ms=1.5, color="black")

    fig, axes = _top_views(result.initial, result.laser_to_camera, draw)
    tof_x = [apply(result.laser_to_camera, f.tof_points)[:, 0] for f in result.frames if len(f.tof_points)]
    if tof_x:
        reach = float(np.quantile(np.concatenate(tof_x), 0.99)) + 0.5
        axes[0].set_xlim(0.0, reach)
        axes[0].set_ylim(-reach, reach)
    note = (
        "Green: ToF points on steep (upright) surfaces in the laser frame, seen from above; black: laser "
        "returns. After refinement the black lines lie on the green surfaces."
    )
    figure = Figure("Laser points over the ToF cloud", figure_png(fig), note)
    figures = [figure, _gap_histogram(result)]
    figures = [figure, _gap_histogram(result)]
    summary = result.summary()
    unc = summary["uncertainty"]
    std = [
        *(f"{v:.3f} deg" for v in unc["rotation_std_deg"]),
        *(f"{1000 * v:.2f} mm" for v in unc["translation_std_m"]),
    ]
    rows = [
        [
            axis,
            ("refined" if det else "refined, kept near the initial") if refined else "held at the initial",
            s if refined and det else "",
            "yes" if det else "no",
        ]
        for axis, refined, s, det in zip(AXES, result.refined, std, result.determined, strict=True)
    ]
    table = Table(
        "Result",
        ["quantity", "value"],
        [
            ["translation (m)", ", ".join(f"{v:.4f}" for v in summary["translation"])],
            ["rpy (rad)", ", ".join(f"{v:.5f}" for v in summary["rotation_rpy"])],
            ["correspondences", summary["correspondences"]],
            ["frames with correspondences", f"{summary['frames_used']} of {summary['frames']}"],
            ["RMS point-to-plane (mm)", 1000 * summary["rms_m"]],
            [
                "change from the initial (mm, deg)",
                f"{1000 * summary['change_from_initial']['translation_m']:.1f}, "
                f"{summary['change_from_initial']['rotation_deg']:.3f}",
            ],
        ],
    )
    sections = [
        Section("Target-free extrinsic", tables=[table], figures=figures),
        Section(
            "Axes",
            tables=[Table("Axes (laser frame)", ["axis", "", "std", "determined by the data"], rows)],
        ),
    ]
    return _write(
        directory, "extrinsic.html", render_report("Laser to ToF camera, target-free refinement", header, sections)
    )

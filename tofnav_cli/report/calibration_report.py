"""HTML reports of the three calibrations: the figures a person checks before trusting a calibration file."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from tofnav_cli.calibration.depth import error_figures
from tofnav_cli.calibration.extrinsic import ExtrinsicResult
from tofnav_cli.calibration.intrinsics import IntrinsicsResult, undistorted_example
from tofnav_cli.calibration.target_free import AXES, TargetFreeResult
from tofnav_cli.core.depth_correction import DepthCorrection
from tofnav_cli.core.transforms import apply
from tofnav_cli.report.html import Figure, Section, Table, make_figure, new_figure, render_report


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
    figure = make_figure(
        fig,
        "Residuals, coverage, undistortion",
        "Left: each used corner's reprojection residual, drawn 100 times longer; middle: the corners of the "
        "used views, one colour per view; right: an image of a used view without the lens distortion.",
    )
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
    figs = [make_figure(fig, "Distance error before and after correction")]
    if correction.pixel_offset_m is not None:
        fig2 = new_figure(5.0, 4.0)
        ax2 = fig2.add_subplot(1, 1, 1)
        im = ax2.imshow(1000 * correction.pixel_offset_m, cmap="coolwarm")
        fig2.colorbar(im, ax=ax2, label="per-pixel offset (mm)")
        ax2.set_xlabel("pixel column")
        ax2.set_ylabel("pixel row")
        figs.append(make_figure(fig2, "Per-pixel offset (fixed pattern)"))
    rows = [
        [
            "fit data" if f.data == "fit" else "check capture",
            f.label,
            f"{1000 * f.before_m:.1f}",
            f"{1000 * f.after_m:.1f}",
        ]
        for f in error_figures(correction.fit, check)
    ]
    sections = [
        Section(
            "Depth correction",
            text=(
                "The image-median error per distance is the systematic error that the correction removes; "
                "the per-pixel figure keeps the noise of the frames averaged per pixel, which no correction "
                "removes. The command line gives the same figures."
            ),
            tables=[Table("Error before and after", ["data", "figure", "before (mm)", "after (mm)"], rows)],
            figures=figs,
        )
    ]
    return _write(directory, "depth.html", render_report("Depth calibration", header, sections))


def _uncertainty_rows(unc: dict[str, Any], axes: list[str] | None = None) -> list[list[Any]]:
    """Per axis: the reported std and the terms it is made of (calibration/uncertainty.py)."""
    terms = unc.get("terms")
    if not terms:
        return []
    parts = (
        ("reported", unc),
        ("independent residuals", terms["independent_residuals"]),
        ("residuals sharing a ToF surface", terms["residuals_shared_by_a_surface"]),
        (f"ToF range bias of {1000 * terms['depth_bias']['range_error_m']:.1f} mm", terms["depth_bias"]),
    )
    rows = []
    for i, axis in enumerate(AXES):
        if axes is not None and axis not in axes:
            continue
        unit, scale, key = ("deg", 1.0, "rotation_std_deg") if i < 3 else ("mm", 1000.0, "translation_std_m")
        rows.append([f"{axis} ({unit})", *(f"{scale * part[key][i % 3]:.3g}" for _, part in parts)])
    return rows


def _uncertainty_table(unc: dict[str, Any], axes: list[str] | None = None) -> list[Table]:
    rows = _uncertainty_rows(unc, axes)
    if not rows:
        return []
    terms = unc["terms"]
    columns = [
        "axis",
        f"reported std (model x {terms['inflation']:g})",
        "independent residuals",
        "residuals sharing a ToF surface",
        f"ToF range bias of {1000 * terms['depth_bias']['range_error_m']:.1f} mm",
    ]
    return [Table("Standard deviation and its terms (laser axes)", columns, rows)]


def extrinsic_report(directory: Path, result: ExtrinsicResult, header: dict[str, str]) -> Path:
    from tofnav_cli.calibration.extrinsic import range_residuals

    used = [o for o in result.observations if o.used]
    fig = new_figure(13.0, 4.6)
    top, before_ax, after_ax = fig.subplots(1, 3, gridspec_kw={"width_ratios": [1.2, 1.0, 1.0]})
    m = result.laser_to_camera
    for k, obs in enumerate(used):
        board = apply(m, obs.board_points)
        near = np.abs(board[:, 2]) < 0.02
        laser = obs.laser_points[obs.on_board]
        first = k == 0
        top.plot(board[:, 0], board[:, 1], ".", ms=1, color="0.75", label="ToF board points" if first else None)
        top.plot(
            board[near, 0],
            board[near, 1],
            "o",
            ms=4,
            color="tab:green",
            label="ToF board points within 2 cm of the scan plane" if first else None,
        )
        top.plot(
            laser[:, 0], laser[:, 1], ".", ms=1, color="black", label="laser returns on the board" if first else None
        )
    top.set_title("after: top view, laser frame")
    top.set_xlabel("x laser (m)")
    top.set_ylabel("y laser (m)")
    top.set_aspect("equal", adjustable="datalim")
    top.legend(loc="upper left", fontsize=7, markerscale=3)
    for ax, transform, title, colour in (
        (before_ax, result.initial, "before (initial transform)", "tab:red"),
        (after_ax, m, "after", "tab:blue"),
    ):
        means = []
        for k, obs in enumerate(used):
            res = 1000.0 * range_residuals(transform, obs)
            ax.plot(np.full(len(res), k), res, ".", ms=1.5, color=colour, alpha=0.4)
            means.append(float(np.mean(res)) if len(res) else np.nan)
        ax.plot(range(len(used)), means, "o-", ms=3, color="black", lw=0.8)
        ax.axhline(0.0, color="0.5", lw=0.8)
        ax.plot([], [], ".", color=colour, label="laser return")
        ax.plot([], [], "o-", ms=3, color="black", lw=0.8, label="mean of the pose")
        ax.set_title(title)
        ax.set_xlabel("board pose")
        ax.set_ylabel("range residual along the beam (mm)")
        ax.legend(loc="upper right", fontsize=7)
    fig.subplots_adjust(wspace=0.3)
    note = (
        "Left: the ToF board points through the result, seen from above; those within 2 cm of the scan "
        "plane in green, the laser's returns on the board in black, on the green band. Middle and right: "
        "the residual of every laser return along its beam (laser range minus the range to the ToF board "
        "plane), per pose, through the initial transform and through the result (each on its own scale): "
        "after calibration every pose's mean lies at zero and "
        "what is left is the laser's noise."
    )
    figure = make_figure(fig, "Laser returns against the ToF board planes", note)
    summary = result.summary()
    rows = [
        [
            i,
            "yes" if p["used"] else "no",
            p["laser_points"],
            "-" if p["rms_m"] != p["rms_m"] else f"{1000 * p['rms_m']:.1f}",
            p["reason"] or "-",
        ]
        for i, p in enumerate(summary["poses"])
    ]
    unc = summary["uncertainty"]
    table = Table(
        "Result",
        ["quantity", "value"],
        [
            ["translation (m)", ", ".join(f"{v:.4f}" for v in summary["translation"])],
            ["rpy (rad)", ", ".join(f"{v:.5f}" for v in summary["rotation_rpy"])],
            ["RMS along the laser beams (mm)", f"{1000 * summary['rms_m']:.2f}"],
            ["translation std along x, y, z (mm)", ", ".join(f"{1000 * v:.2f}" for v in unc["translation_std_m"])],
            ["rotation std about x, y, z (deg)", ", ".join(f"{v:.3f}" for v in unc["rotation_std_deg"])],
            [
                "normal singular values",
                ", ".join(f"{v:.3f}" for v in summary["conditioning"]["normal_singular_values"]),
            ],
        ],
    )
    sections = [
        Section("Extrinsic", tables=[table, *_uncertainty_table(unc)], figures=[figure]),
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
    return make_figure(fig, "Gap between the laser and the ToF surfaces", note)


def target_free_report(directory: Path, result: TargetFreeResult, header: dict[str, str]) -> Path:
    """Top view of the laser returns over the steep ToF surfaces, through the initial and the refined transform."""
    fig = new_figure(11.0, 5.4)
    axes = fig.subplots(1, 2, sharex=True, sharey=True)
    for ax, m, title in (
        (axes[0], result.initial, "before (initial transform)"),
        (axes[1], result.laser_to_camera, "after"),
    ):
        for k, frame in enumerate(result.frames):
            first = k == 0
            if len(frame.tof_points):
                tof = apply(m, frame.tof_points)
                ax.plot(tof[:, 0], tof[:, 1], ".", ms=1, color="tab:green", label="steep ToF points" if first else None)
            ax.plot(
                frame.laser_points[:, 0],
                frame.laser_points[:, 1],
                ".",
                ms=1.5,
                color="black",
                label="laser returns" if first else None,
            )
        ax.set_title(title)
        ax.set_xlabel("x laser (m)")
        ax.set_aspect("equal", adjustable="box")
        ax.legend(loc="upper left", fontsize=7, markerscale=4)
    axes[0].set_ylabel("y laser (m)")
    tof_xy = [apply(result.laser_to_camera, f.tof_points)[:, :2] for f in result.frames if len(f.tof_points)]
    if tof_xy:
        # the view is the ToF camera's: the laser's returns elsewhere have nothing to match
        # a square around them, so that both panels fill their half at one scale
        xy = np.concatenate(tof_xy)
        low, high = np.quantile(xy, 0.005, axis=0), np.quantile(xy, 0.995, axis=0)
        centre, half = (low + high) / 2.0, 0.6 * float(np.max(high - low)) + 0.1
        axes[0].set_xlim(centre[0] - half, centre[0] + half)
        axes[0].set_ylim(centre[1] - half, centre[1] + half)
    note = (
        "Green: ToF points on steep (upright) surfaces in the laser frame, seen from above; black: laser "
        "returns, shown where the ToF camera sees. After refinement the black lines lie on the green surfaces; "
        "the histogram beside shows the millimetres this scale cannot."
    )
    figure = make_figure(fig, "Laser points over the ToF cloud", note)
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
            s if refined and det else "-",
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
            ["RMS point-to-plane (mm)", f"{1000 * summary['rms_m']:.2f}"],
            [
                "change from the initial (mm, deg)",
                f"{1000 * summary['change_from_initial']['translation_m']:.1f}, "
                f"{summary['change_from_initial']['rotation_deg']:.3f}",
            ],
        ],
    )
    determined = [a for a, d in zip(AXES, result.determined, strict=True) if d]
    sections = [
        Section("Target-free extrinsic", tables=[table], figures=figures),
        Section(
            "Axes",
            tables=[
                Table("Axes (laser frame)", ["axis", "treatment", "reported std", "determined by the data"], rows),
                *_uncertainty_table(unc, determined),
            ],
        ),
    ]
    return _write(
        directory, "extrinsic.html", render_report("Laser to ToF camera, target-free refinement", header, sections)
    )

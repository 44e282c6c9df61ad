"""The CSV tables of a run: the per-run summary rows (``--csv`` gives ``NAME.summary.csv``, a batch ``summary.csv``)."""

from __future__ import annotations

import csv
from collections.abc import Iterable, Mapping, Sequence
from typing import TextIO

SUMMARY_COLUMNS = (
    "input",
    "output",
    "format",
    "frames",
    "seconds",
    "frames_per_s",
    "obstacle_points",
    "hole_frames",
    "lethal_cells_seen",
    "lethal_cells_from_holes",
    "mean_ms_total",
    "intrinsics",
    "camera_transform",
    "skipped_stages",
    "error",
)


def write_summary_csv(handle: TextIO, rows: Iterable[Sequence[str]]) -> None:
    """The header, then one row per run (each in the order of SUMMARY_COLUMNS)."""
    table = csv.writer(handle)
    table.writerow(SUMMARY_COLUMNS)
    table.writerows(rows)


def summary_row(summary: Mapping[str, object]) -> list[str]:
    """A run's JSON object (a summary, or a failure with its ``error``) as a row of SUMMARY_COLUMNS."""
    calibration = summary.get("calibration")
    sources = calibration if isinstance(calibration, Mapping) else {}
    skipped = summary.get("skipped_stages")
    values = {
        **summary,
        "intrinsics": sources.get("intrinsics"),
        "camera_transform": sources.get("camera_transform"),
        "skipped_stages": " ".join(str(s) for s in skipped) if isinstance(skipped, list) else "",
    }
    if isinstance(values.get("mean_ms_total"), float):
        values["mean_ms_total"] = f"{values['mean_ms_total']:.3f}"
    return ["" if values.get(c) is None else str(values[c]) for c in SUMMARY_COLUMNS]


# ``tofnav evaluate -o FILE.csv``: one row per scored run, and a ``total`` row for a batch
EVALUATION_COLUMNS = (
    "run",
    "input",
    "truth",
    "matched_by",
    "obstacle_precision",
    "obstacle_recall",
    "obstacle_f1",
    "obstacle_detected",
    "obstacle_true",
    "obstacle_found",
    "obstacle_well_seen_precision",
    "obstacle_well_seen_recall",
    "obstacle_well_seen_f1",
    "obstacle_well_seen_detected",
    "obstacle_well_seen_true",
    "obstacle_well_seen_found",
    "hole_cell_precision",
    "hole_cell_recall",
    "hole_cell_f1",
    "hole_cell_detected",
    "hole_cell_true",
    "holes_detected",
    "holes_in_view",
    "false_hole_frames",
    "frames_without_hole",
    "passed",
    "error",
)


def write_evaluation_csv(handle: TextIO, rows: Iterable[dict[str, object]]) -> None:
    """The header, then each row's values in the order of EVALUATION_COLUMNS (missing ones empty)."""
    table = csv.writer(handle)
    table.writerow(EVALUATION_COLUMNS)
    for row in rows:
        table.writerow(["" if row.get(c) is None else _cell(row[c]) for c in EVALUATION_COLUMNS])


def _cell(value: object) -> str:
    return f"{value:.4f}" if isinstance(value, float) else str(value)

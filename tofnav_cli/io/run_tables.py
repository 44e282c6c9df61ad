"""The CSV tables of a run: the per-run summary rows (``--csv`` gives ``NAME.summary.csv``, a batch ``summary.csv``)."""

from __future__ import annotations

import csv
from typing import Any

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
    "mean_ms_total",
    "intrinsics",
    "camera_transform",
    "skipped_stages",
    "error",
)


def write_summary_csv(handle: Any, summaries: list[dict[str, Any]]) -> None:
    """One row per run."""
    rows = csv.writer(handle)
    rows.writerow(SUMMARY_COLUMNS)
    for s in summaries:
        calib = s.get("calibration", {})
        values = {
            **s,
            "intrinsics": calib.get("intrinsics", ""),
            "camera_transform": calib.get("camera_transform", ""),
        }
        values["skipped_stages"] = " ".join(s.get("skipped_stages", []))
        if isinstance(values.get("mean_ms_total"), float):
            values["mean_ms_total"] = f"{values['mean_ms_total']:.3f}"
        rows.writerow([values.get(c, "") for c in SUMMARY_COLUMNS])

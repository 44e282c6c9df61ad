"""The CSV tables of a run: the per-run summary rows (``--csv`` gives ``NAME.summary.csv``, a batch ``summary.csv``)."""

from __future__ import annotations

import csv
from collections.abc import Iterable, Sequence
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

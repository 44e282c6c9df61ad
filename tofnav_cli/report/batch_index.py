"""``DIR/index.html`` of a batch: one row per run, linking the run's report."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from tofnav_cli import __version__
from tofnav_cli.report.html import Link, Section, Table, render_report

COLUMNS = [
    "input",
    "output",
    "frames",
    "frames per second",
    "obstacle points",
    "frames with holes",
    "lethal cells",
    "of them from holes",
    "error",
]


def render_batch_index(summaries: list[dict[str, Any]], directory: Path, skipped: list[str]) -> str:
    """The page; report links are relative to ``directory``, where the page is written."""
    rows = []
    for s in summaries:
        report = s.get("report")
        name = Path(s["input"]).name
        cell: Any = Link(name, os.path.relpath(report, directory)) if report else name
        rows.append(
            [
                cell,
                s.get("output", ""),
                s.get("frames", ""),
                s.get("frames_per_s", ""),
                s.get("obstacle_points", ""),
                s.get("hole_frames", ""),
                s.get("lethal_cells_seen", ""),
                s.get("lethal_cells_from_holes", ""),
                s.get("error", ""),
            ]
        )
    failed = sum(1 for s in summaries if s.get("error"))
    text = f"{len(summaries)} runs, {failed} failed, {len(skipped)} skipped (up to date)."
    sections = [Section("Runs", text=text, tables=[Table("Runs", COLUMNS, rows)])]
    if skipped:
        sections.append(Section("Skipped", tables=[Table("Up to date", ["input"], [[p] for p in skipped])]))
    return render_report("tofnav process: batch", {"tofnav version": __version__}, sections)

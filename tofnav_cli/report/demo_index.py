"""The demo's overview page (``index.html``): its files, the scores against the ground truth (obstacles
and holes), the costmap with the plan, and a few frames of the synthetic recording."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from tofnav_cli.report.html import Figure, Link, Section, Table, render_report
from tofnav_cli.report.plan_report import quantity_rows

# the cell scores of ``tofnav evaluate``: (JSON key, what a reader calls it)
CELL_SCORES = (("obstacle_cells", "obstacle cells of the costmaps"), ("hole_cells", "hole cells"))
SCORE_COLUMNS = ["what is scored", "detected", "true", "true ones found", "precision", "recall", "F1"]
HOLE_COUNTS = (
    ("total", "holes in the scene"),
    ("in_view", "holes the camera saw"),
    ("detected", "holes detected"),
)
PLAN_KEYS = ["planner", "length_m", "planning_ms", "start_heading_error_deg", "goal_heading_error_deg"]


def _cell_row(label: str, score: Mapping[str, Any]) -> list[Any]:
    truth = score.get("truth")
    if truth == 0:
        # precision and recall of nothing to find say nothing
        return [label, score.get("detected"), 0, "\u2014", "\u2014", "nothing to find", "\u2014"]
    return [
        label,
        score.get("detected"),
        truth,
        score.get("found_truth"),
        score.get("precision"),
        score.get("recall"),
        score.get("f1"),
    ]


def score_tables(scores: Mapping[str, Any]) -> list[Table]:
    """The evaluation as a reader reads it: the cell and pixel scores, then the holes and hole frames."""
    rows = [_cell_row(label, scores[key]) for key, label in CELL_SCORES if isinstance(scores.get(key), Mapping)]
    pixels = scores.get("pixel_obstacle")
    if isinstance(pixels, Mapping):
        rows.append(
            [
                "obstacle pixels",
                "\u2014",
                "\u2014",
                "\u2014",
                pixels.get("precision"),
                pixels.get("recall"),
                pixels.get("f1"),
            ]
        )
    tables = [Table("Scores", SCORE_COLUMNS, rows)]
    holes = scores.get("holes")
    hole_rows: list[list[Any]] = []
    if isinstance(holes, Mapping):
        hole_rows += [[label, holes.get(key)] for key, label in HOLE_COUNTS]
    if "frames_without_hole" in scores:
        hole_rows.append(["frames without a true hole in view", scores["frames_without_hole"]])
    if "false_hole_frames" in scores:
        hole_rows.append(["of them, frames where a hole was reported", scores["false_hole_frames"]])
    if hole_rows:
        tables.append(Table("Holes", ["what", "count"], hole_rows))
    return tables


def render_demo_index(
    root: Path,
    files: list[tuple[str, Path]],
    frames: int,
    scores: Mapping[str, Any],
    plan: Mapping[str, Any],
    plan_figure: Figure,
    recording_figures: list[Figure],
) -> str:
    """The page; ``files`` are (what, path) of the demo's outputs, linked relative to ``root``."""

    def rel(target: Path) -> Link:
        relative = str(target.resolve().relative_to(root.resolve()))
        return Link(relative, relative)

    sections = [
        Section(
            "Outputs",
            "Files of this demo, relative to this page.",
            [Table("Files", ["what", "path"], [[w, rel(p)] for w, p in files])],
        ),
        Section(
            "Against the ground truth",
            "Cells within one cell of a true one count as found (tofnav evaluate; docs/chain.md).",
            score_tables(scores),
        ),
        Section(
            "Costmap and plan",
            "A costmap of the run, the global plan across it and the simulated drive along it.",
            [Table("Plan", ["quantity", "value"], quantity_rows(plan, [k for k in PLAN_KEYS if k in plan]))],
            [plan_figure],
        ),
        Section(
            "The synthetic recording", "Amplitude, depth and true labels of a few frames.", figures=recording_figures
        ),
    ]
    return render_report("tofnav demo: the synthetic courtyard", {"frames": str(frames)}, sections)

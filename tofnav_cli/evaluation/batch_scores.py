"""A batch output directory against a folder of truths: one row per run and a pooled total.

Each ``DIR/*.mcap`` run is paired with the truth of its recording (:func:`matching.match_truth`: the
input digest of its metadata record, else the recording's name) and scored by
:func:`run_file.evaluate_run`. The total pools the runs' cell counts, so a run weighs by its cells.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tofnav_cli.errors import InputError
from tofnav_cli.evaluation.matching import RunIdentity, find_truths, match_truth, run_identity
from tofnav_cli.evaluation.run_file import evaluate_run
from tofnav_cli.evaluation.score import CellScore, cell_score, pooled

TOTAL = "total"


@dataclass
class ScoredRun:
    """One run of the batch: its scores, or why it has none."""

    run: RunIdentity
    truth: Path | None
    matched_by: str
    result: dict[str, Any] | None
    error: str | None = None

    @property
    def obstacle(self) -> CellScore:
        return cell_score(self.result["obstacle_cells"]) if self.result is not None else CellScore.of_counts(0, 0, 0, 0)

    @property
    def obstacle_well_seen(self) -> CellScore | None:
        """The well-seen obstacle cells' score; None when the run has none (no amplitude to judge by)."""
        entry = None if self.result is None else self.result.get("obstacle_cells_well_seen")
        return None if entry is None else cell_score(entry)

    @property
    def hole_cells(self) -> CellScore:
        return cell_score(self.result["hole_cells"]) if self.result is not None else CellScore.of_counts(0, 0, 0, 0)


def evaluate_batch(run_dir: Path, truth_dir: Path, *, tolerance_cells: int = 1, force: bool = False) -> list[ScoredRun]:
    """Every run of ``run_dir`` scored against its truth in ``truth_dir``, in name order."""
    if not run_dir.is_dir():
        raise InputError(f"{run_dir}: not a directory (expected a batch output DIR/ of tofnav process)")
    runs = sorted(run_dir.glob("*.mcap"))
    if not runs:
        raise InputError(f"{run_dir}: holds no run (no *.mcap written by tofnav process)")
    truths = find_truths(truth_dir)
    scored = []
    for path in runs:
        run = run_identity(path)
        if run.digest is None:
            why = f"{path}: no tofnav metadata record (not a run of tofnav process)"
            scored.append(ScoredRun(run, None, "", None, why))
            continue
        truth, how = match_truth(run, truths)
        if truth is None:
            scored.append(ScoredRun(run, None, "", None, f"{path}: no truth in {truth_dir} for its input {run.input}"))
            continue
        result = evaluate_run(path, truth.path, tolerance_cells=tolerance_cells, force=force)
        scored.append(ScoredRun(run, truth.path, how, result))
    if all(s.result is None for s in scored):
        raise InputError(f"{run_dir}: no run matches a truth in {truth_dir} (by input digest or recording name)")
    return scored


def score_row(scored: ScoredRun, min_f1: float | None) -> dict[str, Any]:
    """The run's row of the table and of ``-o FILE.csv`` (EVALUATION_COLUMNS)."""
    row: dict[str, Any] = {
        "run": str(scored.run.path),
        "input": scored.run.input,
        "truth": None if scored.truth is None else str(scored.truth),
        "matched_by": scored.matched_by or None,
        "error": scored.error,
    }
    if scored.result is None:
        return row
    row.update(_counts([scored], min_f1))
    return row


def total_row(scored: list[ScoredRun], min_f1: float | None) -> dict[str, Any]:
    """The pooled counts of every scored run (the well-seen ones over the runs that have them)."""
    done = [s for s in scored if s.result is not None]
    return {"run": TOTAL, "input": f"{len(done)} of {len(scored)} runs scored", **_counts(done, min_f1)}


def _counts(runs: list[ScoredRun], min_f1: float | None) -> dict[str, Any]:
    results = [s.result for s in runs if s.result is not None]
    row: dict[str, Any] = {}
    well_seen = [w for w in (s.obstacle_well_seen for s in runs) if w is not None]
    for prefix, score in (
        ("obstacle", pooled([s.obstacle for s in runs])),
        ("obstacle_well_seen", pooled(well_seen) if well_seen else None),
        ("hole_cell", pooled([s.hole_cells for s in runs])),
    ):
        if score is None:  # no run could say which cells were well seen: the columns stay empty
            continue
        # with nothing to find, precision and recall would read as a perfect score: left empty
        shown = not score.nothing_to_find
        row.update(
            {
                f"{prefix}_precision": score.precision if shown else None,
                f"{prefix}_recall": score.recall if shown else None,
                f"{prefix}_f1": score.f1 if shown else None,
                f"{prefix}_detected": score.detected,
                f"{prefix}_true": score.truth,
                f"{prefix}_found": score.found_truth,
            }
        )
    for key, field in (("holes_detected", "detected"), ("holes_in_view", "in_view")):
        row[key] = sum(int(r["holes"][field]) for r in results)
    for key in ("false_hole_frames", "frames_without_hole"):
        row[key] = sum(int(r[key]) for r in results)
    row["passed"] = None if min_f1 is None else not below(runs, min_f1)
    return row


def below(scored: list[ScoredRun], min_f1: float) -> list[tuple[Path, float]]:
    """The scored runs whose obstacle-cell F1 is below the gate, with their F1."""
    return [(s.run.path, s.obstacle.f1) for s in scored if s.result is not None and s.obstacle.f1 < min_f1]

"""``tofnav evaluate RUN --truth DIR`` and ``tofnav evaluate DIR/ --truth-dir TRUTHS/``: detection quality.

Obstacle and hole cells are scored on the truth grid (0.05 m, odometry frame) within the cells the
camera saw; a detection within one cell (Chebyshev) of a true cell is correct, and a true cell with a
detection within one cell is found. A batch directory gives one row per run and a pooled total, each
run paired with its truth by its input's digest or its recording's name. Exit 1 when ``--min-f1`` is
given and an obstacle-cell F1 is below; exit 2 for a truth of another recording unless ``--force``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from tofnav_cli.cli.common import echo, guarded, load_config_option, output_option, print_json
from tofnav_cli.cli.flag_groups import Shared, with_shared

RunFile = Annotated[
    Path, typer.Argument(metavar="PATH", help="An MCAP written by tofnav process, or a batch output DIR/.")
]
Truth = Annotated[
    Path | None, typer.Option("--truth", metavar="DIR", help="The ground-truth directory (OUT.truth/) of one run.")
]
TruthDir = Annotated[
    Path | None,
    typer.Option("--truth-dir", metavar="DIR", help="A folder of truth directories, matched to the runs of DIR/."),
]
MinF1 = Annotated[
    float | None,
    typer.Option("--min-f1", metavar="F1", min=0.0, max=1.0, help="Exit 1 when a run's obstacle-cell F1 is below."),
]
ToleranceCells = Annotated[int, typer.Option("--tolerance-cells", metavar="N", min=0, help="Match tolerance in cells.")]
TableOutput = Annotated[Path | None, output_option("FILE.csv: one row per run (and the total).", "FILE")]
ForceScore = Annotated[
    bool, typer.Option("--force", help="Score against the truth of another recording; replace -o in any case.")
]


def register(app: typer.Typer) -> None:
    @app.command("evaluate")
    @guarded
    @with_shared("json", "config")
    def evaluate(
        run: RunFile,
        *,
        shared: Shared,
        truth: Truth = None,
        truth_dir: TruthDir = None,
        min_f1: MinF1 = None,
        tolerance: ToleranceCells = 1,
        output: TableOutput = None,
        force: ForceScore = False,
    ) -> None:
        """Precision, recall and F1 of obstacle and hole cells; holes found; false-hole frames."""
        from tofnav_cli.errors import InputError
        from tofnav_cli.io.output_guard import check_outputs
        from tofnav_cli.io.output_guard import output as planned

        load_config_option(shared.config)
        if (truth is None) == (truth_dir is None):
            raise InputError("evaluate: give --truth DIR (one run) or --truth-dir TRUTHS/ (a batch), not both")
        if truth is not None and run.is_dir():
            raise InputError(f"{run}: a directory; score a batch with --truth-dir TRUTHS/")
        if output is not None:
            if output.suffix.lower() != ".csv":
                raise InputError(f"-o {output}: expected FILE.csv")
            # the runs of a batch, not its directory, are the inputs: the table may go into DIR/
            runs = sorted(run.glob("*.mcap")) if run.is_dir() else [run]
            check_outputs([planned(output, "-o")], [*runs, *(p for p in (truth, truth_dir) if p is not None)], force)
        if truth is not None:
            _one_run(run, truth, min_f1, tolerance, output, shared.json_out, force)
        else:
            assert truth_dir is not None
            _batch(run, truth_dir, min_f1, tolerance, output, shared.json_out, force)


def _one_run(
    run: Path, truth: Path, min_f1: float | None, tolerance: int, output: Path | None, json_out: bool, force: bool
) -> None:
    from tofnav_cli.errors import WorkFailed
    from tofnav_cli.evaluation.batch_scores import ScoredRun, score_row
    from tofnav_cli.evaluation.matching import run_identity
    from tofnav_cli.evaluation.run_file import evaluate_run

    result = evaluate_run(run, truth, tolerance_cells=tolerance, force=force)
    f1 = float(result["obstacle_cells"]["f1"])
    result["min_f1"] = min_f1
    result["passed"] = min_f1 is None or f1 >= min_f1
    if output is not None:
        _write_csv(output, [score_row(ScoredRun(run_identity(run), truth, "--truth", result), min_f1)])
    if json_out:
        print_json(result)
    else:
        _print_table(result)
    if not result["passed"]:
        raise WorkFailed(f"{run}: obstacle-cell F1 {f1:.3f} is below --min-f1 {min_f1}")


def _batch(
    run_dir: Path,
    truth_dir: Path,
    min_f1: float | None,
    tolerance: int,
    output: Path | None,
    json_out: bool,
    force: bool,
) -> None:
    from tofnav_cli.cli.common import print_warning
    from tofnav_cli.errors import WorkFailed
    from tofnav_cli.evaluation.batch_scores import below, evaluate_batch, score_row, total_row

    scored = evaluate_batch(run_dir, truth_dir, tolerance_cells=tolerance, force=force)
    rows = [score_row(s, min_f1) for s in scored]
    total = total_row(scored, min_f1)
    if output is not None:
        _write_csv(output, [*rows, total])
    if json_out:
        runs = [{**row, "scores": s.result} for row, s in zip(rows, scored, strict=True)]
        print_json({"runs": runs, "total": total, "min_f1": min_f1, "truth_dir": str(truth_dir)})
    else:
        _print_batch_table(run_dir, rows, total)
    for row in rows:
        if row["error"]:
            print_warning(f"{row['error']}; not scored")
    failing = below(scored, min_f1) if min_f1 is not None else []
    if failing:
        named = ", ".join(f"{path} ({f1:.3f})" for path, f1 in failing)
        raise WorkFailed(
            f"{len(failing)} of {len(scored)} runs have an obstacle-cell F1 below --min-f1 {min_f1}: {named}"
        )


def _write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    from tofnav_cli.io.run_tables import write_evaluation_csv
    from tofnav_cli.io.writer import AtomicFile

    with AtomicFile(path) as handle:
        write_evaluation_csv(handle, rows)
    echo(f"{path}: {len(rows)} rows", err=True)


def _prf(score: dict[str, Any]) -> tuple[str, str, str]:
    if score.get("nothing_to_find"):
        return ("-", "-", "-")
    return (f"{score['precision']:.3f}", f"{score['recall']:.3f}", f"{score['f1']:.3f}")


def _nothing_to_find(name: str, score: dict[str, Any], what: str) -> str | None:
    """The line for a measure whose truth holds nothing: its precision and recall would read as perfect."""
    if not score.get("nothing_to_find"):
        return None
    detected = int(score["detected"])
    return f"{name}: no {what} to find" + (f" ({detected} detected, all false)" if detected else "")


def _print_table(result: dict[str, Any]) -> None:
    from rich.console import Console
    from rich.table import Table

    from tofnav_cli.text import for_rich

    table = Table(title=for_rich(f"{result['run']} against {result['truth']}"))
    for column in ("measure", "precision", "recall", "F1", "detected", "true", "true found"):
        table.add_column(column, justify="right" if column != "measure" else "left")
    notes = []
    for key, name, what in (
        ("obstacle_cells", "obstacle cells", "obstacles"),
        ("hole_cells", "hole cells", "holes"),
        ("pixel_obstacle", "obstacle pixels", "obstacles"),
    ):
        if key not in result:
            continue
        s = result[key]
        found = str(s["found_truth"]) if "found_truth" in s else ""
        table.add_row(name, *_prf(s), str(s["detected"]), str(s["truth"]), found)
        notes.append(_nothing_to_find(name, s, what))
    well = result.get("obstacle_cells_well_seen")
    if well is not None:
        table.add_row(
            "well-seen obstacles",
            *_prf(well),
            str(well["detected"]),
            str(well["truth"]),
            str(well["found_truth"]),
        )
    console = Console(emoji=False)
    console.print(table)
    for note in notes:
        if note is not None:
            console.print(note)
    if "obstacle_well_seen" in result:
        console.print(for_rich(_well_seen_line(result["obstacle_well_seen"])))
    if "seen_by" in result:
        console.print(for_rich(f"seen cells from {result['seen_by']}"))
    holes = result["holes"]
    console.print(
        f"holes detected: {holes['detected']} of {holes['in_view']} in view; "
        f"false-hole frames: {result['false_hole_frames']} of {result['frames_without_hole']} "
        f"({100 * result['false_hole_rate']:.1f}%); tolerance {result['tolerance_m']:.2f} m"
    )


def _well_seen_line(info: dict[str, Any]) -> str:
    """What the well-seen row asks for, or why it is missing."""
    if "reason" in info:
        return f"well-seen obstacles: not scored ({info['reason']})"
    threshold = info["amplitude_threshold"]
    kept = "any amplitude" if threshold is None else f"amplitude >= {threshold:g}"
    return (
        f"well-seen obstacles: true obstacle cells seen by >= {info['min_returns']} returns of {kept} "
        f"({info['threshold_from']})"
    )


def _print_batch_table(run_dir: Path, rows: list[dict[str, Any]], total: dict[str, Any]) -> None:
    from rich.console import Console
    from rich.table import Table

    from tofnav_cli.text import for_rich

    title = f"{run_dir}: {total['input']}; P, R, F1, detected, true: obstacle cells; holes found, false-hole frames"
    table = Table(title=for_rich(title))
    for column in ("run", "truth by", "P", "R", "F1", "detected", "true", "holes", "false holes"):
        table.add_column(column, justify="left" if column in ("run", "truth by") else "right")
    notes = []
    for row in [*rows, total]:
        name = Path(row["run"]).name if row["run"] != "total" else "total"
        if row.get("error"):
            table.add_row(for_rich(name), "no truth", *[""] * 7)
            continue
        if row["obstacle_true"] == 0:
            detected = int(row["obstacle_detected"])
            notes.append(f"{name}: no obstacles to find" + (f" ({detected} detected, all false)" if detected else ""))
        table.add_row(
            for_rich(name),
            for_rich(row.get("matched_by") or ""),
            *(
                "-" if row[f"obstacle_{k}"] is None else f"{row[f'obstacle_{k}']:.3f}"
                for k in ("precision", "recall", "f1")
            ),
            str(row["obstacle_detected"]),
            str(row["obstacle_true"]),
            f"{row['holes_detected']} of {row['holes_in_view']}",
            f"{row['false_hole_frames']} of {row['frames_without_hole']}",
        )
    console = Console(emoji=False)
    console.print(table)
    if total.get("obstacle_well_seen_true"):
        console.print(
            f"well-seen obstacle cells, all runs: R {total['obstacle_well_seen_recall']:.3f}, "
            f"F1 {total['obstacle_well_seen_f1']:.3f} over {total['obstacle_well_seen_true']} true cells seen by "
            "enough returns that the amplitude filter kept (each run's in --json and -o FILE.csv)"
        )
    for note in notes:
        console.print(for_rich(note))

"""``tofnav evaluate RUN --truth DIR``: detection quality of a processed run against ground truth.

Obstacle and hole cells are scored on the truth grid (0.05 m, odometry frame) within the cells the
camera saw; a detection within one cell (Chebyshev) of a true cell is correct, and a true cell with a
detection within one cell is found. Exit 1 when ``--min-f1`` is given and the obstacle-cell F1 is below.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from tofnav_cli.cli.common import guarded, load_config_option, print_json
from tofnav_cli.cli.flag_groups import Shared, with_shared

RunFile = Annotated[Path, typer.Argument(metavar="FILE", help="An MCAP written by tofnav process.")]
Truth = Annotated[Path, typer.Option("--truth", metavar="DIR", help="The ground-truth directory (OUT.truth/).")]
MinF1 = Annotated[
    float | None,
    typer.Option("--min-f1", metavar="F1", min=0.0, max=1.0, help="Exit 1 below this obstacle-cell F1."),
]
ToleranceCells = Annotated[int, typer.Option("--tolerance-cells", metavar="N", min=0, help="Match tolerance in cells.")]


def register(app: typer.Typer) -> None:
    @app.command("evaluate")
    @guarded
    @with_shared("json", "config")
    def evaluate(
        run: RunFile,
        *,
        shared: Shared,
        truth: Truth,
        min_f1: MinF1 = None,
        tolerance: ToleranceCells = 1,
    ) -> None:
        """Precision, recall and F1 of obstacle and hole cells; holes found; false-hole frames."""
        from tofnav_cli.errors import WorkFailed
        from tofnav_cli.evaluation.run_file import evaluate_run

        load_config_option(shared.config)
        result = evaluate_run(run, truth, tolerance_cells=tolerance)
        f1 = float(result["obstacle_cells"]["f1"])
        result["min_f1"] = min_f1
        result["passed"] = min_f1 is None or f1 >= min_f1
        if shared.json_out:
            print_json(result)
        else:
            _print_table(result)
        if not result["passed"]:
            raise WorkFailed(f"{run}: obstacle-cell F1 {f1:.3f} is below --min-f1 {min_f1}")


def _print_table(result: dict[str, Any]) -> None:
    from rich.console import Console
    from rich.table import Table

    from tofnav_cli.text import for_rich

    table = Table(title=for_rich(f"{result['run']} against {result['truth']}"))
    for column in ("measure", "precision", "recall", "F1", "detected", "true"):
        table.add_column(column, justify="right" if column != "measure" else "left")
    for key, name in (("obstacle_cells", "obstacle cells"), ("hole_cells", "hole cells")):
        s = result[key]
        table.add_row(
            name,
            f"{s['precision']:.3f}",
            f"{s['recall']:.3f}",
            f"{s['f1']:.3f}",
            str(s["detected"]),
            str(s["truth"]),
        )
    if "pixel_obstacle" in result:
        p = result["pixel_obstacle"]
        table.add_row("obstacle pixels", f"{p['precision']:.3f}", f"{p['recall']:.3f}", f"{p['f1']:.3f}", "", "")
    console = Console(emoji=False)
    console.print(table)
    holes = result["holes"]
    console.print(
        f"holes detected: {holes['detected']} of {holes['in_view']} in view; "
        f"false-hole frames: {result['false_hole_frames']} of {result['frames_without_hole']} "
        f"({100 * result['false_hole_rate']:.1f}%); tolerance {result['tolerance_m']:.2f} m"
    )

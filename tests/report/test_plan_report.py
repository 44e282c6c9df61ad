"""The plan report where the kinematic B-spline runs through a block, rendered in Chromium."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from typer.testing import CliRunner

from tests.planning.conftest import courtyard_costs
from tests.planning.test_maps import write_run
from tests.report.readers import check_page, figure, legend, table_cells
from tofnav_cli.app.plan import plan_on_grid
from tofnav_cli.cli.app import app
from tofnav_cli.config import Config
from tofnav_cli.mapping.inflation import LETHAL
from tofnav_cli.planning.grid import PlanningGrid
from tofnav_cli.planning.outcome import PlanOptions
from tofnav_cli.report.plan_report import write_plan_report

# straight across the courtyard's middle block (x 2.5..3.5 m, y 0.5..3.5 m)
START, GOAL = (0.5, 2.0, 0.0), (5.5, 2.0, 0.0)


def test_the_plan_report_as_a_reader_sees_it(tmp_path: Path) -> None:
    grid = PlanningGrid(courtyard_costs(), 0.05, (-1.0, -2.0), "map")
    outcome = plan_on_grid(grid, START, GOAL, Config(), PlanOptions(), inflated=False)
    page = write_plan_report(tmp_path / "report", outcome, {"input": "courtyard.yaml"})
    rendered = check_page(page, tmp_path / "browser")
    paths = legend(figure(rendered, "Costmap, global plan, B-spline"))
    assert "B-spline through obstacles: rejected" in paths
    assert any(entry.startswith("kinematic B-spline") for entry in paths)
    assert {"start", "goal", "executed trajectory"} <= set(paths)
    cells = dict(table_cells(rendered))
    plan = cells["Global plan"]
    assert "heading error at the goal [deg]" in plan and "length [m]" in plan
    # rounded for a reader: a heading error of 1e-12 deg reads 0.0
    at = plan.index("heading error at the start [deg]")
    assert len(plan[at + 1].split(".")[-1]) == 1
    assert "mean curvature [1/m]" in cells["Local planner"]


def test_the_replanning_section_as_a_reader_sees_it(tmp_path: Path) -> None:
    open_costs = np.zeros((80, 200), np.uint8)
    blocked = open_costs.copy()
    blocked[25:55, 95:105] = LETHAL
    run = write_run(tmp_path / "run.mcap", [open_costs, blocked, blocked], origin=(0.0, 0.0))
    args = ["plan", "--from", str(run), "--replan", "--start", "1,2,0", "--goal", "9,2,0", "--local", "none"]
    result = CliRunner().invoke(app, [*args, "-o", str(tmp_path / "plan.mcap"), "--report", str(tmp_path / "r")])
    assert result.exit_code == 0, result.output
    rendered = check_page(tmp_path / "r" / "plan.html", tmp_path / "browser")
    replans = legend(figure(rendered, "Replanning along the run"))
    assert "B-spline through obstacles: rejected" in replans and "plan" in replans
    plans = dict(table_cells(rendered))["Plans"]
    assert plans[:4] == ["time since the first costmap [s]", "reason", "planned", "length [m] or error"]
    assert plans[4:7] == ["0.00", "first costmap", "yes"]

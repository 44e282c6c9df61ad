"""The plan report where the kinematic B-spline runs through a block, rendered in Chromium."""

from __future__ import annotations

from pathlib import Path

from tests.planning.conftest import courtyard_costs
from tests.report.readers import check_page, figure, legend, table_cells
from tofnav_cli.app.plan import plan_on_grid
from tofnav_cli.config import Config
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

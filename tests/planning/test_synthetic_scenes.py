"""The local planner follows a plan through the costmap of a processed synthetic scene without collision."""

from pathlib import Path

import pytest

from tofnav_cli.app.plan import plan_on_grid
from tofnav_cli.app.process import process_recording
from tofnav_cli.config import Config
from tofnav_cli.io.reader import open_recording
from tofnav_cli.mapping.inflation import INSCRIBED, LETHAL
from tofnav_cli.planning.maps import load_grid
from tofnav_cli.planning.outcome import PlanOptions
from tofnav_cli.synth.generate import synthesize


@pytest.mark.parametrize(("scene", "start"), [("wall", (0.0, 0.0, 0.0)), ("hole", (-1.0, 0.0, 0.0))])
def test_plan_around_what_the_chain_found(tmp_path: Path, scene: str, start: tuple[float, float, float]) -> None:
    config = Config()
    recording = synthesize(scene, tmp_path / f"{scene}.mcap", frames=12, config=config).path
    with open_recording(recording) as rec:
        process_recording(rec, tmp_path / "run.mcap", config)
    grid = load_grid(config, run=tmp_path / "run.mcap")  # the run's fused costmap, inflated, as plan --from
    outcome = plan_on_grid(
        grid, start, (3.5, 0.0, 0.0), config, PlanOptions(local="dwa", allow_unknown=True), inflated=True
    )
    assert outcome.local is not None
    assert outcome.local.reached, outcome.local.outcome
    assert outcome.local.metrics["collisions"] == 0
    inflated = outcome.grid
    for x, y, _ in outcome.plan.poses:
        row, col = inflated.cell_of(x, y)
        assert inflated.costs[row, col] not in (INSCRIBED, LETHAL)  # unknown cells are allowed here

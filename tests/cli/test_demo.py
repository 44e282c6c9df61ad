import json
import re
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from typer.testing import CliRunner

from tests.report.readers import check_page, colour_bars, figure, legend, table_cells
from tofnav_cli.cli.app import app


@pytest.fixture(scope="module")
def demo(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    out = tmp_path_factory.mktemp("demo") / "demo"
    result = CliRunner().invoke(app, ["demo", "-o", str(out), "--frames", "40", "--json"])
    assert result.exit_code == 0, result.output
    summary: dict[str, Any] = json.loads(result.stdout)
    return summary


def test_demo_runs_the_whole_job(demo: dict[str, Any]) -> None:
    summary = demo
    for key in ("recording", "run", "csv", "evaluation", "plan", "plan_report", "index"):
        assert Path(summary[key]).exists(), key
    written = json.loads(Path(summary["evaluation"]).read_text())
    assert written["obstacle_cells"] == summary["scores"]["obstacle_cells"]
    # the courtyard's first 40 frames see boxes: a run that finds none has lost its obstacle branch
    assert summary["scores"]["obstacle_cells"]["f1"] > 0.5
    with Path(summary["plan"]).open("rb") as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        topics = {ch.topic for _, ch, _, _ in reader.iter_decoded_messages()}
    assert {"/tofnav/plan", "/tofnav/costmap"} <= topics
    page = Path(summary["index"]).read_text()
    assert "data:image/png;base64," in page
    assert not re.search(r'(src|href)="https?:', page)
    assert summary["plan_summary"]["length_m"] > 0


def test_the_overview_page_as_a_reader_sees_it(demo: dict[str, Any], tmp_path: Path) -> None:
    rendered = check_page(Path(demo["index"]), tmp_path)
    tables = dict(table_cells(rendered))
    scores = tables["Scores"]
    assert "obstacle cells of the costmaps" in scores and "hole cells" in scores and "precision" in scores
    assert "holes in the scene" in tables["Holes"]
    assert "length [m]" in tables["Plan"]
    plan = figure(rendered, "Costmap, global plan and the simulated drive")
    assert colour_bars(plan) == ["costmap_2d cost (0 free, 254 lethal)"]
    assert {"start", "goal", "unknown"} <= set(legend(plan))
    frame = figure(rendered, "courtyard: frame")
    assert colour_bars(frame) == ["amplitude", "depth z [m]"]
    assert legend(frame) == ["no surface", "ground", "obstacle", "hole"]

import json
import re
from pathlib import Path

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from typer.testing import CliRunner

from tofnav_cli.cli.app import app


def test_demo_runs_the_whole_job(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    result = CliRunner().invoke(app, ["demo", "-o", str(out), "--frames", "40", "--json"])
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)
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

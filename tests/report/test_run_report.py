"""The run report of a small run over a pit and a box, rendered in Chromium and read as a user would."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from typer.testing import CliRunner

from tests.chain.recordings import write_recording
from tests.chain.scenes import Box, Pit, Scene
from tests.cli.lidar_inputs import REAL_LIDAR, lidar_flags
from tests.report.readers import check_page, colour_bars, figure, legend, table_cells
from tofnav_cli.app.process import process_recording
from tofnav_cli.chain.run_summary import RunFailure, RunSummary
from tofnav_cli.cli.app import app
from tofnav_cli.config import Config
from tofnav_cli.io.reader import open_recording
from tofnav_cli.report.batch_index import render_batch_index

SCENE = Scene(boxes=[Box((1.6, 0.4, 0.0), (1.8, 0.6, 0.6))], pits=[Pit((0.9, -0.3), (1.4, 0.3), 0.4)])


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, RunSummary]:
    folder = tmp_path_factory.mktemp("run_report")
    recording = folder / "pit.mcap"
    write_recording(recording, SCENE, 4)
    with open_recording(recording) as opened:
        summary = process_recording(opened, folder / "run.mcap", Config(), report_dir=folder / "report")
    assert summary.report is not None
    return Path(summary.report), summary


def test_lethal_cells_count_those_that_holes_make(run: tuple[Path, RunSummary]) -> None:
    _, summary = run
    assert summary.lethal_cells_from_holes > 0  # the pit
    assert summary.lethal_cells_seen > summary.lethal_cells_from_holes  # and the box


def test_the_run_report_as_a_reader_sees_it(run: tuple[Path, RunSummary], tmp_path: Path) -> None:
    page, summary = run
    rendered = check_page(page, tmp_path, keys_allowed=("Parameters (as written in a --config TOML file)",))
    text = rendered.text
    assert f"of them marked by holes {summary.lethal_cells_from_holes}" in text
    assert "time since the start of the recording [s]" not in text  # an axis label, not a sentence
    assert "the first frame left out: its time includes compiling" in text
    costmap = figure(rendered, "Costmap")
    assert colour_bars(costmap) == ["cost of the last costmap (0 free, 254 lethal)"]
    assert {"robot path (odometry)", "lethal (hole) over the run", "lethal (obstacle) over the run"} <= set(
        legend(costmap)
    )
    assert "input" in legend(figure(rendered, "Points left after each stage"))
    assert "jump edge" in legend(figure(rendered, "Time per stage"))
    holes = figure(rendered, "most hole pixels")
    assert "hole seen (outline)" in legend(holes) and colour_bars(holes) == ["amplitude"]
    # frame captions count time from the start of the recording, as the plots do
    assert re.search(r"Frame 0 \(first\) ?: t = 0\.00 s", text)
    assert re.search(r"Frame 3 \(most obstacles, most hole pixels, last\) ?: t = 0\.30 s", text)


def test_the_batch_index_as_a_reader_sees_it(run: tuple[Path, RunSummary], tmp_path: Path) -> None:
    page, summary = run
    failed = RunFailure(str(tmp_path / "cut.mcap"), str(tmp_path / "cut.out.mcap"), "cut.mcap: truncated", 2)
    index = page.parent / "index.html"
    index.write_text(render_batch_index([summary.to_json(), failed.to_json()], page.parent, ["old.mcap"]))
    rendered = check_page(index, tmp_path, figures=False)
    runs = dict(table_cells(rendered))["Runs"]
    assert "lethal cells" in runs and "of them from holes" in runs
    at = runs.index(page.with_suffix(".mcap").name.replace("run", "pit"))
    assert runs[at + 6 : at + 8] == [str(summary.lethal_cells_seen), str(summary.lethal_cells_from_holes)]
    assert '<a href="run.html">' in rendered.dom and "1 failed, 1 skipped" in rendered.text


def test_a_run_of_unorganized_clouds_says_why_it_shows_no_frame(tmp_path: Path) -> None:
    args = ["process", "bag", str(REAL_LIDAR), "-o", str(tmp_path / "lidar.mcap"), "--max-frames", "2"]
    result = CliRunner().invoke(app, [*args, *lidar_flags(tmp_path), "--report", str(tmp_path / "report")])
    assert result.exit_code == 0, result.output
    rendered = check_page(
        tmp_path / "report" / "lidar.html",
        tmp_path / "browser",
        keys_allowed=("Parameters (as written in a --config TOML file)",),
    )
    assert "No frame is shown: the recording's frames are unorganized clouds" in rendered.text
    # this bag's header stamps are months before its first message: times count from the first frame
    assert "Times are seconds since the first frame" in rendered.text

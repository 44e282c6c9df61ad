"""tofnav evaluate of a run over the first frames of a recording, and the recall over well-seen obstacle cells.

The recording: a small camera driving towards a box, then turning left towards a second box and a pit
that the first frames never see. Its first 4 frames are also written as a recording of their own: the
synthesizer's truth of those 4 frames is what a run of the first 4 frames can be asked for.
"""

from __future__ import annotations

import dataclasses
import json
from typing import Any

import numpy as np
import pytest

from tests.synth.small_camera import tiny_config
from tofnav_cli.app.process import process_recording
from tofnav_cli.evaluation.run_file import _obstacle_seen, evaluate_run
from tofnav_cli.evaluation.truth_files import load_truth
from tofnav_cli.evaluation.visibility import cells_seen
from tofnav_cli.evaluation.well_seen import well_seen_cells
from tofnav_cli.io.reader import open_recording
from tofnav_cli.io.run_metadata import tofnav_metadata
from tofnav_cli.synth.generate import synthesize

TURN = """
name = "turn"
description = "A box ahead, then a turn to the left towards a second box and a pit"
rate_hz = 10.0

[ground]
albedo = 0.35
extent = [-3.0, 6.0, -3.0, 6.0]

[robot]
speed = 1.0
waypoints = [[0.0, 0.0], [0.6, 0.0], [0.6, 2.0]]

[[box]]
name = "ahead"
centre = [2.2, 0.0]
size = [0.4, 0.6, 0.5]
albedo = 0.55

[[box]]
name = "left"
centre = [0.6, 3.2]
size = [0.6, 0.4, 0.5]
albedo = 0.55

[[hole]]
name = "pit"
centre = [-0.4, 2.0]
size = [0.6, 0.6]
depth = 0.4
"""
FRAMES, FIRST = 20, 4
THRESHOLD = 150.0  # not the default 200: the evaluation must read the run's own


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    d = tmp_path_factory.mktemp("part")
    scene = d / "turn.toml"
    scene.write_text(TURN, encoding="utf-8")
    whole = synthesize(scene, d / "turn.mcap", frames=FRAMES, seed=1, config=tiny_config())
    first = synthesize(scene, d / "first.mcap", frames=FIRST, seed=1, config=tiny_config())
    config = tiny_config()
    config.amplitude_filter = dataclasses.replace(config.amplitude_filter, threshold=THRESHOLD)
    run = d / "run.mcap"
    with open_recording(whole.path) as rec:
        process_recording(rec, run, config, max_frames=FIRST)
    return {"whole": whole, "first": first, "run": run}


def test_the_seen_cells_of_every_frame_are_the_truths(runs: dict[str, Any]) -> None:
    for name in ("whole", "first"):
        truth = load_truth(runs[name].truth_dir)
        g = truth.grid
        got = cells_seen(truth.meta, truth.ranges, g.cells_of, g.shape, truth.meta["view_range_m"])
        assert np.array_equal(got, g.seen)


def test_a_run_of_the_first_frames_is_asked_for_what_they_saw(runs: dict[str, Any]) -> None:
    first, whole = load_truth(runs["first"].truth_dir), load_truth(runs["whole"].truth_dir)
    assert first.grid.shape == whole.grid.shape  # the same cells: counts compare one to one
    result = evaluate_run(runs["run"], runs["whole"].truth_dir)
    g = first.grid
    asked = g.obstacles & g.seen & _obstacle_seen(first)
    assert result["obstacle_cells"]["truth"] == int(asked.sum())
    assert result["seen_cells"] == int(g.seen.sum()) < int(whole.grid.seen.sum())
    assert (result["truth_frames"], result["run_frames"]) == (FRAMES, FIRST)
    assert result["seen_by"] == f"the run's {FIRST} of {FRAMES} frames"
    assert result["hole_cells"]["truth"] == int((g.holes & g.seen).sum()) == 0  # the pit is behind the turn
    assert result["holes"]["in_view"] == 0
    # the whole recording asks for more: what a run of every frame is scored against
    all_asked = whole.grid.obstacles & whole.grid.seen & _obstacle_seen(whole)
    assert int(all_asked.sum()) > int(asked.sum()) and (whole.grid.holes & whole.grid.seen).any()


def test_well_seen_cells_follow_the_runs_threshold(runs: dict[str, Any]) -> None:
    result = evaluate_run(runs["run"], runs["whole"].truth_dir)
    info, well, every = result["obstacle_well_seen"], result["obstacle_cells_well_seen"], result["obstacle_cells"]
    assert info == {"min_returns": 20, "amplitude_threshold": THRESHOLD, "threshold_from": "run: mode threshold"}
    assert well["precision"] == every["precision"] and well["detected"] == every["detected"]

    def asked(returns: int) -> dict[str, Any]:
        scores: dict[str, Any] = evaluate_run(runs["run"], runs["whole"].truth_dir, well_seen_returns=returns)
        return scores["obstacle_cells_well_seen"]

    # no return needed: every asked cell; the small camera sees a cell a few times in 4 frames
    assert (asked(0)["truth"], asked(0)["found_truth"]) == (every["truth"], every["found_truth"])
    assert every["truth"] > asked(4)["truth"] > 0 and asked(4)["truth"] >= well["truth"]

    truth = load_truth(runs["whole"].truth_dir)
    meta = tofnav_metadata(runs["run"]) or {}
    frames = list(range(FIRST))
    dark = {**meta, "amplitude_filter": json.dumps({"applied": True, "mode": "threshold", "threshold": 1e9})}
    cells, _ = well_seen_cells(truth, dark, frames)
    assert cells is not None and not cells.any()
    # a run written before the filter was kept in the metadata: the configuration's fixed threshold
    older = {k: v for k, v in meta.items() if k != "amplitude_filter"}
    cells, info = well_seen_cells(truth, older, frames)
    assert cells is not None and info["threshold_from"] == "configuration" and info["amplitude_threshold"] == THRESHOLD
    configuration = json.loads(older["configuration"])
    configuration["amplitude_filter"]["mode"] = "noise"
    cells, info = well_seen_cells(truth, {**older, "configuration": json.dumps(configuration)}, frames)
    assert cells is None and "no derived threshold" in info["reason"]


def test_the_table_says_what_it_asked_for(runs: dict[str, Any]) -> None:
    from typer.testing import CliRunner

    from tofnav_cli.cli.app import app

    r = CliRunner().invoke(app, ["evaluate", str(runs["run"]), "--truth", str(runs["whole"].truth_dir)])
    assert r.exit_code == 0, r.output
    text = " ".join(r.output.split())
    assert "well-seen obstacles" in text and f"seen cells from the run's {FIRST} of {FRAMES} frames" in text
    assert "true obstacle cells seen by >= 20 returns of amplitude >= 150 (run: mode threshold)" in text

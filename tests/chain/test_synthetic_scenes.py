"""The chain end to end on small synthetic scenes: tofnav datasets synth -> process bag -> evaluate."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from tofnav_cli.cli.app import app

runner = CliRunner()


@pytest.mark.parametrize(("scene", "min_f1"), [("wall", 0.95), ("tree", 0.95)])
def test_obstacle_f1_on_a_static_scene(tmp_path: Path, scene: str, min_f1: float) -> None:
    rec = tmp_path / f"{scene}.mcap"
    made = runner.invoke(app, ["datasets", "synth", scene, "-o", str(rec), "--frames", "6"])
    assert made.exit_code == 0, made.output
    run = tmp_path / "run.mcap"
    done = runner.invoke(app, ["process", "bag", str(rec), "-o", str(run)])
    assert done.exit_code == 0, done.output
    r = runner.invoke(app, ["evaluate", str(run), "--truth", f"{rec}.truth", "--json", "--min-f1", str(min_f1)])
    assert r.exit_code == 0, r.output
    result = json.loads(r.stdout)
    assert result["obstacle_cells"]["f1"] >= min_f1
    assert result["false_hole_frames"] == 0


def test_every_hole_detected_without_false_holes_on_flat_ground(tmp_path: Path) -> None:
    for scene in ("hole", "flat"):
        rec = tmp_path / f"{scene}.mcap"
        assert runner.invoke(app, ["datasets", "synth", scene, "-o", str(rec), "--frames", "12"]).exit_code == 0
        run = tmp_path / f"{scene}.run.mcap"
        assert runner.invoke(app, ["process", "bag", str(rec), "-o", str(run)]).exit_code == 0
        r = runner.invoke(app, ["evaluate", str(run), "--truth", f"{rec}.truth", "--json"])
        result = json.loads(r.stdout)
        holes = result["holes"]
        assert holes["detected"] == holes["in_view"]
        if scene == "hole":
            assert holes["in_view"] == 1
        else:
            assert result["false_hole_frames"] == 0 and result["frames_without_hole"] == 12


def test_obstacle_f1_while_driving(tmp_path: Path) -> None:
    """The first 4 s of the courtyard: the robot drives and turns towards the crate past the end wall."""
    rec = tmp_path / "courtyard.mcap"
    made = runner.invoke(app, ["datasets", "synth", "courtyard", "-o", str(rec), "--frames", "40"])
    assert made.exit_code == 0, made.output
    run = tmp_path / "run.mcap"
    done = runner.invoke(app, ["process", "bag", str(rec), "-o", str(run)])
    assert done.exit_code == 0, done.output
    r = runner.invoke(app, ["evaluate", str(run), "--truth", f"{rec}.truth", "--json"])
    assert r.exit_code == 0, r.output
    result = json.loads(r.stdout)
    assert result["drift_corrected"] and result["obstacle_truth_seen"] == "above max_step_m"
    assert result["obstacle_cells"]["truth"] > 10
    assert result["obstacle_cells"]["f1"] >= 0.9
    assert result["false_hole_frames"] == 0

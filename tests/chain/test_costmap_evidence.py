"""A kerb just above the climbable step, seen from afar beside the path: its top returns are few per frame
and noise takes some below the step, so no voxel gets enough of them in one frame; counted over the
last frames (``costmap.evidence_frames``) they mark it."""

from __future__ import annotations

import json
from pathlib import Path

from typer.testing import CliRunner

from tofnav_cli.cli.app import app

runner = CliRunner()

KERB_SCENE = """
name = "kerb"
description = "a kerb 8 mm above the climbable step, 0.9 m beside the path"
rate_hz = 10.0

[ground]
albedo = 0.27
extent = [-2.0, 8.0, -4.0, 4.0]

[robot]
speed = 0.5
waypoints = [[0.0, 0.0], [3.0, 0.0]]

[[box]]
name = "kerb above step"
centre = [3.2, 0.9]
size = [1.0, 0.2, 0.058]
albedo = 0.45
"""


def _obstacle_cells(tmp_path: Path, recording: Path, name: str, config: str) -> dict[str, float]:
    settings = tmp_path / f"{name}.toml"
    settings.write_text(config)
    run = tmp_path / f"{name}.mcap"
    done = runner.invoke(app, ["process", "bag", str(recording), "-o", str(run), "--config", str(settings)])
    assert done.exit_code == 0, done.output
    scored = runner.invoke(app, ["evaluate", str(run), "--truth", f"{recording}.truth", "--json"])
    assert scored.exit_code == 0, scored.output
    cells: dict[str, float] = json.loads(scored.stdout)["obstacle_cells"]
    return cells


def test_a_kerb_top_seen_by_few_returns_a_frame_is_marked_over_frames(tmp_path: Path) -> None:
    scene = tmp_path / "kerb.toml"
    scene.write_text(KERB_SCENE)
    recording = tmp_path / "kerb.mcap"
    made = runner.invoke(app, ["datasets", "synth", str(scene), "-o", str(recording), "--frames", "30"])
    assert made.exit_code == 0, made.output
    per_frame = _obstacle_cells(tmp_path, recording, "one", "[costmap]\nevidence_frames = 1\nmin_points_per_cell = 3\n")
    over_frames = _obstacle_cells(tmp_path, recording, "defaults", "")
    assert per_frame["truth"] == over_frames["truth"] > 50
    assert per_frame["recall"] < 0.4  # three points in one voxel in one frame: most of the top is missed
    assert over_frames["recall"] > 0.45 and over_frames["recall"] > per_frame["recall"] + 0.15
    assert over_frames["precision"] == 1.0

"""A recording that is not from a CamCube: a real lidar bag without odometry or TF."""

from __future__ import annotations

import json
from pathlib import Path

from typer.testing import CliRunner

from tofnav_cli.cli.app import app

runner = CliRunner()
REAL_LIDAR = Path(__file__).parents[1] / "data" / "embag_test.bag"
STATIC = """[frames]
static_sensor = true

[[frames.tf_chain]]
parent = "base_footprint"
child = "luminar_lidar"
translation = [0.0, 0.0, 1.5]
rpy = [0.0, 0.0, 0.0]
"""


def test_without_odometry_or_tf_the_error_says_what_to_pass(tmp_path: Path) -> None:
    out = tmp_path / "lidar.mcap"
    r = runner.invoke(app, ["process", "bag", str(REAL_LIDAR), "-o", str(out), "--max-frames", "2"])
    assert r.exit_code == 2 and not out.exists()
    error = [line for line in r.stderr.splitlines() if "error" in line]
    assert len(error) == 1
    assert "--calib DIR with an extrinsics file (parent_frame base_footprint, child_frame luminar_lidar)" in error[0]
    assert "frames.static_sensor = true" in error[0] and "frames.tf_chain ending in luminar_lidar" in error[0]


def test_static_sensor_runs_and_says_why_stages_keep_nothing(tmp_path: Path) -> None:
    cfg = tmp_path / "static.toml"
    cfg.write_text(STATIC)
    out = tmp_path / "lidar.mcap"
    r = runner.invoke(app, ["process", "bag", str(REAL_LIDAR), "-o", str(out), "--config", str(cfg), "--json"])
    assert r.exit_code == 0, r.output
    summary = json.loads(r.stdout)
    assert summary["calibration"]["camera_transform"] == "configuration frames.tf_chain"
    assert summary["calibration"]["odometry"] == "none: odom = base_footprint (frames.static_sensor)"
    assert summary["amplitude_filter"]["applied"] is False
    assert "amplitude" not in summary["stages"]
    skipped = [line for line in r.stderr.splitlines() if "amplitude filter skipped" in line]
    assert len(skipped) == 1 and "field 'intensity', not a ToF amplitude" in skipped[0]
    # the lidar's returns lie beyond the 5 m of the pass-through: one line names the stage and the cause
    emptied = [line for line in r.stderr.splitlines() if "removed every point" in line]
    assert len(emptied) == 1 and "stage pass_through" in emptied[0] and "pass_through.min_m .. max_m" in emptied[0]
    wide = tmp_path / "wide.toml"
    wide.write_text(STATIC + "\n[pass_through]\nmax_m = 100.0\n")
    r = runner.invoke(
        app, ["process", "bag", str(REAL_LIDAR), "-o", str(out), "--config", str(wide), "--json", "--force"]
    )
    assert r.exit_code == 0, r.output
    assert json.loads(r.stdout)["mean_points"]["pass_through"] > 1000
    assert "removed every point" not in r.stderr


def test_amplitude_filter_always_on_a_lidar_intensity_removes_everything_and_says_so(tmp_path: Path) -> None:
    cfg = tmp_path / "always.toml"
    cfg.write_text(STATIC + '\n[amplitude_filter]\napplies = "always"\n')
    out = tmp_path / "lidar.mcap"
    r = runner.invoke(
        app, ["process", "bag", str(REAL_LIDAR), "-o", str(out), "--config", str(cfg), "--max-frames", "2"]
    )
    assert r.exit_code == 0, r.output
    emptied = [line for line in r.stderr.splitlines() if "removed every point" in line]
    assert len(emptied) == 1 and "stage amplitude removed every point of 2 of 2 frames" in emptied[0]

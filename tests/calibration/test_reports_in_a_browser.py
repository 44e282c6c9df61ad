"""The four calibration reports as a reader sees them: rendered in headless Chromium (tests/browser.py).

Each image must decode, each figure that needs one must carry its legend or colour bar (the report
lists the entries it drew in the image's data- attributes, read from the matplotlib artists), the
figures the captions promise must be there, and no number may read NaN.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from tests.browser import Rendered, render
from tests.report.readers import figure, legend
from tofnav_cli.cli.app import app

from .conftest import CalibrationRun

runner = CliRunner()


def _rendered(page: Path, tmp_path: Path) -> Rendered:
    shown = render(page, tmp_path / "browser")
    assert shown.images and all(i.decoded and i.width > 100 and i.height > 100 for i in shown.images), shown.images
    assert not re.search(r"\bnan\b", shown.text, re.IGNORECASE), shown.text
    return shown


def test_intrinsics_report(intrinsics_run: CalibrationRun, tmp_path: Path) -> None:
    shown = _rendered(intrinsics_run.report_dir / "intrinsics.html", tmp_path)
    assert figure(shown, "Residuals, coverage, undistortion")
    assert "RMS reprojection (px)" in shown.text


def test_depth_report_gives_the_command_line_figures(depth_run: CalibrationRun, tmp_path: Path) -> None:
    assert depth_run.report_dir is not None
    shown = _rendered(depth_run.report_dir / "depth.html", tmp_path)
    assert legend(figure(shown, "Distance error before and after correction")) == [
        "fit data: before",
        "fit data: after",
        "check capture: before",
        "check capture: after",
    ]
    assert figure(shown, "Per-pixel offset").attrs["data-colorbar"] == "per-pixel offset (mm)"
    # every before -> after figure of the command line is in the report, under the same words
    figures = re.findall(r"^(fit data|check \S+): (.+): ([\d.]+) mm -> ([\d.]+) mm$", depth_run.stdout, re.MULTILINE)
    assert len(figures) == 4, depth_run.stdout
    for _, label, before, after in figures:
        assert re.search(rf"{re.escape(label)} {re.escape(before)} {re.escape(after)}", shown.text), label


def test_extrinsic_report(board_laser: Path, depth_yaml: Path, tmp_path: Path) -> None:
    args = ["calibrate", "extrinsic", str(board_laser), "--depth-correction", str(depth_yaml)]
    result = runner.invoke(app, [*args, "-o", str(tmp_path / "e.yaml"), "--report", str(tmp_path / "rep")])
    assert result.exit_code == 0, result.output
    shown = _rendered(tmp_path / "rep" / "extrinsic.html", tmp_path)
    entries = legend(figure(shown, "Laser returns against the ToF board planes"))
    # the caption's green band and black returns are in the legend, and so are the residual panels'
    assert {"ToF board points within 2 cm of the scan plane", "laser returns on the board"} <= set(entries)
    assert entries.count("mean of the pose") == 2
    assert "Standard deviation and its terms" in shown.text
    assert "residuals sharing a ToF surface" in shown.text


@pytest.fixture(scope="module")
def corner(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from tofnav_cli.config import Config
    from tofnav_cli.synth.generate import synthesize

    out = tmp_path_factory.mktemp("corner") / "corner.mcap"
    synthesize(Path(__file__).parent / "data" / "corner.toml", out, frames=4, seed=3, config=Config())
    return out


def test_target_free_report(corner: Path, tmp_path: Path) -> None:
    args = ["calibrate", "extrinsic", str(corner), "--target-free", "-o", str(tmp_path / "t.yaml")]
    result = runner.invoke(app, [*args, "--report", str(tmp_path / "rep"), "--json"])
    assert result.exit_code == 0, result.output
    shown = _rendered(tmp_path / "rep" / "extrinsic.html", tmp_path)
    assert legend(figure(shown, "Laser points over the ToF cloud")) == ["steep ToF points", "laser returns"] * 2
    gap = legend(figure(shown, "Gap between the laser and the ToF surfaces"))
    assert [entry.split(" (")[0] for entry in gap] == ["before", "after"]
    # no empty header cell in the tables
    assert not re.search(r"<th>\s*</th>", shown.dom)
    # the top view is drawn where the ToF camera sees, not over an empty half
    summary = json.loads(result.stdout)
    assert summary["correspondences"] > 300
    assert np.isfinite(summary["uncertainty"]["rotation_std_deg"][2])

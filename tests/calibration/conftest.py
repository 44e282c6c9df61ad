"""Small synthetic calibration captures shared by the calibration tests (made once per session)."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from tofnav_cli.config import Config
from tofnav_cli.io.truth_layout import truth_dir_for
from tofnav_cli.synth import calibration_captures as cc


@pytest.fixture(scope="session")
def board_views(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return cc.write_board_images(tmp_path_factory.mktemp("board") / "views", Config(), seed=3, poses=16)


@pytest.fixture(scope="session")
def wall_captures(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    base = tmp_path_factory.mktemp("wall")
    noisy = cc.write_wall_capture(base / "wall", Config(), seed=1, frames_per_distance=2, step_m=0.1)
    clean = cc.write_wall_capture(
        base / "clean", Config(), seed=2, frames_per_distance=1, step_m=0.25, noise_free=True, albedos=(0.2,)
    )
    return noisy, clean


@pytest.fixture(scope="session")
def board_laser(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return cc.write_board_laser_recording(tmp_path_factory.mktemp("bl") / "board.mcap", Config(), seed=5, poses=30)


def truth(path: Path) -> dict:
    return json.loads((truth_dir_for(path) / "truth.json").read_text())


@dataclass(frozen=True)
class CalibrationRun:
    """A ``tofnav calibrate`` command as a user runs it: what it printed (its ``--json`` summary when
    asked for), the file it wrote and its report."""

    stdout: str
    output: Path
    report_dir: Path | None = None

    @property
    def summary(self) -> dict[str, Any]:
        summary: dict[str, Any] = json.loads(self.stdout)
        return summary


def _calibrate(args: list[str]) -> str:
    from typer.testing import CliRunner

    from tofnav_cli.cli.app import app

    result = CliRunner().invoke(app, ["calibrate", *args])
    assert result.exit_code == 0, result.output
    return result.stdout


@pytest.fixture(scope="session")
def depth_run(wall_captures: tuple[Path, Path], tmp_path_factory: pytest.TempPathFactory) -> CalibrationRun:
    """The depth correction fitted on the noisy wall capture, checked on the noise-free one, with its
    report and the lines it prints."""
    base = tmp_path_factory.mktemp("depth")
    out, report = base / "depth.yaml", base / "rep"
    args = ["depth", str(wall_captures[0]), "--check", str(wall_captures[1]), "-o", str(out), "--report", str(report)]
    return CalibrationRun(_calibrate(args), out, report)


@pytest.fixture(scope="session")
def depth_yaml(depth_run: CalibrationRun) -> Path:
    return depth_run.output


@pytest.fixture(scope="session")
def intrinsics_run(board_views: Path, tmp_path_factory: pytest.TempPathFactory) -> CalibrationRun:
    base = tmp_path_factory.mktemp("intrinsics")
    out, report = base / "calib" / "intrinsics.yaml", base / "rep"
    args = [str(board_views), "--board", "8x6", "--square", "0.05", "-o", str(out), "--report", str(report)]
    return CalibrationRun(_calibrate(["intrinsics", *args, "--json"]), out, report)

"""Small synthetic calibration captures shared by the calibration tests (made once per session)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tofnav_cli.config import Config
from tofnav_cli.io.calibration_files import depth_correction_yaml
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


@pytest.fixture(scope="session")
def depth_yaml(wall_captures: tuple[Path, Path], tmp_path_factory: pytest.TempPathFactory) -> Path:
    from tofnav_cli.calibration.depth import fit_depth_correction, read_wall_capture

    data, unambiguous = read_wall_capture(wall_captures[0])
    path = tmp_path_factory.mktemp("depth") / "depth.yaml"
    path.write_text(depth_correction_yaml(fit_depth_correction(data, unambiguous)))
    return path

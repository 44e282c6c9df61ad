"""Small maps built in the test run: a map_server map (YAML + PGM) and costmaps."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tofnav_cli.config import Config
from tofnav_cli.mapping.inflation import LETHAL
from tofnav_cli.planning.grid import PlanningGrid
from tofnav_cli.planning.maps import inflate_grid


def courtyard_costs() -> np.ndarray:
    """8 x 8 m at 0.05 m: walls around, a block in the middle, a pillar (rows = y, cols = x)."""
    costs = np.zeros((160, 160), np.uint8)
    costs[:3, :] = LETHAL
    costs[-3:, :] = LETHAL
    costs[:, :3] = LETHAL
    costs[:, -3:] = LETHAL
    costs[50:110, 70:90] = LETHAL
    costs[125:135, 30:40] = LETHAL
    return costs


@pytest.fixture
def courtyard() -> PlanningGrid:
    return inflate_grid(PlanningGrid(courtyard_costs(), 0.05, (-1.0, -2.0), "map"), Config())


def write_map_server(directory: Path, costs: np.ndarray, name: str = "courtyard") -> Path:
    """A map_server trinary map: occupied 0, free 254, unknown 205, first image row = top."""
    pixels = np.full(costs.shape, 254, np.uint8)
    pixels[costs == LETHAL] = 0
    pixels[costs == 255] = 205
    image = directory / f"{name}.pgm"
    image.write_bytes(f"P5\n{costs.shape[1]} {costs.shape[0]}\n255\n".encode() + np.flipud(pixels).tobytes())
    yaml = directory / f"{name}.yaml"
    yaml.write_text(
        f"image: {image.name}\nresolution: 0.05\norigin: [-1.0, -2.0, 0.0]\nnegate: 0\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\nmode: trinary\n"
    )
    return yaml


@pytest.fixture
def map_yaml(tmp_path: Path) -> Path:
    return write_map_server(tmp_path, courtyard_costs())

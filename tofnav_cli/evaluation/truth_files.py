"""The synthetic ground truth beside a recording (``OUT.truth/``), read from its documented files.

truth.json (stamps_ns, label codes, grid metadata), labels.npy (N x H x W uint8), range.npy (N x H x W
float32, optional), grid.npz
(obstacles, holes, seen: rows = y, cols = x in the odometry frame).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt


@dataclass
class TruthGrid:
    resolution: float
    origin_xy: tuple[float, float]
    obstacles: npt.NDArray[np.bool_]
    holes: npt.NDArray[np.bool_]
    seen: npt.NDArray[np.bool_]

    @property
    def shape(self) -> tuple[int, int]:
        return (int(self.obstacles.shape[0]), int(self.obstacles.shape[1]))

    def cells_of(self, xy: npt.NDArray[np.float64]) -> tuple[npt.NDArray[np.intp], npt.NDArray[np.intp]]:
        """Row and column of points (K x 2, odometry frame) that fall inside the grid."""
        cols = np.floor((xy[:, 0] - self.origin_xy[0]) / self.resolution).astype(np.intp)
        rows = np.floor((xy[:, 1] - self.origin_xy[1]) / self.resolution).astype(np.intp)
        inside = (rows >= 0) & (rows < self.shape[0]) & (cols >= 0) & (cols < self.shape[1])
        return rows[inside], cols[inside]


@dataclass
class Truth:
    path: Path
    meta: dict[str, Any]
    grid: TruthGrid
    stamps_ns: list[int]
    labels: npt.NDArray[np.uint8] | None  # memory-mapped N x H x W
    ranges: npt.NDArray[np.float32] | None = None  # memory-mapped N x H x W true radial range

    @property
    def label_codes(self) -> dict[str, int]:
        codes: dict[str, int] = self.meta.get("label_codes", {"none": 0, "ground": 1, "obstacle": 2, "hole": 3})
        return codes


def load_truth(path: Path) -> Truth:
    """Read a truth directory through the synthetic part's own reader (one parser for the format)."""
    from tofnav_cli.synth.truth import GroundTruth

    path = Path(path)
    truth = GroundTruth.load(path)
    meta = json.loads((path / "truth.json").read_text(encoding="utf-8"))
    grid = TruthGrid(truth.grid.resolution, truth.grid.origin, truth.obstacles, truth.holes, truth.seen)
    return Truth(path, meta, grid, list(truth.stamps_ns), truth.labels, truth.range)

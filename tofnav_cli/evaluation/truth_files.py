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

from tofnav_cli.errors import InputError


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
        codes: dict[str, int] = self.meta.get(
            "label_codes", {"none": 0, "ground": 1, "obstacle": 2, "hole": 3}
        )
        return codes


def load_truth(path: Path) -> Truth:
    """Read a truth directory; InputError naming the file when something is missing or malformed."""
    path = Path(path)
    meta_file = path / "truth.json"
    grid_file = path / "grid.npz"
    for required in (meta_file, grid_file):
        if not required.is_file():
            raise InputError(
                f"{required}: missing (expected a ground-truth directory with truth.json and grid.npz)"
            )
    try:
        meta = json.loads(meta_file.read_text(encoding="utf-8"))
        g = meta["grid"]
        with np.load(grid_file) as data:
            grid = TruthGrid(
                resolution=float(g["resolution"]),
                origin_xy=(float(g["origin"][0]), float(g["origin"][1])),
                obstacles=np.asarray(data["obstacles"], bool),
                holes=np.asarray(data["holes"], bool),
                seen=np.asarray(data["seen"], bool),
            )
    except (KeyError, ValueError, TypeError, json.JSONDecodeError) as exc:
        raise InputError(f"{path}: not a ground-truth directory ({exc})") from None
    labels_file = path / "labels.npy"
    labels = np.load(labels_file, mmap_mode="r") if labels_file.is_file() else None
    range_file = path / "range.npy"
    ranges = np.load(range_file, mmap_mode="r") if range_file.is_file() else None
    return Truth(path, meta, grid, [int(s) for s in meta.get("stamps_ns", [])], labels, ranges)

"""A costmap placed in the world: costmap_2d values, resolution, origin and frame.

Rows are y and columns are x, as in nav_msgs/OccupancyGrid: cell (row, col) covers
x in [origin_x + col * res, origin_x + (col + 1) * res) and the same for y with rows.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from tofnav_cli.mapping.inflation import INSCRIBED, UNKNOWN

Costs = npt.NDArray[np.uint8]


@dataclass
class PlanningGrid:
    """costmap_2d values (rows = y, cols = x) with their placement in ``frame_id``."""

    costs: Costs
    resolution: float
    origin: tuple[float, float]
    frame_id: str = "map"
    stamp_ns: int = 0
    source: str = ""

    @property
    def shape(self) -> tuple[int, int]:
        rows, cols = self.costs.shape
        return int(rows), int(cols)

    def cell_of(self, x: float, y: float) -> tuple[int, int]:
        """(row, col) of the cell holding the world point (may lie outside the grid)."""
        col = math.floor((x - self.origin[0]) / self.resolution)
        row = math.floor((y - self.origin[1]) / self.resolution)
        return row, col

    def contains(self, x: float, y: float) -> bool:
        row, col = self.cell_of(x, y)
        rows, cols = self.shape
        return 0 <= row < rows and 0 <= col < cols

    def centre_of(self, row: int, col: int) -> tuple[float, float]:
        """World coordinates of a cell centre."""
        return (
            self.origin[0] + (col + 0.5) * self.resolution,
            self.origin[1] + (row + 0.5) * self.resolution,
        )

    def cells_of(self, xy: npt.ArrayLike) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]:
        """Rows and columns of many world points (N, 2), clipped to the grid."""
        pts = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        rows, cols = self.shape
        c = np.floor((pts[:, 0] - self.origin[0]) / self.resolution).astype(np.int64)
        r = np.floor((pts[:, 1] - self.origin[1]) / self.resolution).astype(np.int64)
        return np.clip(r, 0, rows - 1), np.clip(c, 0, cols - 1)

    def inside(self, xy: npt.ArrayLike) -> npt.NDArray[np.bool_]:
        """Which of many world points (N, 2) lie on the grid."""
        pts = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        rows, cols = self.shape
        c = np.floor((pts[:, 0] - self.origin[0]) / self.resolution)
        r = np.floor((pts[:, 1] - self.origin[1]) / self.resolution)
        out: npt.NDArray[np.bool_] = (r >= 0) & (r < rows) & (c >= 0) & (c < cols)
        return out

    def cost_at(self, xy: npt.ArrayLike) -> npt.NDArray[np.uint8]:
        """Cost of the cells under many world points; points outside the grid read as unknown."""
        pts = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        rows, cols = self.shape
        c = np.floor((pts[:, 0] - self.origin[0]) / self.resolution).astype(np.int64)
        r = np.floor((pts[:, 1] - self.origin[1]) / self.resolution).astype(np.int64)
        inside = (r >= 0) & (r < rows) & (c >= 0) & (c < cols)
        out = np.full(pts.shape[0], UNKNOWN, dtype=np.uint8)
        out[inside] = self.costs[r[inside], c[inside]]
        return out

    def blocked(self, allow_unknown: bool) -> npt.NDArray[np.bool_]:
        """Cells the robot centre may not enter: inscribed, lethal, and unknown unless allowed."""
        costs = self.costs
        out: npt.NDArray[np.bool_] = (costs >= INSCRIBED) & (costs != UNKNOWN)
        if not allow_unknown:
            out |= costs == UNKNOWN
        return out

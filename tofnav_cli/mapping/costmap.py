"""The rolling costmap of section 3.4.2: a 3D voxel grid (unknown / free / occupied) around the robot in
the odometry frame, obstacle marking and ray-traced clearing from the camera, projected to 2D and inflated
with the costmap_2d values of :mod:`tofnav_cli.mapping.inflation`.

Each update clears first (every voxel a ray crosses from the camera to a point, the end voxel excluded,
as costmap_2d's raytraceFreespace), then marks (the voxels holding obstacle points). A column with an
occupied voxel is lethal, a column with a free voxel and none occupied is free, others unknown. The
window (``width_m`` square) follows the robot in whole cells; memory is fixed by its size.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
from numba import njit

import tofnav_cli.core.compiled  # noqa: F401  (a compilation at run time says so)
from tofnav_cli.core.arrays import FloatArray
from tofnav_cli.mapping.inflation import FREE, LETHAL, UNKNOWN, footprint_radii, inflate

V_UNKNOWN = 0
V_FREE = 1
V_OBSTACLE = 2
V_HOLE = 3
# a voxel of odom as one int64 key: (x cell * KEY_ROW + y cell + KEY_ROW / 2) * levels + level, for
# cells within +-KEY_ROW / 2 (420 km at 0.05 m) of the odom origin
KEY_ROW = 1 << 24


@dataclass
class CostmapGrid:
    """A 2D costmap: ``costs`` uint8, rows = y, cols = x; cell (r, c) spans origin + (c, r) * resolution.

    ``projected`` holds the columns' values; with ``inflation`` (inscribed radius, inflation radius, cost
    scaling factor) ``costs`` is them inflated, computed when first asked for: a run publishes its
    costmap every few frames, and the chain needs only ``lethal`` and ``holes`` in between."""

    projected: npt.NDArray[np.uint8]
    origin_xy: tuple[float, float]
    resolution: float
    lethal: npt.NDArray[np.bool_]  # cells marked by obstacle points (before inflation)
    holes: npt.NDArray[np.bool_]  # cells marked by hole points only
    inflation: tuple[float, float, float] | None = None
    _costs: npt.NDArray[np.uint8] | None = field(default=None, init=False, repr=False, compare=False)

    @property
    def costs(self) -> npt.NDArray[np.uint8]:
        if self._costs is None:
            self._costs = (
                self.projected if self.inflation is None else inflate(self.projected, self.resolution, *self.inflation)
            )
        return self._costs

    def cell_centres(self, mask: npt.NDArray[np.bool_]) -> npt.NDArray[np.float64]:
        rows, cols = np.nonzero(mask)
        out: npt.NDArray[np.float64] = np.column_stack(
            [
                self.origin_xy[0] + (cols + 0.5) * self.resolution,
                self.origin_xy[1] + (rows + 0.5) * self.resolution,
            ]
        )
        return out


@njit(cache=True, nogil=True)
def _trace_free(
    voxels: npt.NDArray[np.uint8],
    origin: npt.NDArray[np.float64],
    direction: npt.NDArray[np.float64],
    reach: npt.NDArray[np.float64],
    step: float,
    samples: int,
    size: npt.NDArray[np.float64],
    ix: int,
    iy: int,
) -> None:
    """Free the voxels sampled every ``step`` along each ray up to its reach, its end voxel excluded."""
    rows, cols, levels = voxels.shape
    for i in range(direction.shape[0]):
        r = reach[i]
        ex = np.floor((origin[0] + direction[i, 0] * r) / size[0])
        ey = np.floor((origin[1] + direction[i, 1] * r) / size[1])
        ez = np.floor((origin[2] + direction[i, 2] * r) / size[2])
        for k in range(samples):
            t = k * step
            if not t < r:
                break
            cx = np.floor((origin[0] + direction[i, 0] * t) / size[0])
            cy = np.floor((origin[1] + direction[i, 1] * t) / size[1])
            cz = np.floor((origin[2] + direction[i, 2] * t) / size[2])
            if cx == ex and cy == ey and cz == ez:
                continue
            col = int(cx) - ix
            row = int(cy) - iy
            lev = int(cz)
            if 0 <= col < cols and 0 <= row < rows and 0 <= lev < levels:
                voxels[row, col, lev] = V_FREE


def _counts_at(
    keys: npt.NDArray[np.int64], counts: npt.NDArray[np.int64], at: npt.NDArray[np.int64]
) -> npt.NDArray[np.int64]:
    """The counts of the sorted unique ``keys`` at ``at`` (0 where a key is missing)."""
    if keys.size == 0:
        return np.zeros(at.size, np.int64)
    i = np.minimum(np.searchsorted(keys, at), keys.size - 1)
    out: npt.NDArray[np.int64] = np.where(keys[i] == at, counts[i], 0)
    return out


@njit(cache=True, nogil=True)
def _project(
    voxels: npt.NDArray[np.uint8],
) -> tuple[npt.NDArray[np.uint8], npt.NDArray[np.bool_], npt.NDArray[np.bool_]]:
    """Columns to 2D: lethal with an obstacle or hole voxel, free with a free one, else unknown.

    Each column's values become one bit set (bit v for value v, V_UNKNOWN .. V_HOLE): a loop without
    branches that LLVM vectorises, several times faster than testing every voxel's value.
    """
    rows, cols, levels = voxels.shape
    flat = voxels.reshape(rows * cols, levels)
    cells = rows * cols
    seen = np.zeros(cells, np.int32)
    for i in range(cells):
        bits = np.int32(0)
        for k in range(levels):
            bits |= np.int32(1) << np.int32(flat[i, k])
        seen[i] = bits
    costs = np.empty(cells, np.uint8)
    obstacle = np.empty(cells, np.bool_)
    hole = np.empty(cells, np.bool_)
    for i in range(cells):
        bits = seen[i]
        seen_obstacle = (bits & (1 << V_OBSTACLE)) != 0
        seen_hole = (bits & (1 << V_HOLE)) != 0
        obstacle[i] = seen_obstacle
        hole[i] = seen_hole and not seen_obstacle
        if seen_obstacle or seen_hole:
            costs[i] = LETHAL
        elif (bits & (1 << V_FREE)) != 0:
            costs[i] = FREE
        else:
            costs[i] = UNKNOWN
    return costs.reshape(rows, cols), obstacle.reshape(rows, cols), hole.reshape(rows, cols)


class RollingCostmap:
    """3D voxel grid following the robot; :meth:`update` per frame returns the inflated 2D costmap."""

    def __init__(
        self,
        resolution: float,
        width_m: float,
        z_resolution: float,
        max_obstacle_height: float,
        raytrace_range: float,
        obstacle_range: float,
        footprint: list[list[float]],
        inflation_radius: float,
        cost_scaling_factor: float,
        min_points_per_cell: int = 1,
        evidence_frames: int = 1,
    ) -> None:
        self.resolution = float(resolution)
        self.z_resolution = float(z_resolution)
        self.cells = max(1, round(width_m / resolution))
        self.levels = max(1, int(np.ceil(max_obstacle_height / z_resolution)))
        self.max_obstacle_height = float(max_obstacle_height)
        self.raytrace_range = float(raytrace_range)
        self.obstacle_range = float(obstacle_range)
        self.inscribed, self.circumscribed = footprint_radii(footprint)
        self.inflation_radius = float(inflation_radius)
        self.cost_scaling_factor = float(cost_scaling_factor)
        self.min_points_per_cell = max(1, int(min_points_per_cell))
        # per recent frame, its obstacle voxels (sorted keys of odom's voxels) and their point counts:
        # a voxel is marked when its points over these frames reach min_points_per_cell
        self._evidence: deque[tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]] = deque(
            maxlen=max(1, int(evidence_frames))
        )
        self.voxels = np.zeros((self.cells, self.cells, self.levels), np.uint8)  # rows y, cols x, levels z
        # the window shifts into this buffer and the two swap: a fresh array per shift costs its pages again
        self._spare = np.zeros_like(self.voxels)
        self.origin_cell: tuple[int, int] | None = None  # (ix, iy) of cell (0, 0) in whole cells of odom

    @property
    def origin_xy(self) -> tuple[float, float]:
        ix, iy = self.origin_cell or (0, 0)
        return ix * self.resolution, iy * self.resolution

    def recentre(self, centre_xy: npt.ArrayLike) -> None:
        """Move the window so that ``centre_xy`` is in its middle, keeping the overlap."""
        cx, cy = np.asarray(centre_xy, np.float64)[:2]
        new = (
            int(np.floor(cx / self.resolution)) - self.cells // 2,
            int(np.floor(cy / self.resolution)) - self.cells // 2,
        )
        if self.origin_cell is None:
            self.origin_cell = new
            return
        dx, dy = new[0] - self.origin_cell[0], new[1] - self.origin_cell[1]
        if dx == 0 and dy == 0:
            return
        shifted = self._spare
        shifted.fill(V_UNKNOWN)
        n = self.cells
        if abs(dx) < n and abs(dy) < n:
            src_r = slice(max(dy, 0), n + min(dy, 0))
            dst_r = slice(max(-dy, 0), n + min(-dy, 0))
            src_c = slice(max(dx, 0), n + min(dx, 0))
            dst_c = slice(max(-dx, 0), n + min(-dx, 0))
            shifted[dst_r, dst_c] = self.voxels[src_r, src_c]
        self._spare, self.voxels = self.voxels, shifted
        self.origin_cell = new

    def _index(
        self, pts: npt.NDArray[np.float64]
    ) -> tuple[npt.NDArray[np.intp], npt.NDArray[np.intp], npt.NDArray[np.intp], npt.NDArray[np.bool_]]:
        ix, iy = self.origin_cell or (0, 0)
        col = np.floor(pts[:, 0] / self.resolution).astype(np.intp) - ix
        row = np.floor(pts[:, 1] / self.resolution).astype(np.intp) - iy
        lev = np.floor(pts[:, 2] / self.z_resolution).astype(np.intp)
        inside = (col >= 0) & (col < self.cells) & (row >= 0) & (row < self.cells) & (lev >= 0) & (lev < self.levels)
        return row, col, lev, inside

    def clear(self, origin: npt.ArrayLike, endpoints: FloatArray) -> None:
        """Free every voxel the rays origin -> endpoint cross (end voxel excluded), within raytrace range."""
        o = np.asarray(origin, np.float64)[:3]
        ends = np.asarray(endpoints, np.float64).reshape(-1, 3)
        if ends.shape[0] == 0:
            return
        vec = ends - o
        length = np.linalg.norm(vec, axis=1)
        ok = length > 1e-9
        vec, length = vec[ok], length[ok]
        direction = vec / length[:, None]
        reach = np.minimum(length, self.raytrace_range)
        step = 0.5 * min(self.resolution, self.z_resolution)
        samples = int(np.ceil(float(reach.max(initial=0.0)) / step))
        if samples == 0:
            return
        ix, iy = self.origin_cell or (0, 0)
        _trace_free(
            self.voxels,
            o,
            np.ascontiguousarray(direction),
            np.ascontiguousarray(reach),
            step,
            samples,
            np.array([self.resolution, self.resolution, self.z_resolution]),
            ix,
            iy,
        )

    def mark(
        self,
        points: FloatArray,
        origin: npt.ArrayLike,
        value: int = V_OBSTACLE,
        min_points: int = 1,
    ) -> None:
        """Mark the voxels of obstacle points within the marking range and below the maximum height."""
        pts = np.asarray(points, np.float64).reshape(-1, 3)
        if pts.shape[0] == 0:
            return
        row, col, lev, inside = self._index(self._in_reach(pts, origin))
        row, col, lev = row[inside], col[inside], lev[inside]
        if min_points > 1 and row.size:
            flat = np.ravel_multi_index((row, col, lev), self.voxels.shape)
            uniq, counts = np.unique(flat, return_counts=True)
            row, col, lev = np.unravel_index(uniq[counts >= min_points], self.voxels.shape)
        self.voxels[row, col, lev] = value

    def _in_reach(self, points: FloatArray, origin: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """The points within the marking range and below the maximum height, heights clamped into the grid."""
        pts = np.asarray(points, np.float64).reshape(-1, 3)
        o = np.asarray(origin, np.float64)[:3]
        near = (np.linalg.norm(pts - o, axis=1) <= self.obstacle_range) & (pts[:, 2] <= self.max_obstacle_height)
        out: npt.NDArray[np.float64] = pts[near]  # a copy: boolean indexing
        out[:, 2] = np.clip(out[:, 2], 0.0, self.levels * self.z_resolution - 1e-9)
        return out

    def _voxel_keys(self, pts: npt.NDArray[np.float64]) -> npt.NDArray[np.int64]:
        """(x, y, level) of odom as one key per point: the window moves, odom's voxels stay."""
        gx = np.floor(pts[:, 0] / self.resolution).astype(np.int64)
        gy = np.floor(pts[:, 1] / self.resolution).astype(np.int64)
        lev = np.floor(pts[:, 2] / self.z_resolution).astype(np.int64)
        out: npt.NDArray[np.int64] = (gx * KEY_ROW + (gy + KEY_ROW // 2)) * self.levels + lev
        return out

    def mark_with_evidence(self, points: FloatArray, origin: npt.ArrayLike) -> None:
        """Mark obstacle voxels whose points over the last ``evidence_frames`` frames, this one among
        them, reach ``min_points_per_cell``; with one frame, :meth:`mark`."""
        if self._evidence.maxlen == 1:
            self.mark(points, origin, V_OBSTACLE, self.min_points_per_cell)
            return
        keys, counts = np.unique(self._voxel_keys(self._in_reach(points, origin)), return_counts=True)
        self._evidence.append((keys, counts))
        # only this frame's voxels are judged: the older ones were judged in their own frame
        seen = np.zeros(keys.size, np.int64)
        for frame_keys, frame_counts in self._evidence:
            seen += _counts_at(frame_keys, frame_counts, keys)
        chosen = keys[seen >= self.min_points_per_cell]
        lev, xy = chosen % self.levels, chosen // self.levels
        ix, iy = self.origin_cell or (0, 0)
        col, row = xy // KEY_ROW - ix, xy % KEY_ROW - KEY_ROW // 2 - iy
        inside = (col >= 0) & (col < self.cells) & (row >= 0) & (row < self.cells)
        self.voxels[row[inside], col[inside], lev[inside]] = V_OBSTACLE

    def set_free(self, points: FloatArray) -> None:
        """Free the voxels of seen ground points (heights clamped into the grid), unless occupied."""
        pts = np.asarray(points, np.float64).reshape(-1, 3).copy()
        if pts.shape[0] == 0:
            return
        pts[:, 2] = np.clip(pts[:, 2], 0.0, self.levels * self.z_resolution - 1e-9)
        row, col, lev, inside = self._index(pts)
        row, col, lev = row[inside], col[inside], lev[inside]
        keep = self.voxels[row, col, lev] == V_UNKNOWN
        self.voxels[row[keep], col[keep], lev[keep]] = V_FREE

    def grid(self) -> CostmapGrid:
        """Project the columns to 2D (inflated when its ``costs`` are first read)."""
        costs, obstacle, hole = _project(self.voxels)
        inflation = (self.inscribed, self.inflation_radius, self.cost_scaling_factor)
        return CostmapGrid(costs, self.origin_xy, self.resolution, obstacle, hole, inflation)

    def update(
        self,
        camera_origin: npt.ArrayLike,
        centre_xy: npt.ArrayLike,
        obstacles: FloatArray,
        clearing: FloatArray,
        ground: FloatArray | None = None,
        holes: FloatArray | None = None,
    ) -> CostmapGrid:
        """One frame (all points in the odometry frame): recentre, clear, free the ground, mark, project."""
        self.recentre(centre_xy)
        self.clear(camera_origin, clearing)
        if ground is not None:
            self.set_free(ground)
        self.mark_with_evidence(obstacles, camera_origin)
        if holes is not None:
            self.mark(holes, camera_origin, V_HOLE)
        return self.grid()

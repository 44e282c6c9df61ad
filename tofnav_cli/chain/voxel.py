"""Voxel-grid downsampling (section 3.2.3): every occupied cube is replaced by the centroid of its points.

Cubes are anchored at integer multiples of the leaf size (as PCL's VoxelGrid, whose cell index is
floor(p / leaf)); Open3D's ``voxel_down_sample`` anchors the grid at the cloud's minimum instead, so the
two can group points differently near cell borders. The centroid is the mean of the points (both).

The cell coordinates are packed into one integer key per point (x major, z minor: the cells'
lexicographic order); a hash table of the keys groups the points, and only the distinct keys are sorted.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from numba import njit

import tofnav_cli.core.compiled  # noqa: F401  (a compilation at run time says so)
from tofnav_cli.core.arrays import FloatArray, IntArray

Cloud = npt.NDArray[np.float64]


def voxel_keys(points: FloatArray, leaf: float) -> npt.NDArray[np.int64]:
    """Integer cell coordinates floor(p / leaf), N x 3."""
    keys: npt.NDArray[np.int64] = np.floor(np.asarray(points, np.float64) / leaf).astype(np.int64)
    return keys


@njit(cache=True, nogil=True)
def _pack_rows(cells: npt.NDArray[np.int64]) -> tuple[npt.NDArray[np.int64], bool]:
    """The packed keys and True, or an empty array and False when the extents overflow 62 bits."""
    n, dims = cells.shape
    low = cells[0].copy()
    high = cells[0].copy()
    for i in range(1, n):  # column minima of a C-order array in one pass (numpy's axis-0 reduce is slow)
        for d in range(dims):
            v = cells[i, d]
            if v < low[d]:
                low[d] = v
            elif v > high[d]:
                high[d] = v
    volume = 1.0
    for d in range(dims):
        volume *= float(high[d] - low[d] + 1)
    if volume >= 2.0**62:
        return np.zeros(0, np.int64), False
    key = np.empty(n, np.int64)
    for i in range(n):
        k = cells[i, 0] - low[0]
        for d in range(1, dims):
            k = k * (high[d] - low[d] + 1) + (cells[i, d] - low[d])
        key[i] = k
    return key, True


def packed_keys(cells: npt.NDArray[np.int64]) -> npt.NDArray[np.int64] | None:
    """One int64 per row of N x D integer cells, in the rows' lexicographic order (None: too wide)."""
    if cells.shape[0] == 0:
        return np.zeros(0, np.int64)
    key, fits = _pack_rows(np.ascontiguousarray(cells, dtype=np.int64))
    return key if fits else None


@njit(cache=True, nogil=True)
def _unique_inverse(key: npt.NDArray[np.int64]) -> tuple[npt.NDArray[np.intp], npt.NDArray[np.int64]]:
    """``np.unique(key, return_inverse=True, return_counts=True)`` without its sort of every key: the
    distinct keys gathered in a hash table (open addressing), only those sorted. The same inverse (the
    rank of each key among the sorted distinct keys) and counts."""
    n = key.size
    size, bits = 16, 4
    while size < 2 * n:
        size *= 2
        bits += 1
    shift = np.uint64(64 - bits)
    table = np.full(size, -1, np.int64)  # the first-seen number of the key in this slot
    first_seen = np.empty(n, np.int64)  # per point: the number of its key in order of appearance
    distinct = np.empty(n, np.int64)
    m = 0
    for i in range(n):
        k = key[i]
        h = np.intp((np.uint64(k) * np.uint64(0x9E3779B97F4A7C15)) >> shift)
        while True:
            s = table[h]
            if s < 0:
                table[h] = m
                distinct[m] = k
                first_seen[i] = m
                m += 1
                break
            if distinct[s] == k:
                first_seen[i] = s
                break
            h = (h + 1) & (size - 1)
    order = np.argsort(distinct[:m])
    rank = np.empty(m, np.intp)
    for r in range(m):
        rank[order[r]] = r
    inverse = np.empty(n, np.intp)
    counts = np.zeros(m, np.int64)
    for i in range(n):
        v = rank[first_seen[i]]
        inverse[i] = v
        counts[v] += 1
    return inverse, counts


def group_cells(cells: npt.NDArray[np.int64]) -> tuple[npt.NDArray[np.intp], npt.NDArray[np.int64]]:
    """The voxel of every row of N x D integer cells (the rank of its cell in lexicographic order) and
    the rows per voxel, as ``np.unique(cells, axis=0, return_inverse=True, return_counts=True)``."""
    key = packed_keys(cells)
    if key is None:
        _, inverse, counts = np.unique(cells, axis=0, return_inverse=True, return_counts=True)
        return inverse.reshape(-1).astype(np.intp), counts.astype(np.int64)
    return _unique_inverse(key)


def _group(pts: Cloud, cells: npt.NDArray[np.int64]) -> tuple[Cloud, npt.NDArray[np.intp], npt.NDArray[np.int64]]:
    inverse, counts = group_cells(cells)
    sums = np.empty((counts.size, 3))
    for axis in range(3):
        sums[:, axis] = np.bincount(inverse, weights=pts[:, axis], minlength=counts.size)
    centroids: Cloud = sums / counts[:, None]
    return centroids, inverse, counts.astype(np.int64)


def voxel_downsample(points: FloatArray, leaf: float) -> tuple[Cloud, npt.NDArray[np.intp], npt.NDArray[np.int64]]:
    """Centroids of the occupied voxels, the voxel of every input point, and the points per voxel."""
    pts = np.asarray(points, np.float64).reshape(-1, 3)
    if pts.shape[0] == 0:
        return np.zeros((0, 3)), np.zeros(0, np.intp), np.zeros(0, np.int64)
    return _group(pts, voxel_keys(pts, leaf))


@njit(cache=True, nogil=True)
def _class_cells(
    pts: Cloud, point_rank: npt.NDArray[np.int64], chosen: npt.NDArray[np.intp], leaf: float
) -> npt.NDArray[np.int64]:
    """(class rank, floor(p / leaf)) of the chosen points, without gathering their coordinates first."""
    cells = np.empty((chosen.size, 4), np.int64)
    for j in range(chosen.size):
        i = chosen[j]
        cells[j, 0] = point_rank[i]
        for axis in range(3):
            cells[j, axis + 1] = np.int64(np.floor(pts[i, axis] / leaf))
    return cells


@njit(cache=True, nogil=True)
def _centroids(
    pts: Cloud, chosen: npt.NDArray[np.intp], inverse: npt.NDArray[np.intp], counts: npt.NDArray[np.int64]
) -> tuple[Cloud, npt.NDArray[np.intp]]:
    """Mean of each voxel's points (summed in point order, as np.bincount) and its last point."""
    sums = np.zeros((counts.size, 3))
    first = np.zeros(counts.size, np.intp)
    for j in range(chosen.size):
        v = inverse[j]
        for axis in range(3):
            sums[v, axis] += pts[chosen[j], axis]
        first[v] = j
    for v in range(counts.size):
        for axis in range(3):
            sums[v, axis] /= counts[v]
    return sums, first


def voxel_downsample_classes(
    points: FloatArray,
    labels: IntArray,
    classes: tuple[int, ...],
    leaf: float,
) -> tuple[Cloud, npt.NDArray[np.uint8], npt.NDArray[np.intp]]:
    """Voxels formed per class in one pass: a voxel never mixes classes.

    ``points`` (..., 3) and ``labels`` (...) of the same shape. Returns the centroids (the voxels of
    ``classes[0]`` first, then ``classes[1]``, ...; each class in the order of :func:`voxel_downsample`),
    the label of each voxel, and the voxel of every input point (-1 for points of other labels), with
    the shape of ``labels``.
    """
    lab = np.asarray(labels).reshape(-1)
    pts = np.asarray(points, np.float64).reshape(-1, 3)
    rank = np.full(256 if lab.dtype == np.uint8 else int(lab.max(initial=0)) + 1, -1, np.int64)
    for i, c in enumerate(classes):
        if 0 <= c < rank.size:
            rank[c] = i
    point_rank = rank[lab] if lab.size else np.zeros(0, np.int64)
    chosen = np.flatnonzero(point_rank >= 0)
    pixel_voxel = np.full(lab.shape, -1, np.intp)
    if chosen.size == 0:
        return np.zeros((0, 3)), np.zeros(0, np.uint8), pixel_voxel.reshape(np.shape(labels))
    inverse, counts = group_cells(_class_cells(pts, point_rank, chosen, float(leaf)))
    cents, first = _centroids(pts, chosen, inverse, counts)
    voxel_labels = np.asarray(classes, np.uint8)[point_rank[chosen][first]]
    pixel_voxel[chosen] = inverse
    return cents, voxel_labels, pixel_voxel.reshape(np.shape(labels))

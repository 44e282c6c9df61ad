"""Statistical outlier removal (section 3.2.4).

For each point the mean distance to its k nearest neighbours is computed; points whose mean lies above
mean + std_multiplier * std of all those means are removed. The query point itself is not counted
among its neighbours (as PCL's StatisticalOutlierRemoval; Open3D's ``remove_statistical_outlier``
counts the point itself as its first neighbour at distance 0, so its means are (k-1)/k of PCL's for
the same k). The standard deviation is the sample one (n - 1), as PCL.

The neighbours are found by a sweep over the points sorted by x: from each point outwards in x order,
until the x gap alone exceeds the k-th smallest distance so far. The distances are those of scipy's
k-d tree bit for bit (the squared differences summed x, y, z from zero, then the square root), sorted
the same way, so the means and the mask are its own; on a frame's few hundred voxels the sweep takes a
fraction of the tree's query, whose per-point cost (a heap of k per query) dominates at that size.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from numba import njit

import tofnav_cli.core.compiled  # noqa: F401  (a compilation at run time says so)
from tofnav_cli.core.arrays import FloatArray


@njit(cache=True, nogil=True)
def _insert(best: npt.NDArray[np.float64], filled: int, squared: float) -> int:
    """Put ``squared`` into the ascending ``best`` (``filled`` of its slots used); the slots used now."""
    size = best.size
    if filled == size:
        if squared >= best[size - 1]:
            return filled
        j = size - 1
    else:
        j = filled
        filled += 1
    while j > 0 and best[j - 1] > squared:
        best[j] = best[j - 1]
        j -= 1
    best[j] = squared
    return filled


@njit(cache=True, nogil=True)
def _grid_distances(
    pts: npt.NDArray[np.float64],
    cell_of: npt.NDArray[np.intp],
    dims: npt.NDArray[np.intp],
    low: npt.NDArray[np.float64],
    cell_m: float,
    k: int,
) -> npt.NDArray[np.float64]:
    """Per point, the ascending distances to its ``k`` nearest points, itself (0) first: N x k.

    ``cell_of`` holds each point's (i, j, l) cell as one index, ``dims`` the grid's cells per axis. The
    cells around a point are visited in shells of growing Chebyshev radius r; a point outside the
    shells so far lies beyond a face of their box, so the search stops once the k-th distance is below
    the gap to the nearest such face (with a margin far above the rounding of the cell indices).
    """
    n = pts.shape[0]
    ncells = dims[0] * dims[1] * dims[2]
    start = np.zeros(ncells + 1, np.intp)
    for i in range(n):
        start[cell_of[i] + 1] += 1
    for c in range(ncells):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    members = np.empty(n, np.intp)
    for i in range(n):
        members[fill[cell_of[i]]] = i
        fill[cell_of[i]] += 1
    out = np.empty((n, k))
    best = np.empty(k)
    widest = max(dims[0], dims[1], dims[2])
    for i in range(n):
        x, y, z = pts[i, 0], pts[i, 1], pts[i, 2]
        c = cell_of[i]
        ci = c // (dims[1] * dims[2])
        cj = (c // dims[2]) % dims[1]
        cl = c % dims[2]
        filled = 0
        r = 0
        while True:
            for a in range(max(ci - r, 0), min(ci + r, dims[0] - 1) + 1):
                for b in range(max(cj - r, 0), min(cj + r, dims[1] - 1) + 1):
                    on_shell = abs(a - ci) == r or abs(b - cj) == r
                    step = 1 if on_shell else 2 * r
                    lev = cl - r
                    while lev <= cl + r:
                        if 0 <= lev < dims[2]:
                            cell = (a * dims[1] + b) * dims[2] + lev
                            for m in range(start[cell], start[cell + 1]):
                                j = members[m]
                                dx = x - pts[j, 0]
                                dy = y - pts[j, 1]
                                dz = z - pts[j, 2]
                                squared = 0.0 + dx * dx
                                squared += dy * dy
                                squared += dz * dz
                                filled = _insert(best, filled, squared)
                        lev += step if step > 0 else 1
            if r >= widest:
                break
            if filled == k:
                # the gap from the point to the nearest face of the shells' box that has cells beyond it
                bound = np.inf
                for axis, centre, size in ((0, ci, dims[0]), (1, cj, dims[1]), (2, cl, dims[2])):
                    inside = pts[i, axis] - low[axis]
                    if centre - r > 0:
                        bound = min(bound, inside - (centre - r) * cell_m)
                    if centre + r < size - 1:
                        bound = min(bound, (centre + r + 1) * cell_m - inside)
                bound = max(bound, r * cell_m) * (1.0 - 1e-9) - 1e-12
                if bound > 0.0 and best[k - 1] < bound * bound:
                    break
            r += 1
        for q in range(k):
            out[i, q] = np.sqrt(best[q])
    return out


def neighbour_distances(points: FloatArray, k: int) -> npt.NDArray[np.float64]:
    """``cKDTree(points).query(points, k=k)[0]`` (finite points, k <= N): ascending, the point itself first."""
    pts = np.ascontiguousarray(points, np.float64).reshape(-1, 3)
    n = pts.shape[0]
    if not 1 <= k <= n:
        raise ValueError(f"{k} nearest of {n} points")
    low = pts.min(axis=0)
    extent = pts.max(axis=0) - low
    # cells of about k points on a surface through the two widest extents, at most 8 cells per point
    wide = np.sort(extent)[::-1]
    cell_m = max(float(np.sqrt(wide[0] * wide[1] * k / n)) / 2.0, float(wide[0]) * 1e-6, 1e-9)
    while float(np.prod(np.floor(extent / cell_m) + 1.0)) > 8.0 * n + 64.0:
        cell_m *= 1.5
    dims = (np.floor(extent / cell_m) + 1.0).astype(np.intp)
    index = np.minimum(np.floor((pts - low) / cell_m).astype(np.intp), dims - 1)
    cell_of = np.ascontiguousarray((index[:, 0] * dims[1] + index[:, 1]) * dims[2] + index[:, 2])
    out: npt.NDArray[np.float64] = _grid_distances(pts, cell_of, dims, low, cell_m, int(k))
    return out


def statistical_outliers(points: FloatArray, neighbours: int, std_multiplier: float) -> npt.NDArray[np.bool_]:
    """Keep-mask of the points that are not statistical outliers."""
    pts = np.asarray(points, np.float64).reshape(-1, 3)
    n = pts.shape[0]
    if n <= 2:
        return np.ones(n, dtype=np.bool_)
    k = min(int(neighbours), n - 1)
    if np.isfinite(pts).all():
        dist = neighbour_distances(pts, k + 1)
    else:  # the sweep's order needs finite coordinates; the tree's answer for the others
        from scipy.spatial import cKDTree

        dist = np.asarray(cKDTree(pts).query(pts, k=k + 1)[0], np.float64)
    mean_dist = dist[:, 1:].mean(axis=1)
    mu = float(mean_dist.mean())
    sigma = float(mean_dist.std(ddof=1))
    keep: npt.NDArray[np.bool_] = mean_dist <= mu + std_multiplier * sigma
    return keep

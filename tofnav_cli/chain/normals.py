"""Normal estimation (section 3.2.5): the eigenvector of the smallest eigenvalue of the neighbourhood's
covariance (the thesis's (Q - q q^T / |k|) n = lambda n).

Two neighbourhoods:
- ``knn_normals``: the k nearest neighbours in 3D (the thesis: k = 100 on the downsampled cloud; the
  point itself is one of its k, as PCL's and Open3D's KNN searches).
- ``grid_normals``: the organized camera's pixels around each pixel, within a metric radius in 3D and a
  window whose half size shrinks with range (radius * fx / z, at most ``max_half_window_px``), on the
  full-resolution filtered cloud. No k-d tree, no smearing of small objects into the ground.
Normals are oriented towards the camera (the origin), as PCL's default viewpoint flip.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from numba import njit
from scipy.spatial import cKDTree

Normals = npt.NDArray[np.float64]


def _smallest_eigenvectors(cov: npt.NDArray[np.float64]) -> tuple[Normals, npt.NDArray[np.float64]]:
    """Unit eigenvectors of the smallest eigenvalue, and the curvature lambda0 / sum(lambda), of N 3x3."""
    if cov.shape[0] == 0:
        return np.zeros((0, 3)), np.zeros(0)
    values, vectors = np.linalg.eigh(cov)
    normals: Normals = vectors[:, :, 0]
    total = np.maximum(values.sum(axis=1), 1e-300)
    curvature: npt.NDArray[np.float64] = values[:, 0] / total
    return normals, curvature


def _orient_to_origin(points: npt.NDArray[np.float64], normals: Normals) -> Normals:
    flip = np.einsum("ij,ij->i", normals, points) > 0.0
    out: Normals = np.where(flip[:, None], -normals, normals)
    return out


def knn_normals(points: npt.NDArray[np.floating], neighbours: int) -> tuple[Normals, npt.NDArray[np.float64]]:
    """Normals (oriented to the origin) and curvature from the k nearest neighbours, N x 3."""
    pts = np.asarray(points, np.float64).reshape(-1, 3)
    n = pts.shape[0]
    if n < 3:
        return np.full((n, 3), np.nan), np.full(n, np.nan)
    k = min(int(neighbours), n)
    _, idx = cKDTree(pts).query(pts, k=k)
    nb = pts[np.asarray(idx).reshape(n, k)]
    centred = nb - nb.mean(axis=1, keepdims=True)
    cov = np.einsum("nki,nkj->nij", centred, centred) / k
    normals, curvature = _smallest_eigenvectors(cov)
    return _orient_to_origin(pts, normals), curvature


@njit(cache=True)
def _grid_moments(
    points: npt.NDArray[np.float32],
    valid: npt.NDArray[np.bool_],
    heights: npt.NDArray[np.float32],
    radius: float,
    focal: float,
    max_half: int,
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int32], npt.NDArray[np.float32]]:
    height, width = valid.shape
    cov = np.zeros((height, width, 6))
    count = np.zeros((height, width), np.int32)
    span = np.zeros((height, width), np.float32)
    r2 = radius * radius
    for r in range(height):
        for c in range(width):
            if not valid[r, c]:
                continue
            px = points[r, c, 0]
            py = points[r, c, 1]
            pz = points[r, c, 2]
            depth = max(pz, 1e-3)
            half = int(radius * focal / depth) + 1
            half = min(max(half, 1), max_half)
            n = 0
            sx = 0.0
            sy = 0.0
            sz = 0.0
            sxx = 0.0
            sxy = 0.0
            sxz = 0.0
            syy = 0.0
            syz = 0.0
            szz = 0.0
            zmin = heights[r, c]
            zmax = heights[r, c]
            for rr in range(max(0, r - half), min(height, r + half + 1)):
                for cc in range(max(0, c - half), min(width, c + half + 1)):
                    if not valid[rr, cc]:
                        continue
                    dx = points[rr, cc, 0] - px
                    dy = points[rr, cc, 1] - py
                    dz = points[rr, cc, 2] - pz
                    if dx * dx + dy * dy + dz * dz > r2:
                        continue
                    n += 1
                    sx += dx
                    sy += dy
                    sz += dz
                    sxx += dx * dx
                    sxy += dx * dy
                    sxz += dx * dz
                    syy += dy * dy
                    syz += dy * dz
                    szz += dz * dz
                    h = heights[rr, cc]
                    zmin = min(zmin, h)
                    zmax = max(zmax, h)
            count[r, c] = n
            span[r, c] = zmax - zmin
            if n > 0:
                mx = sx / n
                my = sy / n
                mz = sz / n
                cov[r, c, 0] = sxx / n - mx * mx
                cov[r, c, 1] = sxy / n - mx * my
                cov[r, c, 2] = sxz / n - mx * mz
                cov[r, c, 3] = syy / n - my * my
                cov[r, c, 4] = syz / n - my * mz
                cov[r, c, 5] = szz / n - mz * mz
    return cov, count, span


def grid_normals(
    points: npt.NDArray[np.float32],
    valid: npt.NDArray[np.bool_],
    heights: npt.NDArray[np.float32],
    focal_px: float,
    radius_m: float,
    max_half_window_px: int,
    min_neighbours: int,
) -> tuple[Normals, npt.NDArray[np.bool_], npt.NDArray[np.float32]]:
    """H x W x 3 normals (camera frame, oriented to the camera; NaN without enough neighbours), the
    mask of pixels with a normal, and the height span (max - min of ``heights``) of each neighbourhood."""
    pts = np.ascontiguousarray(np.where(valid[..., None], points, 0.0), dtype=np.float32)
    cov6, count, span = _grid_moments(
        pts,
        np.ascontiguousarray(valid),
        np.ascontiguousarray(heights, dtype=np.float32),
        float(radius_m),
        float(focal_px),
        int(max_half_window_px),
    )
    has = valid & (count >= max(3, min_neighbours))
    c = cov6[has]
    cov = np.empty((c.shape[0], 3, 3))
    cov[:, 0, 0], cov[:, 0, 1], cov[:, 0, 2] = c[:, 0], c[:, 1], c[:, 2]
    cov[:, 1, 0], cov[:, 1, 1], cov[:, 1, 2] = c[:, 1], c[:, 3], c[:, 4]
    cov[:, 2, 0], cov[:, 2, 1], cov[:, 2, 2] = c[:, 2], c[:, 4], c[:, 5]
    vec, _ = _smallest_eigenvectors(cov)
    out = np.full(points.shape, np.nan, dtype=np.float64)
    out[has] = _orient_to_origin(pts[has].astype(np.float64), vec)
    return out, has, span

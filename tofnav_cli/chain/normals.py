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

from tofnav_cli.core.compiled import prange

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


@njit(cache=True, nogil=True)
def _smallest_eigenvector3(
    a00: float, a01: float, a02: float, a11: float, a12: float, a22: float
) -> tuple[float, float, float]:
    """Unit eigenvector of the smallest eigenvalue of a symmetric 3x3 matrix (cyclic Jacobi rotations)."""
    v00, v01, v02 = 1.0, 0.0, 0.0
    v10, v11, v12 = 0.0, 1.0, 0.0
    v20, v21, v22 = 0.0, 0.0, 1.0
    scale = abs(a00) + abs(a11) + abs(a22) + abs(a01) + abs(a02) + abs(a12)
    if scale == 0.0:
        return 1.0, 0.0, 0.0
    for _sweep in range(32):
        off = abs(a01) + abs(a02) + abs(a12)
        if off <= 1e-300 or off <= 1e-17 * scale:
            break
        for pair in range(3):
            if pair == 0:
                apq, app, aqq = a01, a00, a11
            elif pair == 1:
                apq, app, aqq = a02, a00, a22
            else:
                apq, app, aqq = a12, a11, a22
            if apq == 0.0:
                continue
            theta = (aqq - app) / (2.0 * apq)
            t = 1.0 / (abs(theta) + np.sqrt(theta * theta + 1.0))
            if theta < 0.0:
                t = -t
            c = 1.0 / np.sqrt(t * t + 1.0)
            s = t * c
            if pair == 0:  # rotate rows / columns 0, 1
                a00, a11, a01 = app - t * apq, aqq + t * apq, 0.0
                a02, a12 = c * a02 - s * a12, s * a02 + c * a12
                v00, v01 = c * v00 - s * v01, s * v00 + c * v01
                v10, v11 = c * v10 - s * v11, s * v10 + c * v11
                v20, v21 = c * v20 - s * v21, s * v20 + c * v21
            elif pair == 1:  # rows / columns 0, 2
                a00, a22, a02 = app - t * apq, aqq + t * apq, 0.0
                a01, a12 = c * a01 - s * a12, s * a01 + c * a12
                v00, v02 = c * v00 - s * v02, s * v00 + c * v02
                v10, v12 = c * v10 - s * v12, s * v10 + c * v12
                v20, v22 = c * v20 - s * v22, s * v20 + c * v22
            else:  # rows / columns 1, 2
                a11, a22, a12 = app - t * apq, aqq + t * apq, 0.0
                a01, a02 = c * a01 - s * a02, s * a01 + c * a02
                v01, v02 = c * v01 - s * v02, s * v01 + c * v02
                v11, v12 = c * v11 - s * v12, s * v11 + c * v12
                v21, v22 = c * v21 - s * v22, s * v21 + c * v22
    if a00 <= a11 and a00 <= a22:
        x, y, z = v00, v10, v20
    elif a11 <= a22:
        x, y, z = v01, v11, v21
    else:
        x, y, z = v02, v12, v22
    norm = np.sqrt(x * x + y * y + z * z)
    return x / norm, y / norm, z / norm


@njit(cache=True, nogil=True, parallel=True)
def _grid_kernel(
    points: npt.NDArray[np.float32],
    valid: npt.NDArray[np.bool_],
    heights: npt.NDArray[np.float32],
    radius: float,
    focal: float,
    max_half: int,
    min_count: int,
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.bool_], npt.NDArray[np.float32]]:
    """Per pixel: the neighbourhood's covariance (centred on the pixel), its smallest eigenvector oriented
    to the camera, and the height span; one pass, no temporaries per pixel."""
    height, width = valid.shape
    out = np.full((height, width, 3), np.nan)
    has = np.zeros((height, width), np.bool_)
    span = np.zeros((height, width), np.float32)
    r2 = radius * radius
    for r in prange(height):  # rows are independent: every pixel writes only its own outputs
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
            span[r, c] = zmax - zmin
            if n < min_count:
                continue
            mx = sx / n
            my = sy / n
            mz = sz / n
            x, y, z = _smallest_eigenvector3(
                sxx / n - mx * mx,
                sxy / n - mx * my,
                sxz / n - mx * mz,
                syy / n - my * my,
                syz / n - my * mz,
                szz / n - mz * mz,
            )
            if x * px + y * py + z * pz > 0.0:
                x, y, z = -x, -y, -z
            out[r, c, 0] = x
            out[r, c, 1] = y
            out[r, c, 2] = z
            has[r, c] = True
    return out, has, span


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
    return _grid_kernel(
        np.ascontiguousarray(points, dtype=np.float32),
        np.ascontiguousarray(valid),
        np.ascontiguousarray(heights, dtype=np.float32),
        float(radius_m),
        float(focal_px),
        int(max_half_window_px),
        max(3, int(min_neighbours)),
    )

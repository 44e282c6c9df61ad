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
def _jacobi_smallest_eigenvector3(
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


# Eigenvalue gap (lambda1 - lambda0) below which the closed form hands over to the Jacobi rotations, as a
# fraction of the spread lambda2 - lambda0: the cross products of A - lambda0 I lose their direction when
# the two smallest eigenvalues meet (a line of points, an isotropic blob).
_CLOSE_GAP = 1e-3


@njit(cache=True, nogil=True)
def _smallest_eigenvector3(
    a00: float, a01: float, a02: float, a11: float, a12: float, a22: float
) -> tuple[float, float, float]:
    """Unit eigenvector of the smallest eigenvalue of a symmetric 3x3 matrix: the eigenvalues in closed
    form (trigonometric solution of the characteristic cubic), the vector as the largest cross product of
    two rows of A - lambda0 I; Jacobi rotations when the two smallest eigenvalues nearly coincide."""
    q = (a00 + a11 + a22) / 3.0
    b00 = a00 - q
    b11 = a11 - q
    b22 = a22 - q
    off2 = a01 * a01 + a02 * a02 + a12 * a12
    p2 = b00 * b00 + b11 * b11 + b22 * b22 + 2.0 * off2
    if not p2 > 0.0:  # a multiple of the identity (or NaN): no preferred direction
        return _jacobi_smallest_eigenvector3(a00, a01, a02, a11, a12, a22)
    p = np.sqrt(p2 / 6.0)
    inv = 1.0 / p
    c00 = b00 * inv
    c11 = b11 * inv
    c22 = b22 * inv
    c01 = a01 * inv
    c02 = a02 * inv
    c12 = a12 * inv
    half_det = 0.5 * (c00 * (c11 * c22 - c12 * c12) - c01 * (c01 * c22 - c12 * c02) + c02 * (c01 * c12 - c11 * c02))
    half_det = min(max(half_det, -1.0), 1.0)
    phi = np.arccos(half_det) / 3.0  # in [0, pi / 3]
    cos_phi = np.cos(phi)
    sin_phi = np.sqrt(max(1.0 - cos_phi * cos_phi, 0.0))
    lam2 = q + 2.0 * p * cos_phi
    lam0 = q - p * (cos_phi + np.sqrt(3.0) * sin_phi)  # q + 2 p cos(phi + 2 pi / 3)
    lam1 = 3.0 * q - lam2 - lam0
    if not lam1 - lam0 > _CLOSE_GAP * (lam2 - lam0):
        return _jacobi_smallest_eigenvector3(a00, a01, a02, a11, a12, a22)
    m00 = a00 - lam0
    m11 = a11 - lam0
    m22 = a22 - lam0
    # rows of A - lambda0 I: (m00 a01 a02), (a01 m11 a12), (a02 a12 m22); v0 is orthogonal to all three
    x01 = a01 * a12 - a02 * m11
    y01 = a02 * a01 - m00 * a12
    z01 = m00 * m11 - a01 * a01
    x02 = a01 * m22 - a02 * a12
    y02 = a02 * a02 - m00 * m22
    z02 = m00 * a12 - a01 * a02
    x12 = m11 * m22 - a12 * a12
    y12 = a12 * a02 - a01 * m22
    z12 = a01 * a12 - m11 * a02
    n01 = x01 * x01 + y01 * y01 + z01 * z01
    n02 = x02 * x02 + y02 * y02 + z02 * z02
    n12 = x12 * x12 + y12 * y12 + z12 * z12
    if n01 >= n02 and n01 >= n12:
        x, y, z, n = x01, y01, z01, n01
    elif n02 >= n12:
        x, y, z, n = x02, y02, z02, n02
    else:
        x, y, z, n = x12, y12, z12, n12
    if not n > 0.0:
        return _jacobi_smallest_eigenvector3(a00, a01, a02, a11, a12, a22)
    inv_norm = 1.0 / np.sqrt(n)
    return x * inv_norm, y * inv_norm, z * inv_norm


@njit(cache=True, nogil=True, parallel=True)
def _grid_kernel(
    xs: npt.NDArray[np.float32],
    ys: npt.NDArray[np.float32],
    zs: npt.NDArray[np.float32],
    heights: npt.NDArray[np.float32],
    radius: float,
    focal: float,
    max_half: int,
    min_count: int,
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.bool_], npt.NDArray[np.float32]]:
    """Per pixel: the neighbourhood's covariance (centred on the pixel), its smallest eigenvector oriented
    to the camera, and the height span.

    ``xs``, ``ys``, ``zs`` and ``heights`` are H x W planes padded by ``max_half`` pixels on every side;
    an invalid or padding pixel has NaN coordinates, which fail the radius test. Each row accumulates the
    sums of all its columns at once, one window offset after the other, with branch-free masks (inside the
    metric radius, offset inside the pixel's own window) and few arrays per loop, so that the column loops
    vectorise. The deltas to the pixel (at most the radius) and their products are summed in float32: at
    most (2 * max_half + 1)^2 terms, the count exact."""
    m = max(max_half, 0)
    height = xs.shape[0] - 2 * m
    width = xs.shape[1] - 2 * m
    out = np.full((height, width, 3), np.nan)
    has = np.zeros((height, width), np.bool_)
    span = np.zeros((height, width), np.float32)
    r2 = np.float32(radius * radius)
    for r in prange(height):  # rows are independent: every pixel writes only its own outputs
        xr = xs[r + m, m : m + width]
        yr = ys[r + m, m : m + width]
        zr = zs[r + m, m : m + width]
        halves = np.empty(width, np.int32)  # -1: no window (invalid pixel)
        any_valid = False
        for c in range(width):
            if np.isnan(xr[c]):
                halves[c] = -1
            else:
                depth = max(zr[c], 1e-3)
                halves[c] = min(max(int(radius * focal / depth) + 1, 1), max_half)
                any_valid = True
        if not any_valid:
            continue  # no window in the row: its outputs keep their initial values
        n = np.zeros(width, np.float32)
        sx = np.zeros(width, np.float32)
        sy = np.zeros(width, np.float32)
        sz = np.zeros(width, np.float32)
        sxx = np.zeros(width, np.float32)
        sxy = np.zeros(width, np.float32)
        sxz = np.zeros(width, np.float32)
        syy = np.zeros(width, np.float32)
        syz = np.zeros(width, np.float32)
        szz = np.zeros(width, np.float32)
        hmin = heights[r + m, m : m + width].copy()
        hmax = hmin.copy()
        tx = np.empty(width, np.float32)  # the masked deltas of one offset
        ty = np.empty(width, np.float32)
        tz = np.empty(width, np.float32)
        tw = np.empty(width, np.float32)
        for i in range(2 * m + 1):
            rr = r + i
            reach_r = abs(i - m)
            for j in range(2 * m + 1):
                reach = np.int32(max(reach_r, abs(j - m)))  # int32 as the halves: no widening per column
                xn = xs[rr, j : j + width]
                yn = ys[rr, j : j + width]
                zn = zs[rr, j : j + width]
                hn = heights[rr, j : j + width]
                # two loops: one loop over all of these arrays would need more runtime alias checks than
                # the vectoriser accepts
                for c in range(width):
                    dx = xn[c] - xr[c]
                    dy = yn[c] - yr[c]
                    dz = zn[c] - zr[c]
                    inside = (dx * dx + dy * dy + dz * dz <= r2) & (halves[c] >= reach)
                    tx[c] = dx if inside else np.float32(0.0)
                    ty[c] = dy if inside else np.float32(0.0)
                    tz[c] = dz if inside else np.float32(0.0)
                    tw[c] = np.float32(1.0) if inside else np.float32(0.0)
                    # the extremes stored on every column (min or max with themselves where outside):
                    # a store only where inside became a masked store, several times slower
                    lo = hmin[c]
                    hi = hmax[c]
                    h = hn[c]
                    hmin[c] = min(lo, h if inside else lo)
                    hmax[c] = max(hi, h if inside else hi)
                for c in range(width):
                    dx = tx[c]
                    dy = ty[c]
                    dz = tz[c]
                    n[c] += tw[c]
                    sx[c] += dx
                    sy[c] += dy
                    sz[c] += dz
                    sxx[c] += dx * dx
                    sxy[c] += dx * dy
                    sxz[c] += dx * dz
                    syy[c] += dy * dy
                    syz[c] += dy * dz
                    szz[c] += dz * dz
        for c in range(width):
            if halves[c] < 0:
                continue
            span[r, c] = hmax[c] - hmin[c]
            if n[c] < min_count:
                continue
            inv_k = 1.0 / np.float64(n[c])
            mx = np.float64(sx[c]) * inv_k
            my = np.float64(sy[c]) * inv_k
            mz = np.float64(sz[c]) * inv_k
            x, y, z = _smallest_eigenvector3(
                np.float64(sxx[c]) * inv_k - mx * mx,
                np.float64(sxy[c]) * inv_k - mx * my,
                np.float64(sxz[c]) * inv_k - mx * mz,
                np.float64(syy[c]) * inv_k - my * my,
                np.float64(syz[c]) * inv_k - my * mz,
                np.float64(szz[c]) * inv_k - mz * mz,
            )
            if x * xr[c] + y * yr[c] + z * zr[c] > 0.0:
                x, y, z = -x, -y, -z
            out[r, c, 0] = x
            out[r, c, 1] = y
            out[r, c, 2] = z
            has[r, c] = True
    return out, has, span


@njit(cache=True, nogil=True)
def _padded_planes(
    points: npt.NDArray[np.float32],
    valid: npt.NDArray[np.bool_],
    heights: npt.NDArray[np.float32],
    pad: int,
) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.float32], npt.NDArray[np.float32], npt.NDArray[np.float32]]:
    """The x, y, z and height planes with ``pad`` pixels around; NaN coordinates where invalid or not
    finite and in the padding, heights 0 there."""
    height, width = valid.shape
    xs = np.full((height + 2 * pad, width + 2 * pad), np.nan, np.float32)
    ys = xs.copy()
    zs = xs.copy()
    hs = np.zeros_like(xs)
    for r in range(height):  # a copy: faster on one thread than a parallel region's start and join
        for c in range(width):
            x = points[r, c, 0]
            y = points[r, c, 1]
            z = points[r, c, 2]
            hs[r + pad, c + pad] = heights[r, c]
            if valid[r, c] and np.isfinite(x) and np.isfinite(y) and np.isfinite(z):
                xs[r + pad, c + pad] = x
                ys[r + pad, c + pad] = y
                zs[r + pad, c + pad] = z
    return xs, ys, zs, hs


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
    max_half = int(max_half_window_px)
    xs, ys, zs, hs = _padded_planes(
        np.ascontiguousarray(points, dtype=np.float32),
        np.ascontiguousarray(valid, dtype=np.bool_),
        np.ascontiguousarray(heights, dtype=np.float32),
        max(max_half, 0),
    )
    return _grid_kernel(xs, ys, zs, hs, float(radius_m), float(focal_px), max_half, max(3, int(min_neighbours)))

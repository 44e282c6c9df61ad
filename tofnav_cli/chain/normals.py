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


# Window columns accumulated per pass over the sums: a literal, so that the loop over these offsets unrolls
# inside the column loop and the running sums stay in registers for all of them.
_BLOCK = 9
# Columns of a row whose sums share one work array: a literal row stride, so that the vectoriser sees the
# twelve sums apart without run-time overlap checks.
_CHUNK = 256
_SUMS = 12  # count, x, y, z, xx, xy, xz, yy, yz, zz, lowest and highest height


@njit(cache=True, nogil=True, inline="always")
def _reach(reach_row: int, j: int, m: int) -> np.int32:
    """The window half size an offset needs (Chebyshev distance); offsets past the window never count."""
    if j > 2 * m:
        return np.int32(1 << 30)
    return np.int32(max(reach_row, abs(j - m)))


F32 = np.float32
Sums = tuple[F32, F32, F32, F32, F32, F32, F32, F32, F32, F32, F32, F32]


@njit(cache=True, nogil=True, inline="always")
def _add_offset(
    t: Sums,
    xs: npt.NDArray[np.float32],
    ys: npt.NDArray[np.float32],
    zs: npt.NDArray[np.float32],
    hs: npt.NDArray[np.float32],
    col: int,
    x0: float,
    y0: float,
    z0: float,
    use: bool,
    r2: np.float32,
) -> Sums:
    """The sums with one neighbour added: its deltas to the pixel and their products where it lies within
    the radius and ``use`` (the offset inside the pixel's window), the extremes of its height. ``xs`` ...
    ``hs`` are the neighbours' row of the four planes, ``col`` a column in it that is not negative (a column
    loop's index plus a literal, so the index needs no wrap-around and the loads stay contiguous)."""
    dx = xs[col] - x0
    dy = ys[col] - y0
    dz = zs[col] - z0
    inside = (dx * dx + dy * dy + dz * dz <= r2) & use
    zero = np.float32(0.0)
    dx = dx if inside else zero
    dy = dy if inside else zero
    dz = dz if inside else zero
    h = hs[col]
    return (
        t[0] + (np.float32(1.0) if inside else zero),
        t[1] + dx,
        t[2] + dy,
        t[3] + dz,
        t[4] + dx * dx,
        t[5] + dx * dy,
        t[6] + dx * dz,
        t[7] + dy * dy,
        t[8] + dy * dz,
        t[9] + dz * dz,
        min(t[10], h if inside else t[10]),
        max(t[11], h if inside else t[11]),
    )


@njit(cache=True, nogil=True, parallel=True)
def _grid_kernel(
    planes: npt.NDArray[np.float32],
    halves: npt.NDArray[np.int32],
    radius: float,
    max_half: int,
    min_count: int,
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.bool_], npt.NDArray[np.float32]]:
    """Per pixel: the neighbourhood's covariance (centred on the pixel), its smallest eigenvector oriented
    to the camera, and the height span.

    ``halves`` (H x W) is each pixel's window half size, -1 where invalid; ``planes`` its x, y, z and
    height planes (4 x H' x W') padded by ``max_half`` pixels above, below and left and wide enough on the
    right for whole blocks of ``_BLOCK`` columns; an invalid or padding pixel has NaN coordinates, which
    fail the radius test. The sums are updated one window row and one block of columns at a time, every
    pixel's offsets in row-major window order, with branch-free masks (inside the metric radius, offset
    inside the pixel's own window). The deltas to the pixel (at most the radius) and their products are
    summed in float32: at most (2 * max_half + 1)^2 terms, the count exact."""
    m = max(max_half, 0)
    height, width = halves.shape
    blocks = (2 * m + _BLOCK) // _BLOCK
    out = np.full((height, width, 3), np.nan)
    has = np.zeros((height, width), np.bool_)
    span = np.zeros((height, width), np.float32)
    r2 = np.float32(radius * radius)
    zero = np.float32(0.0)
    for r in prange(height):  # rows are independent: every pixel writes only its own outputs
        any_valid = False
        for c in range(width):
            any_valid |= halves[r, c] >= 0
        if not any_valid:
            continue  # no window in the row: its outputs keep their initial values
        acc = np.empty(_SUMS * _CHUNK, np.float32)
        for c0 in range(0, width, _CHUNK):
            cols = min(_CHUNK, width - c0)
            cx = planes[0, r + m, m + c0 :]
            cy = planes[1, r + m, m + c0 :]
            cz = planes[2, r + m, m + c0 :]
            own = halves[r, c0:]
            for c in range(cols):
                for s in range(10):
                    acc[s * _CHUNK + c] = zero
                acc[10 * _CHUNK + c] = planes[3, r + m, m + c0 + c]
                acc[11 * _CHUNK + c] = planes[3, r + m, m + c0 + c]
            for i in range(2 * m + 1):
                rr = r + i
                reach_row = abs(i - m)
                for b in range(blocks):
                    j0 = c0 + b * _BLOCK
                    e0 = _reach(reach_row, b * _BLOCK, m)
                    e1 = _reach(reach_row, b * _BLOCK + 1, m)
                    e2 = _reach(reach_row, b * _BLOCK + 2, m)
                    e3 = _reach(reach_row, b * _BLOCK + 3, m)
                    e4 = _reach(reach_row, b * _BLOCK + 4, m)
                    e5 = _reach(reach_row, b * _BLOCK + 5, m)
                    e6 = _reach(reach_row, b * _BLOCK + 6, m)
                    e7 = _reach(reach_row, b * _BLOCK + 7, m)
                    e8 = _reach(reach_row, b * _BLOCK + 8, m)
                    nx = planes[0, rr, j0:]  # one contiguous row per plane: the loads vectorise
                    ny = planes[1, rr, j0:]
                    nz = planes[2, rr, j0:]
                    nh = planes[3, rr, j0:]
                    for c in range(cols):
                        x0 = cx[c]
                        y0 = cy[c]
                        z0 = cz[c]
                        half = own[c]
                        t = (
                            acc[c],
                            acc[_CHUNK + c],
                            acc[2 * _CHUNK + c],
                            acc[3 * _CHUNK + c],
                            acc[4 * _CHUNK + c],
                            acc[5 * _CHUNK + c],
                            acc[6 * _CHUNK + c],
                            acc[7 * _CHUNK + c],
                            acc[8 * _CHUNK + c],
                            acc[9 * _CHUNK + c],
                            acc[10 * _CHUNK + c],
                            acc[11 * _CHUNK + c],
                        )
                        # written out: LLVM does not unroll a loop over these offsets before vectorising
                        t = _add_offset(t, nx, ny, nz, nh, c, x0, y0, z0, half >= e0, r2)
                        t = _add_offset(t, nx, ny, nz, nh, c + 1, x0, y0, z0, half >= e1, r2)
                        t = _add_offset(t, nx, ny, nz, nh, c + 2, x0, y0, z0, half >= e2, r2)
                        t = _add_offset(t, nx, ny, nz, nh, c + 3, x0, y0, z0, half >= e3, r2)
                        t = _add_offset(t, nx, ny, nz, nh, c + 4, x0, y0, z0, half >= e4, r2)
                        t = _add_offset(t, nx, ny, nz, nh, c + 5, x0, y0, z0, half >= e5, r2)
                        t = _add_offset(t, nx, ny, nz, nh, c + 6, x0, y0, z0, half >= e6, r2)
                        t = _add_offset(t, nx, ny, nz, nh, c + 7, x0, y0, z0, half >= e7, r2)
                        t = _add_offset(t, nx, ny, nz, nh, c + 8, x0, y0, z0, half >= e8, r2)
                        for s in range(_SUMS):
                            acc[s * _CHUNK + c] = t[s]
            for c in range(cols):
                col = c0 + c
                if halves[r, col] < 0:
                    continue
                span[r, col] = acc[11 * _CHUNK + c] - acc[10 * _CHUNK + c]
                count = acc[c]
                if count < min_count:
                    continue
                inv_k = 1.0 / np.float64(count)
                mx = np.float64(acc[_CHUNK + c]) * inv_k
                my = np.float64(acc[2 * _CHUNK + c]) * inv_k
                mz = np.float64(acc[3 * _CHUNK + c]) * inv_k
                x, y, z = _smallest_eigenvector3(
                    np.float64(acc[4 * _CHUNK + c]) * inv_k - mx * mx,
                    np.float64(acc[5 * _CHUNK + c]) * inv_k - mx * my,
                    np.float64(acc[6 * _CHUNK + c]) * inv_k - mx * mz,
                    np.float64(acc[7 * _CHUNK + c]) * inv_k - my * my,
                    np.float64(acc[8 * _CHUNK + c]) * inv_k - my * mz,
                    np.float64(acc[9 * _CHUNK + c]) * inv_k - mz * mz,
                )
                px = planes[0, r + m, m + col]
                py = planes[1, r + m, m + col]
                pz = planes[2, r + m, m + col]
                if x * px + y * py + z * pz > 0.0:
                    x, y, z = -x, -y, -z
                out[r, col, 0] = x
                out[r, col, 1] = y
                out[r, col, 2] = z
                has[r, col] = True
    return out, has, span


@njit(cache=True, nogil=True)
def _padded_planes(
    points: npt.NDArray[np.float32],
    valid: npt.NDArray[np.bool_],
    heights: npt.NDArray[np.float32],
    pad: int,
    radius: float,
    focal: float,
) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.int32]]:
    """The x, y, z and height planes (4 x H' x W') with ``pad`` pixels above, below and left and whole
    blocks of window columns on the right; NaN coordinates where invalid or not finite and in the padding,
    heights 0 there. And each pixel's window half size, radius * focal / depth + 1 within [1, pad], -1
    where invalid."""
    height, width = valid.shape
    right = (2 * pad + _BLOCK) // _BLOCK * _BLOCK - 1 - pad
    planes = np.full((4, height + 2 * pad, width + pad + right), np.nan, np.float32)
    planes[3] = 0.0
    halves = np.full((height, width), -1, np.int32)
    for r in range(height):  # a copy: faster on one thread than a parallel region's start and join
        for c in range(width):
            x = points[r, c, 0]
            y = points[r, c, 1]
            z = points[r, c, 2]
            planes[3, r + pad, c + pad] = heights[r, c]
            if valid[r, c] and np.isfinite(x) and np.isfinite(y) and np.isfinite(z):
                planes[0, r + pad, c + pad] = x
                planes[1, r + pad, c + pad] = y
                planes[2, r + pad, c + pad] = z
                depth = max(z, 1e-3)
                halves[r, c] = min(max(int(radius * focal / depth) + 1, 1), pad)
    return planes, halves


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
    planes, halves = _padded_planes(
        np.ascontiguousarray(points, dtype=np.float32),
        np.ascontiguousarray(valid, dtype=np.bool_),
        np.ascontiguousarray(heights, dtype=np.float32),
        max(max_half, 0),
        float(radius_m),
        float(focal_px),
    )
    return _grid_kernel(planes, halves, float(radius_m), max_half, max(3, int(min_neighbours)))

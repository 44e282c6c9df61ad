"""The grid normal kernel against the definition, and its closed-form eigenvector against numpy's eigh."""

import numpy as np
import numpy.typing as npt
import pytest

from tests.chain.scenes import Box, Pit, Scene, make_frame, pose, thesis_camera
from tofnav_cli.chain.normals import _smallest_eigenvector3, grid_normals

Arrays = tuple[npt.NDArray[np.float64], npt.NDArray[np.bool_], npt.NDArray[np.float32]]


def _reference(
    points: npt.NDArray[np.float32],
    valid: npt.NDArray[np.bool_],
    heights: npt.NDArray[np.float32],
    focal: float,
    radius: float,
    max_half: int,
    min_count: int,
) -> Arrays:
    """The neighbourhood by its definition, one pixel at a time: the window of half size
    radius * focal / depth + 1 (at least 1, at most max_half) clipped to the image, valid neighbours within
    the radius in 3D; the covariance's smallest eigenvector from eigh, turned towards the camera."""
    rows, cols = valid.shape
    normals = np.full((rows, cols, 3), np.nan)
    has = np.zeros((rows, cols), bool)
    span = np.zeros((rows, cols), np.float32)
    pts = points.astype(np.float64)
    for r in range(rows):
        for c in range(cols):
            if not valid[r, c]:
                continue
            half = min(max(int(radius * focal / max(float(points[r, c, 2]), 1e-3)) + 1, 1), max_half)
            window = (slice(max(0, r - half), r + half + 1), slice(max(0, c - half), c + half + 1))
            near = pts[window][valid[window]]
            h = heights[window][valid[window]]
            inside = np.linalg.norm(near - pts[r, c], axis=1) <= radius
            span[r, c] = h[inside].max() - h[inside].min()
            if inside.sum() < min_count:
                continue
            _, vectors = np.linalg.eigh(np.cov(near[inside].T, bias=True))
            n = vectors[:, 0]
            normals[r, c] = -n if n @ pts[r, c] > 0.0 else n
            has[r, c] = True
    return normals, has, span


def _scene_cloud(seed: int) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.bool_], npt.NDArray[np.float32], float]:
    """A noisy organized frame of ground, a box (a step with edges) and a pit, with holes in the returns."""
    scene = Scene(boxes=[Box((1.6, -0.3, 0.0), (2.0, 0.2, 0.15))], pits=[Pit((1.0, 0.3), (1.4, 0.8), 0.3)])
    camera = thesis_camera(0.25)
    frame, _, hit = make_frame(scene, pose(0.0, 0.0, 0.0), noise_seed=seed, camera=camera)
    rng = np.random.default_rng(seed)
    valid = frame.valid & (rng.random(frame.valid.shape) > 0.1)
    valid[20:24, 10:16] = False
    points = np.where(valid[..., None], frame.points, np.nan).astype(np.float32)
    heights = np.where(valid, hit[..., 2], 0.0).astype(np.float32)
    return points, valid, heights, 0.5 * (camera.fx + camera.fy)


def _angle(a: npt.NDArray[np.float64], b: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    cos = np.clip(np.einsum("...i,...i->...", a, b), -1.0, 1.0)
    return np.arccos(cos)


@pytest.mark.parametrize(("radius", "max_half", "min_count"), [(0.06, 4, 6), (0.1, 2, 4), (0.04, 3, 3)])
def test_grid_normals_follow_the_definition(radius: float, max_half: int, min_count: int) -> None:
    points, valid, heights, focal = _scene_cloud(3)
    normals, has, span = grid_normals(points, valid, heights, focal, radius, max_half, min_count)
    ref_normals, ref_has, ref_span = _reference(points, valid, heights, focal, radius, max_half, min_count)
    assert np.array_equal(has, ref_has)
    assert has.sum() > 0.5 * valid.sum()
    assert np.isnan(normals[~has]).all()
    assert _angle(normals[has], ref_normals[has]).max() < 1e-4
    assert np.array_equal(span, ref_span)
    assert span.max() > 0.5 * radius  # the box's step and the pit's rim are inside some neighbourhoods


def test_grid_normals_without_a_window_or_with_nothing_valid() -> None:
    points, valid, heights, focal = _scene_cloud(4)
    _, has, span = grid_normals(points, valid, heights, focal, 0.06, 0, 3)
    assert not has.any()  # the pixel alone is not enough
    assert not span.any()
    normals, has, span = grid_normals(points, np.zeros_like(valid), heights, focal, 0.06, 4, 3)
    assert not has.any() and not span.any() and np.isnan(normals).all()


def test_a_valid_pixel_without_finite_coordinates_counts_as_invalid() -> None:
    points, _, heights, focal = _scene_cloud(5)
    points[30, 30, 1] = np.nan
    finite = np.isfinite(points).all(axis=-1)
    normals, has, span = grid_normals(points, np.ones_like(finite), heights, focal, 0.06, 4, 6)
    ref_normals, ref_has, ref_span = _reference(points, finite, heights, focal, 0.06, 4, 6)
    assert np.array_equal(has, ref_has)
    assert not has[30, 30]
    assert _angle(normals[has], ref_normals[has]).max() < 1e-4
    assert np.array_equal(span, ref_span)


def _psd(values: tuple[float, float, float], rng: np.random.Generator) -> npt.NDArray[np.float64]:
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    out: npt.NDArray[np.float64] = (q * np.asarray(values)) @ q.T
    return out


def _spectra() -> list[tuple[float, float, float]]:
    rng = np.random.default_rng(11)
    spectra: list[tuple[float, float, float]] = [
        (0.0, 0.0, 0.0),  # zero
        (2.0, 2.0, 2.0),  # a multiple of the identity
        (0.0, 0.0, 1.0),  # rank 1
        (0.0, 1.0, 1.0),  # rank 2, the two largest equal
        (0.0, 1.0, 3.0),  # rank 2
        (1.0, 1.0, 3.0),  # the two smallest equal
        (1.0, 3.0, 3.0),  # the two largest equal
        (1e-12, 1e-4, 1e-4),  # a fine plane
        (1.0, 1.0 + 1e-3, 2.0),  # at the closed form's limit
        (1.0, 1.0 + 1e-6, 2.0),  # nearly coincident
        (1e-8, 2e-8, 5e-8),  # tiny
        (1e6, 2e6, 9e6),  # large
    ]
    spectra += [tuple(float(v) for v in np.sort(rng.exponential(size=3))) for _ in range(200)]
    return spectra


def test_closed_form_eigenvector_is_a_unit_eigenvector_of_the_smallest_eigenvalue() -> None:
    rng = np.random.default_rng(7)
    for values in _spectra():
        for _ in range(5):
            a = _psd(values, rng)
            lam, _ = np.linalg.eigh(a)
            v = np.asarray(_smallest_eigenvector3(a[0, 0], a[0, 1], a[0, 2], a[1, 1], a[1, 2], a[2, 2]))
            scale = max(abs(lam).max(), 1e-300)
            assert abs(np.linalg.norm(v) - 1.0) < 1e-12
            assert np.linalg.norm(a @ v - lam[0] * v) <= 1e-9 * scale, values


def test_closed_form_eigenvector_of_a_diagonal_matrix() -> None:
    v = _smallest_eigenvector3(3.0, 0.0, 0.0, 1.0, 0.0, 2.0)
    assert np.allclose(np.abs(v), [0.0, 1.0, 0.0])

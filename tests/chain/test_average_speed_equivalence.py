"""The temporal average on small hand-checked cases: each path of the compiled pass (range noise, the 2 x 2
look-up, the pixel-by-pixel verdict, the view, the static filter, the ring of buffered frames)."""

import math

import numpy as np
import pytest

from tofnav_cli.chain.average import TemporalAverage, range_noise
from tofnav_cli.core.camera import CameraModel

CAM = CameraModel(8, 8, 8.0, 8.0, 3.5, 3.5)  # no distortion: a shift of t along x moves a point 4 t px at z = 2


def _wall(z: float) -> np.ndarray:
    """The points of every pixel on the plane z = ``z`` of the camera (the same from any camera x)."""
    v, u = np.mgrid[0:8, 0:8].astype(np.float64)
    x = (u - CAM.cx) / CAM.fx * z
    y = (v - CAM.cy) / CAM.fy * z
    return np.stack([x, y, np.full_like(x, z)], axis=2).astype(np.float32)


def _pose(x: float, y: float = 0.0) -> np.ndarray:
    pose = np.eye(4)
    pose[:2, 3] = x, y
    return pose


ALL = np.ones((8, 8), bool)
MOVE = np.array([0.1, 0.05, 0.0])  # the camera's move between the two frames: 0.4 px right, 0.2 px down


def test_range_noise_is_the_hypot_of_the_amplitude_term_and_the_floor() -> None:
    amplitude = np.array([[100.0, 0.0], [np.nan, -5.0]])
    expected = np.array([[math.hypot(12.5 / 100.0, 0.008), np.inf], [np.inf, np.inf]], np.float32)
    for a in (amplitude, amplitude.astype(np.float32)):
        got = range_noise(a, (2, 2), 12.5, 0.008)
        assert got.dtype == np.float32
        assert np.array_equal(got, expected)
    assert np.array_equal(range_noise(np.array([[100, 400]]), (1, 2), 12.5, 0.0), np.float32([[0.125, 0.03125]]))
    assert np.array_equal(range_noise(None, (1, 2), 12.5, 0.008), np.zeros((1, 2), np.float32))
    assert np.array_equal(range_noise(amplitude, (2, 2), 0.0, 0.008), np.full((2, 2), 0.008, np.float32))


def test_after_motion_the_range_interpolated_in_the_block_confirms_on_the_carried_ray() -> None:
    f = TemporalAverage(2, 0.05, 2)
    old = _wall(2.0)
    f.apply(old, ALL, _pose(0.0), CAM)
    new = _wall(2.0)  # the same wall seen from the moved camera
    out, keep = f.apply(new, ALL, _pose(*MOVE[:2]), CAM)
    r, c = 4, 2
    p = new[r, c].astype(np.float64)
    q = p + MOVE  # in the old camera: at u = c + 0.4, v = r + 0.2
    assert np.allclose(CAM.project(q[None]), [[c + 0.4], [r + 0.2]])
    ranges = np.linalg.norm(old.astype(np.float32), axis=2).astype(np.float64)
    block = ranges[r : r + 2, c : c + 2]
    surface = 0.6 * 0.8 * block[0, 0] + 0.4 * 0.8 * block[0, 1] + 0.6 * 0.2 * block[1, 0] + 0.4 * 0.2 * block[1, 1]
    hit = q * surface / np.linalg.norm(q) - MOVE
    assert keep[r, c]
    assert np.allclose(out[r, c], (p + hit) / 2.0, atol=1e-6)
    assert not np.allclose(out[r, c], p, atol=1e-6)  # the interpolated range lies a little behind the plane


def test_without_a_full_block_the_closest_pixel_confirms_with_its_own_point() -> None:
    f = TemporalAverage(2, 0.05, 2)
    old = _wall(2.0)
    valid = ALL.copy()
    r, c = 4, 2
    valid[r + 1, c + 1] = False  # the 2 x 2 block around u = c + 0.4, v = r + 0.2 is incomplete
    # (the third frame reuses the first one's slot: the missing pixel's old range is still there)
    for mask in (ALL, ALL, valid):
        f.apply(old, mask, _pose(0.0), CAM)
    new = _wall(2.0)
    out, keep = f.apply(new, ALL, _pose(*MOVE[:2]), CAM)
    p = new[r, c].astype(np.float64)
    expected = np.linalg.norm(p + MOVE)
    ranges = np.linalg.norm(old.astype(np.float32), axis=2).astype(np.float64)
    around = np.s_[r - 1 : r + 2, c - 1 : c + 2]
    window = np.where(valid[around], np.abs(ranges[around] - expected), np.inf)
    dr, dc = np.unravel_index(np.argmin(window), window.shape)
    closest = old[r - 1 + dr, c - 1 + dc].astype(np.float64) - MOVE
    assert keep[r, c]
    assert np.allclose(out[r, c], (p + closest) / 2.0, atol=1e-6)


def test_points_outside_the_buffered_view_keep_their_own_value() -> None:
    f = TemporalAverage(2, 0.05, 3)
    f.apply(_wall(2.0), ALL, _pose(0.0), CAM)
    new = _wall(2.0)  # from 0.5 m to the right the older frame sees it 2 px farther right: column 7 at u = 9
    out, keep = f.apply(new, ALL, _pose(0.5), CAM)
    assert keep[:, 7].all()
    assert np.array_equal(out[:, 7], new[:, 7])  # nothing else saw it: its own point
    assert keep[:, :6].all()  # seen and confirmed by the older frame: two of two
    # the same surface: where a 2 x 2 block holds the point the mean is the point itself
    assert np.allclose(out[:7, :5], new[:7, :5], rtol=0.0, atol=1e-6)


def test_a_point_nearer_than_the_surface_seen_before_is_dropped() -> None:
    f = TemporalAverage(2, 0.05, 2)
    f.apply(_wall(2.0), ALL, _pose(0.0), CAM)
    new = _wall(2.0)
    new[3, 3] *= np.float32(0.85)  # 0.3 m in front of the wall the older frame saw there
    out, keep = f.apply(new, ALL, _pose(0.1), CAM)
    assert not keep[3, 3]
    assert np.isnan(out[3, 3]).all()
    assert keep[2:5, 1:3].all()


def test_static_camera_keeps_the_mean_of_the_last_frames_through_the_ring() -> None:
    f = TemporalAverage(3, 0.05, 3)
    walls = [_wall(2.0 + 0.01 * k) for k in range(8)]
    for k, wall in enumerate(walls):
        valid = ALL.copy()
        if k == 4:
            valid[1, 1] = False
        out, keep = f.apply(wall, valid, _pose(0.0), CAM)
        window = walls[max(0, k - 2) : k + 1]
        expected = (np.sum([w.astype(np.float64) for w in window], axis=0) / len(window)).astype(np.float32)
        gap = 4 <= k <= 6  # pixel (1, 1) is missing in frame 4, which is in the windows of frames 4, 5 and 6
        assert np.array_equal(keep, ALL & ~(gap & (np.arange(64).reshape(8, 8) == 9)))
        assert np.allclose(out[keep], expected[keep], rtol=0.0, atol=1e-6)
        assert np.isnan(out[~keep]).all()
    assert len(f) == 2


def test_static_camera_drops_a_pixel_that_moved_beyond_the_tolerance() -> None:
    f = TemporalAverage(3, 0.05, 3)
    f.apply(_wall(2.0), ALL, _pose(0.0), CAM)
    wall = _wall(2.0)
    wall[5, 6, 2] += np.float32(0.06)
    _, keep = f.apply(wall, ALL, _pose(0.0), CAM)
    assert np.array_equal(keep, ALL & ~(np.arange(64).reshape(8, 8) == 46))


def test_another_image_size_starts_a_new_buffer() -> None:
    f = TemporalAverage(3, 0.05, 3)
    f.apply(_wall(2.0), ALL, _pose(0.0), CAM)
    small = CameraModel(6, 6, 8.0, 8.0, 2.5, 2.5)
    points = _wall(3.0)[:6, :6].copy()
    out, keep = f.apply(points, np.ones((6, 6), bool), _pose(0.0), small)
    assert keep.all()
    assert np.array_equal(out, points)
    assert len(f) == 1


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_one_frame_buffer_returns_the_valid_points(dtype: type) -> None:
    f = TemporalAverage(1, 0.05, 3)
    points = _wall(2.0).astype(dtype)
    valid = ALL.copy()
    valid[0, 0] = False
    out, keep = f.apply(points, valid, _pose(0.0), CAM)
    assert out.dtype == np.float32
    assert np.array_equal(keep, valid)
    assert np.isnan(out[0, 0]).all()
    assert np.array_equal(out[valid], points[valid].astype(np.float32))


def test_amplitude_as_float32_or_float64_gives_the_same_filter() -> None:
    rng = np.random.default_rng(3)
    amplitude = rng.uniform(20.0, 2000.0, (8, 8))
    results = []
    for a in (amplitude, amplitude.astype(np.float32).astype(np.float64), amplitude.astype(np.float32)):
        f = TemporalAverage(3, 0.02, 2, noise_scale=12.5, noise_floor_m=0.008, systematic_m=0.06)
        for k in range(3):
            out, keep = f.apply(_wall(2.0 + 0.03 * k), ALL, _pose(0.05 * k), CAM, a)
        results.append((out, keep))
    assert np.array_equal(results[1][0], results[2][0], equal_nan=True)
    assert np.array_equal(results[1][1], results[2][1])
    assert results[2][1].any()

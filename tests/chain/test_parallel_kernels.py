"""The parallel kernels give the same bytes whatever the number of threads (each pixel writes only its own
outputs)."""

import numba
import numpy as np
import pytest

from tests.chain.scenes import thesis_camera
from tofnav_cli.chain.average import TemporalAverage
from tofnav_cli.chain.normals import grid_normals


def _moving_frames() -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """A noisy tilted wall seen from a camera that moves forward and turns, with holes in the returns."""
    cam = thesis_camera(0.2)
    rays = cam.pixel_rays()
    rng = np.random.default_rng(5)
    frames = []
    for k in range(6):
        a = np.radians(2.0 * k)
        pose = np.eye(4)
        pose[:3, :3] = [[np.cos(a), 0.0, np.sin(a)], [0.0, 1.0, 0.0], [-np.sin(a), 0.0, np.cos(a)]]
        pose[2, 3] = 0.05 * k
        world = rays @ pose[:3, :3].T
        dist = (3.0 - pose[2, 3] + 0.3 * world[..., 0]) / world[..., 2] + rng.normal(0.0, 0.01, rays.shape[:2])
        valid = rng.random(dist.shape) > 0.1
        frames.append(((rays * dist[..., None]).astype(np.float32), valid, pose))
    return frames


def _run(threads: int) -> list[tuple[np.ndarray, ...]]:
    cam = thesis_camera(0.2)
    before = numba.get_num_threads()
    numba.set_num_threads(threads)
    try:
        f = TemporalAverage(10, 0.05, 3)
        out = []
        for points, valid, pose in _moving_frames():
            avg, keep = f.apply(points, valid, pose, cam)
            normals, has, span = grid_normals(avg, keep, -avg[..., 1], cam.fx, 0.06, 4, 6)
            out.append((avg, keep, normals, has, span))
        return out
    finally:
        numba.set_num_threads(before)


def test_average_and_normals_do_not_depend_on_the_thread_count() -> None:
    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("one CPU: nothing to compare")
    one, many = _run(1), _run(numba.config.NUMBA_NUM_THREADS)
    for a, b in zip(one, many, strict=True):
        for x, y in zip(a, b, strict=True):
            assert np.array_equal(x, y, equal_nan=True)
    assert any(k.any() for _, k, *_ in one)

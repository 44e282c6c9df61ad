import numpy as np
import pytest

from tests.chain.scenes import thesis_camera
from tofnav_cli.chain.average import TemporalAverage


def _approach_wall(f: TemporalAverage, offset_m: float, amplitude: float) -> bool:
    """A wall at z = 3 in odom, the camera 5 cm nearer each frame; the newest centre pixel is moved by
    ``offset_m`` along its ray. Returns whether the filter keeps that pixel."""
    cam = thesis_camera(0.2)
    rays = cam.pixel_rays()
    r, c = cam.height // 2, cam.width // 2
    keep = np.zeros((cam.height, cam.width), bool)
    for k in range(4):
        pose = np.eye(4)
        pose[2, 3] = 0.05 * k
        dist = (3.0 - pose[2, 3]) / rays[..., 2]
        if k == 3:
            dist[r, c] += offset_m / np.linalg.norm(rays[r, c])
        amp = np.full(dist.shape, amplitude)
        points = (rays * dist[..., None]).astype(np.float32)
        _, keep = f.apply(points, np.ones(dist.shape, bool), pose, cam, amp)
    return bool(keep[r, c])


@pytest.mark.parametrize("offset_m", [0.15, -0.15])
def test_noisy_points_are_compared_with_their_noise(offset_m: float) -> None:
    # noise std 0.1 m per point: 3 sigma of the difference is 0.42 m, above the fixed 0.05 m
    noisy = TemporalAverage(10, 0.05, 3, noise_scale=1.0, noise_floor_m=0.0, noise_sigmas=3.0)
    assert _approach_wall(noisy, offset_m, amplitude=10.0)
    assert not _approach_wall(TemporalAverage(10, 0.05, 3), offset_m, amplitude=10.0)


def test_beyond_the_noise_tolerance_is_dropped() -> None:
    noisy = TemporalAverage(10, 0.05, 3, noise_scale=1.0, noise_floor_m=0.0, noise_sigmas=3.0)
    assert not _approach_wall(noisy, -0.8, amplitude=10.0)


@pytest.mark.parametrize(("offset_m", "kept"), [(0.03, True), (-0.03, True), (-0.2, False)])
def test_undefined_noise_term_falls_back_to_the_fixed_tolerance(offset_m: float, kept: bool) -> None:
    # zero amplitude: infinite noise, and 0 sigmas of it is undefined; the fixed 0.05 m applies
    f = TemporalAverage(10, 0.05, 3, noise_scale=1.0, noise_floor_m=0.0, noise_sigmas=0.0)
    assert _approach_wall(f, offset_m, amplitude=0.0) is kept

"""The step test allows for the range error along the line of sight (traversability.step_range_error_m).

The nearest ground is seen steeply: a range error there is mostly height. A wiggling error of 3 cm on
top of the CamCube model's own lifted the nearest ground 0.36 m from the camera above the climbable
step in the first frame, which nothing is averaged with, and its cells were marked as obstacles. This
camera's nearest ground lies 0.43 m away (its rays 48 deg below the horizon): a range measured 7.5 cm
short lifts it by 5.6 cm. A constant range noise of 2 cm spread the same ground's heights so that the
neighbourhoods' height spans passed the step and their noisy normals were steep. Far kerbs, seen at
grazing incidence, keep their height.
"""

from __future__ import annotations

import numpy as np

from tests.chain.scenes import Box, Scene, make_frame, pose, transforms
from tofnav_cli.chain.pipeline import run_chain
from tofnav_cli.chain.traversability import height_uncertainty
from tofnav_cli.config import Config
from tofnav_cli.core.frames import ToFFrame
from tofnav_cli.io.labels import Label

KERB = Box((1.6, -0.6, 0.0), (1.8, 0.6, 0.06))  # 1 cm above the climbable step, its top 2 m from the camera


def _first_frame(wiggle_m: float, noise_m: float = 0.0) -> tuple[ToFFrame, np.ndarray]:
    """The first frame over the kerb, its ranges wiggling by ``wiggle_m`` with a period of 0.5 m, the
    trough (ranges measured short) on the nearest ground, plus Gaussian range noise of std ``noise_m``."""
    frame, _, hit = make_frame(Scene(boxes=[KERB]), pose(0.0, 0.0, 0.0))
    pts = frame.points.astype(np.float64)
    rng = np.linalg.norm(pts, axis=-1)
    noise = np.random.default_rng(1).normal(0.0, noise_m, rng.shape)
    with np.errstate(invalid="ignore"):
        scale = 1.0 + (noise - wiggle_m * np.cos(2.0 * np.pi * (rng - np.nanmin(rng)) / 0.5)) / rng
    moved = (pts * scale[..., None]).astype(np.float32)
    out = ToFFrame.from_points(0, "camera", moved, frame.amplitude, frame.intensity, camera=frame.camera)
    return out, hit


def _obstacles(range_error_m: float, wiggle_m: float, noise_m: float = 0.0) -> tuple[int, float]:
    """Obstacle pixels on the ground before the kerb, and the share of the kerb top's labelled obstacle."""
    config = Config()
    config.traversability.step_range_error_m = range_error_m
    frame, hit = _first_frame(wiggle_m, noise_m)
    result = next(iter(run_chain([frame], transforms([(0, pose(0.0, 0.0, 0.0))]), config)))
    obstacle = result.labels == Label.OBSTACLE
    with np.errstate(invalid="ignore"):
        ground = hit[..., 0] < 1.45  # 15 cm short of the kerb face, beyond its normals' reach
        top = (hit[..., 0] > 1.6) & (hit[..., 0] < 1.8) & (hit[..., 2] > 0.059)
    assert ground.sum() > 10_000 and top.sum() > 100
    return int(obstacle[ground].sum()), float(obstacle[top].mean())


def test_a_wiggling_range_error_does_not_lift_the_nearest_ground_over_the_step() -> None:
    assert _obstacles(0.03, 0.075)[0] == 0
    assert _obstacles(0.0, 0.075)[0] > 20  # the thesis test: the nearest ground stood over the step


def test_range_noise_does_not_spread_the_nearest_ground_over_the_step() -> None:
    # 2 cm of range noise at 48 deg below the horizon: the height spans of the normals' neighbourhoods
    # reach 5 to 6 cm, and the noisy normals are steep
    assert _obstacles(0.03, 0.0, 0.02)[0] <= 3  # a lone pixel of a 4-sigma draw marks no costmap cell
    assert _obstacles(0.0, 0.0, 0.02)[0] > 100  # the thesis test: the spans took the ground for faces


def test_a_kerb_just_above_the_step_stays_an_obstacle() -> None:
    for wiggle in (0.0, 0.03):
        kept = _obstacles(0.03, wiggle)[1]
        assert kept > 0.3
        assert kept == _obstacles(0.0, wiggle)[1]  # what the thesis test finds of it, all of it


def test_the_height_uncertainty_is_the_vertical_part_of_the_range_error() -> None:
    origin = np.array([0.0, 0.0, 1.0])
    points = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 1.0], [3.0, 0.0, -3.0], [np.nan, 0.0, 0.0]])
    np.testing.assert_allclose(height_uncertainty(points, origin, 0.02), [0.02, 0.0, 0.02 * 4 / 5, 0.0])


def test_a_kerb_just_above_the_step_is_an_obstacle_by_height_and_less_with_drivable_slopes() -> None:
    # the drivable-slope scan (on by default: the ramps' tops of the quality matrix) climbs this face
    # through its smoothed edge normals, a flaw that docs/chain.md names
    frame, hit = _first_frame(0.0)
    with np.errstate(invalid="ignore"):
        top = (hit[..., 0] > 1.6) & (hit[..., 0] < 1.8) & (hit[..., 2] > 0.059)
    shares = []
    for drivable in (False, True):
        config = Config()
        config.traversability.drivable_slopes = drivable
        result = next(iter(run_chain([frame], transforms([(0, pose(0.0, 0.0, 0.0))]), config)))
        shares.append(float((result.labels == Label.OBSTACLE)[top].mean()))
    assert shares[0] > 0.5 > shares[1]

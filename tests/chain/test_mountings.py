"""The obstacle rules under other camera mountings: the slope limit is the robot's, drivable slopes."""

import math

import numpy as np
import numpy.typing as npt
import pytest

from tests.chain.scenes import thesis_camera
from tofnav_cli.chain import traversability
from tofnav_cli.chain.pipeline import Chain
from tofnav_cli.config import Config
from tofnav_cli.core.frames import ToFFrame
from tofnav_cli.core.transforms import matrix_from_rpy
from tofnav_cli.io.labels import Label
from tofnav_cli.synth.artifacts import apply_mounting
from tofnav_cli.synth.scenes import max_slope_rad


def _base_from_camera(mounting: str) -> npt.NDArray[np.float64]:
    m = np.eye(4)
    for tf in apply_mounting(Config().frames.tf_chain, mounting):
        m = m @ matrix_from_rpy(tf.translation, tf.rpy)
    return m


def _ramp_frame(base_from_camera: npt.NDArray[np.float64], start_x: float, slope_deg: float) -> ToFFrame:
    """Flat ground, then a plane rising along x from ``start_x`` (as wide as the view)."""
    cam = thesis_camera(0.5)
    rays = cam.pixel_rays() @ base_from_camera[:3, :3].T
    origin = base_from_camera[:3, 3]
    k = math.tan(math.radians(slope_deg))
    with np.errstate(divide="ignore", invalid="ignore"):
        t_ground = np.where(rays[..., 2] < 0, -origin[2] / rays[..., 2], np.inf)
        # origin_z + t d_z = k (origin_x + t d_x - start_x)
        t_ramp = (k * (origin[0] - start_x) - origin[2]) / (rays[..., 2] - k * rays[..., 0])
    on_ramp = (t_ramp > 0) & (origin[0] + t_ramp * rays[..., 0] >= start_x)
    hit_ground = origin[0] + t_ground * rays[..., 0] < start_x
    t = np.where(hit_ground, t_ground, np.where(on_ramp, t_ramp, np.inf))
    t = np.where(t <= 4.5, t, np.nan)
    points = cam.pixel_rays() * t[..., None]
    return ToFFrame.from_points(0, "camera", points, np.full(t.shape, 5000.0), camera=cam)


def _ramp_labels(mounting: str, slope_deg: float) -> tuple[npt.NDArray[np.uint8], npt.NDArray[np.float64]]:
    """Labels of the ramp's pixels above the climbable step, after a few frames of a standing camera."""
    bfc = _base_from_camera(mounting)
    frame = _ramp_frame(bfc, 0.9, slope_deg)
    config = Config()
    config.traversability.drivable_slopes = True
    chain = Chain(config, frame.camera)
    for _ in range(3):
        result = chain.process(frame, bfc, np.eye(4))
    heights = (frame.points.astype(np.float64) @ bfc[:3, :3].T + bfc[:3, 3])[..., 2]
    return result.labels, heights


@pytest.mark.parametrize("mounting", ["thesis", "high", "low"])
def test_a_drivable_slope_is_not_an_obstacle(mounting: str) -> None:
    labels, z = _ramp_labels(mounting, 25.0)  # below the robot's 48.7 deg
    ramp = (z > 0.1) & (labels != Label.NONE) & (labels != Label.OVERHEAD)
    assert ramp.sum() > 100
    assert (labels[ramp] == Label.OBSTACLE).mean() < 0.05


@pytest.mark.parametrize("mounting", ["thesis", "high", "low"])
def test_a_slope_steeper_than_the_robots_limit_is_an_obstacle_under_every_mounting(mounting: str) -> None:
    labels, z = _ramp_labels(mounting, 56.0)  # the camera limit alone accepts 63 deg from the high mounting
    ramp = (z > 0.1) & (labels != Label.NONE) & (labels != Label.OVERHEAD)
    assert ramp.sum() > 50
    assert (labels[ramp] == Label.OBSTACLE).mean() > 0.95


def test_the_slope_limit_is_the_one_the_truth_uses_whatever_the_mounting() -> None:
    config = Config()
    t = config.traversability
    limit = traversability.slope_limit_deg(t.max_slope_deg, t.normal_limit_camera, t.limit_camera_rpy)
    assert limit == pytest.approx(math.degrees(max_slope_rad(config)), abs=0.05)
    # the camera limit alone, read in the frame of a camera pitched 15 deg down, accepts far steeper ground
    assert traversability.derived_slope_limit_deg(t.normal_limit_camera, _base_from_camera("high")) > 60.0


def test_a_box_top_reached_only_over_its_face_is_not_supported() -> None:
    # one image column, bottom row first in the scan: ground, a vertical face, the box top, ground behind
    z = np.array([0.30, 0.30, 0.30, 0.20, 0.10, 0.0, 0.0])[::-1]
    x = np.array([1.30, 1.25, 1.20, 1.20, 1.20, 1.10, 1.00])[::-1]
    base = np.stack([x, np.zeros_like(x), z], axis=-1)[::-1].reshape(7, 1, 3)
    up, side = np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0])
    normals = np.array([up, up, up, side, side, up, up]).reshape(7, 1, 3)
    supported = traversability.slope_supported(base, normals, np.ones((7, 1), bool), 48.7, 0.05, 0.02)
    assert supported[:, 0].tolist() == [False, False, False, False, False, True, True]

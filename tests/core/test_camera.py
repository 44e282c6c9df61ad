import cv2
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from tofnav_cli.config import IntrinsicsConfig
from tofnav_cli.core.camera import CameraModel


def thesis_camera() -> CameraModel:
    c = IntrinsicsConfig()
    return CameraModel(204, 204, c.fx, c.fy, c.cx, c.cy, tuple(c.distortion))


def test_rays_match_opencv_undistort_points() -> None:
    cam = thesis_camera()
    rays = cam.pixel_rays()
    u, v = np.meshgrid(np.arange(204.0), np.arange(204.0))
    pix = np.stack([u.ravel(), v.ravel()], axis=1).reshape(-1, 1, 2)
    ideal = cv2.undistortPoints(
        pix, cam.k, cam.d, None, None, criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-12)
    ).reshape(204, 204, 2)
    ours = rays[..., :2] / rays[..., 2:3]
    centre = (slice(20, 184), slice(20, 184))
    assert np.abs(ours[centre] - ideal[centre]).max() < 1e-6


@settings(max_examples=50, deadline=None)
@given(st.floats(10, 190), st.floats(10, 190), st.floats(0.3, 7.0))
def test_project_inverts_rays(u: float, v: float, r: float) -> None:
    cam = thesis_camera()
    xd, yd = (u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy
    x, y = cam.undistort_normalized(np.array([xd]), np.array([yd]))
    ray = np.array([x[0], y[0], 1.0])
    point = ray / np.linalg.norm(ray) * r
    pu, pv = cam.project(point[np.newaxis])
    assert abs(pu[0] - u) < 1e-4 and abs(pv[0] - v) < 1e-4


def test_radial_and_zdepth_points() -> None:
    cam = thesis_camera()
    radial = cam.radial_to_points(np.full((204, 204), 2.0))
    assert np.allclose(np.linalg.norm(radial, axis=2), 2.0, atol=1e-5)
    zd = cam.zdepth_to_points(np.full((204, 204), 1.5))
    assert np.allclose(zd[..., 2], 1.5, atol=1e-6)
    bad = np.full((204, 204), 2.0)
    bad[0, 0] = np.nan
    bad[0, 1] = 0.0
    pts = cam.radial_to_points(bad)
    assert np.isnan(pts[0, 0]).all() and np.isnan(pts[0, 1]).all()

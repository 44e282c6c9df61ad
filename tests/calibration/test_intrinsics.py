from pathlib import Path

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from tofnav_cli.calibration.intrinsics import (
    calibrate_intrinsics,
    detect_corners,
    load_image_folder,
    parse_board,
    refine_corners_model,
)
from tofnav_cli.config import Config
from tofnav_cli.core.camera import CameraModel
from tofnav_cli.core.transforms import matrix_from_quaternion
from tofnav_cli.errors import InputError
from tofnav_cli.io.calibration_files import load_camera_info_yaml
from tofnav_cli.synth import calibration_captures as cc

from .conftest import CalibrationRun, truth

ORDINARY = CameraModel(320, 240, 300.0, 299.0, 162.5, 118.2, (-0.18, 0.05, 0.0, 0.0, 0.0))
BOARD = cc.Board(cols=8, rows=6, square_m=0.03, margin_m=0.02)


def test_tof_board_capture_against_truth(board_views: Path, intrinsics_run: CalibrationRun) -> None:
    """The camera that ``tofnav calibrate intrinsics`` wrote for the board views, against their truth."""
    true = truth(board_views)["camera"]
    cam = load_camera_info_yaml(intrinsics_run.output)
    summary = intrinsics_run.summary
    assert summary["views_used"] >= 10  # views losing many corners to noise are rejected
    assert summary["rms_reprojection_px"] < 0.3
    # 16 views of a 204 x 204 image; docs/calibration.md gives the figures for 40 and 120 views
    assert abs(cam.fx / true["fx"] - 1) < 0.006 and abs(cam.fy / true["fy"] - 1) < 0.006
    assert abs(cam.cx - true["cx"]) < 2.0 and abs(cam.cy - true["cy"]) < 2.0
    assert abs(cam.distortion[0] - true["distortion"][0]) < 0.05


def _ordinary_views(count: int, seed: int, same_rotation: bool = False) -> list[tuple[str, np.ndarray]]:
    rng = np.random.default_rng(seed)
    views = []
    for i in range(count):
        pose = cc.look_at_pose(rng, BOARD, ORDINARY, (0.3, 0.5))
        if same_rotation:
            pose[:3, :3] = Rotation.from_euler("xyz", [2.0, 1.0, 0.0], degrees=True).as_matrix()
        views.append((f"v{i}.png", cc.render_pinhole_board(BOARD, ORDINARY, pose, rng, supersample=2)))
    return views


def test_ordinary_camera_matches_plain_opencv() -> None:
    views = []
    objp = BOARD.object_points()
    corners = []
    for name, image in _ordinary_views(12, 4):
        found, pts = cv2.findChessboardCorners(image, (8, 6))
        if not found:
            continue
        views.append((name, image))
        criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 1e-3)
        corners.append(cv2.cornerSubPix(image, pts, (5, 5), (-1, -1), criteria))
    assert len(views) >= 8
    ours = calibrate_intrinsics(views, (8, 6), 0.03)
    assert sum(v.used for v in ours.views) >= 8
    corners = [c for c, v in zip(corners, ours.views, strict=True) if v.used]
    _, k, d, _, _, cv_std, _, _ = cv2.calibrateCameraExtended(
        [objp] * len(corners), corners, (ORDINARY.width, ORDINARY.height), None, None, flags=cv2.CALIB_FIX_K3
    )
    cam = ours.camera
    # the same within the two calibrations' uncertainty (the corners come from different detectors,
    # and outlying corners are left out of ours)
    names = ["fx", "fy", "cx", "cy", "k1"]
    tol = {n: 3 * float(np.hypot(ours.std_devs[n], cv_std.ravel()[i])) for i, n in enumerate(names)}
    std = ours.std_devs
    assert cam.fx == pytest.approx(k[0, 0], abs=tol["fx"]) and cam.fy == pytest.approx(k[1, 1], abs=tol["fy"])
    assert cam.cx == pytest.approx(k[0, 2], abs=tol["cx"]) and cam.cy == pytest.approx(k[1, 2], abs=tol["cy"])
    assert max(std["fx"] / cam.fx, std["fy"] / cam.fy) < 3e-3 and max(std["cx"], std["cy"]) < 1.0
    assert cam.distortion[0] == pytest.approx(d[0, 0], abs=tol["k1"])
    assert cam.fx == pytest.approx(ORDINARY.fx, rel=3e-3)
    assert abs(cam.cx - ORDINARY.cx) < 3 * std["cx"] and abs(cam.cy - ORDINARY.cy) < 3 * std["cy"]
    assert cam.distortion[0] == pytest.approx(ORDINARY.distortion[0], abs=3 * std["k1"])


def test_no_board_in_any_image() -> None:
    blank = [(f"b{i}.png", np.full((120, 160), 128, np.uint8)) for i in range(3)]
    with pytest.raises(InputError, match="no 8x6 board found in any of 3 images"):
        calibrate_intrinsics(blank, (8, 6), 0.03)


def test_fewer_views_than_the_model_needs() -> None:
    with pytest.raises(InputError, match="at least 3 views"):
        calibrate_intrinsics(_ordinary_views(2, 5), (8, 6), 0.03)


def test_all_views_nearly_parallel() -> None:
    with pytest.raises(InputError, match="nearly parallel"):
        calibrate_intrinsics(_ordinary_views(4, 6, same_rotation=True), (8, 6), 0.03)


def test_images_of_different_sizes() -> None:
    views = _ordinary_views(3, 7)
    views.append(("small.png", np.zeros((100, 100), np.uint8)))
    with pytest.raises(InputError, match="different sizes"):
        calibrate_intrinsics(views, (8, 6), 0.03)


def test_detects_on_16_bit_dim_images(board_views: Path) -> None:
    _, image = load_image_folder(board_views)[0]
    assert image.dtype == np.uint16
    pts, reason = detect_corners((image // 8).astype(np.uint16), (8, 6))
    assert pts is not None and pts.shape == (48, 2), reason


def _true_corners(board_views: Path, count: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """(image, true corner pixels in detection order) of the first ``count`` views."""
    t = truth(board_views)
    cam = CameraModel(
        **{k: t["camera"][k] for k in ("width", "height", "fx", "fy", "cx", "cy")},
        distortion=tuple(t["camera"]["distortion"]),
    )
    board = cc.Board()
    out = []
    for (name, image), pose in zip(load_image_folder(board_views)[:count], t["board_poses"][:count], strict=True):
        assert pose["view"] == name
        m = matrix_from_quaternion(pose["translation"], pose["quaternion"])
        u, v = cam.project(board.object_points().astype(np.float64) @ m[:3, :3].T + m[:3, 3])
        out.append((image, np.stack([u, v], axis=1)))
    return out


def test_corners_against_the_true_projection(board_views: Path) -> None:
    errors = []
    for image, projected in _true_corners(board_views, 8):
        pts, _ = detect_corners(image, (8, 6))
        if pts is None:
            continue
        # the detector may start at the opposite corner of the symmetric board
        flip = np.linalg.norm(pts[0] - projected[0]) > np.linalg.norm(pts[0] - projected[-1])
        true = projected[::-1] if flip else projected
        errors.append(np.linalg.norm(pts - true, axis=1))
    err = np.concatenate(errors)
    assert len(errors) >= 6
    # cornerSubPix on the upsampled image alone: median 0.06 px; the model fit: under 0.02 px
    assert np.median(err) < 0.035 and np.percentile(err, 90) < 0.12


def test_model_fit_pulls_displaced_corners_back(board_views: Path) -> None:
    rng = np.random.default_rng(4)
    image, true = _true_corners(board_views, 1)[0]
    start = true + rng.normal(0.0, 0.3, true.shape)
    refined = refine_corners_model(image.astype(np.float64), start, (8, 6))
    assert np.median(np.linalg.norm(refined - true, axis=1)) < 0.04
    assert np.median(np.linalg.norm(start - true, axis=1)) > 0.2


def test_renderer_pixel_centres_are_opencv_s() -> None:
    """Pixel centres at integer coordinates, as OpenCV: the mean of a pixel's sub-rays projects onto it."""
    cam = cc.thesis_camera(Config())
    rays = cc.subpixel_rays(cam, 4)
    centre = rays[60:64, 30:34].reshape(-1, 3)
    u, v = cam.project(centre)
    uu, vv = u.reshape(4, 4, 16).mean(axis=2), v.reshape(4, 4, 16).mean(axis=2)
    cols, rows = np.meshgrid(np.arange(30, 34), np.arange(60, 64))
    assert np.abs(uu - cols).max() < 0.01 and np.abs(vv - rows).max() < 0.01


def test_board_names() -> None:
    assert parse_board("8x6") == (8, 6)
    with pytest.raises(InputError, match="COLSxROWS"):
        parse_board("8by6")

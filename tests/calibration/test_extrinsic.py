from pathlib import Path

import numpy as np
import pytest

from tofnav_cli.calibration.depth import correct_frame
from tofnav_cli.calibration.extrinsic import (
    calibrate_extrinsic,
    fit_plane,
    fit_plane_along_rays,
    observe_board,
    rotation_angle_deg,
    snippets,
)
from tofnav_cli.calibration.files import load_depth_correction, thesis_extrinsics
from tofnav_cli.calibration.recording import read_frame_scan_pairs
from tofnav_cli.core.transforms import matrix_from_quaternion
from tofnav_cli.errors import InputError

from .conftest import truth


@pytest.fixture(scope="module")
def observations(board_laser: Path, depth_yaml: Path) -> list:
    corr = load_depth_correction(depth_yaml)
    return [
        observe_board(correct_frame(f, corr), s, 200.0, 5.0) for f, s in read_frame_scan_pairs(board_laser)
    ]


def _true(board_laser: Path) -> np.ndarray:
    t = truth(board_laser)["extrinsic_true"]
    return matrix_from_quaternion(t["translation"], t["quaternion"])


def test_recovers_the_true_transform(observations: list, board_laser: Path) -> None:
    true = _true(board_laser)
    start = thesis_extrinsics().matrix
    assert rotation_angle_deg(start, true) > 1.0 or np.linalg.norm(start[:3, 3] - true[:3, 3]) > 0.02
    result = calibrate_extrinsic(observations, start)
    assert len(observations) == 30
    # the target of the method: 0.2 deg and 5 mm (measured 0.10 deg, 1.7 mm; docs/calibration.md)
    assert rotation_angle_deg(result.laser_to_camera, true) < 0.2
    assert np.linalg.norm(result.laser_to_camera[:3, 3] - true[:3, 3]) < 0.005
    summary = result.summary()
    assert summary["poses_used"] >= 25
    assert summary["conditioning"]["ratio"] > 0.1
    assert max(summary["uncertainty"]["translation_std_m"]) < 0.005
    assert 0.005 < summary["rms_m"] < 0.015  # the laser's 1 cm noise


def test_laser_never_cuts_the_board(observations: list) -> None:
    for o in observations:
        o.laser_points = o.laser_points + np.array([0.0, 0.0, 2.0])
    try:
        with pytest.raises(InputError, match="never cuts the board"):
            calibrate_extrinsic(observations, thesis_extrinsics().matrix)
    finally:
        for o in observations:
            o.laser_points = o.laser_points - np.array([0.0, 0.0, 2.0])
            o.used = True


def test_too_few_laser_points_on_the_board(observations: list) -> None:
    saved = [o.laser_points for o in observations]
    start = thesis_extrinsics().matrix
    for o in observations:
        o.laser_points = o.laser_points[::40]
    try:
        with pytest.raises(InputError, match="too few laser points on the board"):
            calibrate_extrinsic(observations, start)
    finally:
        for o, pts in zip(observations, saved, strict=True):
            o.laser_points = pts
            o.used = True


def test_poses_too_alike(observations: list) -> None:
    alike = [observations[0]] * 8
    with pytest.raises(InputError, match="too alike"):
        calibrate_extrinsic(alike, thesis_extrinsics().matrix)
    observations[0].used = True


def test_snippets() -> None:
    lines = snippets("front_laser", "camera", thesis_extrinsics().matrix)
    assert 'xyz="0.130000 0.000000 0.000000"' in lines["urdf"]
    assert "--frame-id front_laser --child-frame-id camera" in lines["ros2"]
    assert lines["ros1"].split()[3:9] == [
        "0.130000",
        "0.000000",
        "0.000000",
        "-1.570700",
        "0.000000",
        "-2.090000",
    ]


def test_plane_fit_along_rays_removes_the_tilt_of_ray_noise() -> None:
    """Noise along the pixel rays tilts a total least squares plane; the fit along the rays does not."""
    rng = np.random.default_rng(4)
    normal = np.array([0.0, np.sin(np.radians(40.0)), np.cos(np.radians(40.0))])
    u, v = np.meshgrid(np.linspace(0.05, 0.3, 70), np.linspace(-0.1, 0.15, 70))
    rays = np.stack([u.ravel(), v.ravel(), np.ones(u.size)], axis=1)
    rays /= np.linalg.norm(rays, axis=1, keepdims=True)
    tls_err, ray_err = [], []
    for _ in range(12):
        points = rays * (2.5 / (rays @ normal) + rng.normal(0.0, 0.015, len(rays)))[:, None]
        tls_normal, tls_offset = fit_plane(points)
        ray_normal, ray_offset, residuals = fit_plane_along_rays(points, tls_normal, tls_offset)
        tls_err.append(tls_normal - normal)
        ray_err.append(ray_normal - normal)
        assert abs(ray_offset - 2.5) < 0.003
        assert 0.013 < residuals.std() < 0.017
    # measured: 0.061 deg mean tilt of the total least squares planes, 0.009 deg along the rays
    assert np.degrees(np.linalg.norm(np.mean(tls_err, axis=0))) > 0.04
    assert np.degrees(np.linalg.norm(np.mean(ray_err, axis=0))) < 0.02


def test_report_draws_before_and_after(observations: list, tmp_path: Path) -> None:
    from tofnav_cli.calibration.report import extrinsic_report

    result = calibrate_extrinsic(observations, thesis_extrinsics().matrix)
    html = extrinsic_report(tmp_path, result, {"input": "board.mcap"}).read_text()
    assert "Laser points over the ToF cloud" in html and "After calibration black lies on green" in html
    assert html.count("data:image/png;base64,") == 1
    for o in observations:
        o.used = True

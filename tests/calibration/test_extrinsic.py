from pathlib import Path

import numpy as np
import pytest

from tofnav_cli.calibration.extrinsic import (
    calibrate_extrinsic,
    fit_plane,
    fit_plane_along_rays,
    observe_board,
    rotation_angle_deg,
    snippets,
)
from tofnav_cli.calibration.recording import read_frame_scan_pairs
from tofnav_cli.config import Config
from tofnav_cli.core.depth_correction import correct_frame
from tofnav_cli.core.transforms import matrix_from_quaternion
from tofnav_cli.errors import InputError
from tofnav_cli.io.calibration_files import load_depth_correction, thesis_extrinsics
from tofnav_cli.synth import calibration_captures as cc

from .conftest import truth


@pytest.fixture(scope="module")
def observations(board_laser: Path, depth_yaml: Path) -> list:
    corr = load_depth_correction(depth_yaml)
    return [observe_board(correct_frame(f, corr), s, 200.0, 5.0) for f, s in read_frame_scan_pairs(board_laser)]


def _true(board_laser: Path) -> np.ndarray:
    t = truth(board_laser)["extrinsic_true"]
    return matrix_from_quaternion(t["translation"], t["quaternion"])


def test_recovers_the_true_transform(observations: list, board_laser: Path) -> None:
    true = _true(board_laser)
    start = thesis_extrinsics(Config()).matrix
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
            calibrate_extrinsic(observations, thesis_extrinsics(Config()).matrix)
    finally:
        for o in observations:
            o.laser_points = o.laser_points - np.array([0.0, 0.0, 2.0])
            o.used = True


def test_too_few_laser_points_on_the_board(observations: list) -> None:
    saved = [o.laser_points for o in observations]
    start = thesis_extrinsics(Config()).matrix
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
        calibrate_extrinsic(alike, thesis_extrinsics(Config()).matrix)
    observations[0].used = True


def test_snippets() -> None:
    lines = snippets("front_laser", "camera", thesis_extrinsics(Config()).matrix)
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
    from tofnav_cli.report.calibration_report import extrinsic_report

    result = calibrate_extrinsic(observations, thesis_extrinsics(Config()).matrix)
    html = extrinsic_report(tmp_path, result, {"input": "board.mcap"}).read_text()
    assert "Laser returns against the ToF board planes" in html and "on the green band" in html
    assert html.count("data:image/png;base64,") == 1
    assert "ToF board points within 2 cm of the scan plane" in html and "mean of the pose" in html
    for o in observations:
        o.used = True


def _synthetic_observations(poses: list[np.ndarray], true: np.ndarray, seed: int) -> list:
    """Board observations made from the geometry alone: exact ToF planes, laser returns with 1 cm noise."""
    from tofnav_cli.calibration.extrinsic import BoardObservation
    from tofnav_cli.synth.laser import LaserParams

    laser = LaserParams()
    rng = np.random.default_rng(seed)
    beams = np.stack([np.cos(laser.angles()), np.sin(laser.angles()), np.zeros(laser.count)], axis=1)
    camera_from_laser = np.linalg.inv(true)
    gu, gv = np.meshgrid(np.linspace(0.0, 1.0, 21), np.linspace(0.0, 1.2, 25))
    grid = np.stack([gu.ravel(), gv.ravel(), np.zeros(gu.size), np.ones(gu.size)], axis=1)
    out = []
    for i, centre_pose in enumerate(poses):
        corner = centre_pose.copy()
        corner[:3, 3] -= centre_pose[:3, :3] @ np.array([0.5, 0.6, 0.0])
        hits = cc._render_rect(np.zeros(3), beams, corner, (1.0, 1.2), 0.7)[0]
        on = np.isfinite(hits)
        laser_points = beams[on] * (hits[on] + rng.normal(0.0, laser.noise_std_m, on.sum()))[:, None]
        board_cam = (grid @ corner.T @ camera_from_laser.T)[:, :3]
        normal = camera_from_laser[:3, :3] @ corner[:3, 2]
        offset = float(normal @ board_cam[0])
        if offset < 0:
            normal, offset = -normal, -offset
        out.append(BoardObservation(i, normal, offset, board_cam, laser_points))
    return out


def _pitch_deg(pose: np.ndarray) -> float:
    return float(np.degrees(np.arcsin(-pose[2, 2])))


def test_spread_design_is_stratified_and_pitched_both_ways() -> None:
    rng = np.random.default_rng(7)
    count = 20
    poses = [cc.slot_pose(slot, rng) for slot in cc.spread_board_slots(rng, count)]
    design = cc.PoseDesign()
    distance = np.array([np.hypot(p[0, 3], p[1, 3]) for p in poses])
    bearing = np.array([np.degrees(np.arctan2(p[1, 3], p[0, 3])) for p in poses])
    yaw = np.array([np.degrees(np.arctan2(p[1, 2], p[0, 2])) for p in poses])
    pitch = np.array([_pitch_deg(p) for p in poses])
    for values, (lo, hi) in ((distance, design.distance_m), (bearing, design.bearing_deg), (yaw, design.yaw_deg)):
        cells = np.floor((values - lo) / (hi - lo) * count).astype(int)
        assert sorted(cells.tolist()) == list(range(count))  # every cell of the range once
    magnitude = np.abs(pitch)
    cells = np.floor((magnitude - 20.0) / 10.0 * count).astype(int)
    assert sorted(cells.tolist()) == list(range(count))
    assert abs(int(np.sign(pitch).sum())) <= 1
    for side in (bearing < 0, bearing > 0):  # both pitch signs on both sides of the view
        assert (pitch[side] > 0).sum() >= count // 4 and (pitch[side] < 0).sum() >= count // 4


def test_spread_design_determines_roll_better_than_random_poses() -> None:
    true = cc.perturbed_extrinsic(thesis_extrinsics(Config()).matrix, 0)
    for seed in range(3):
        rng = np.random.default_rng([seed, 31])
        spread = [cc.slot_pose(slot, rng) for slot in cc.spread_board_slots(rng, 20)]
        random = cc.laser_board_poses(np.random.default_rng([seed, 32]), 20)
        a = calibrate_extrinsic(_synthetic_observations(spread, true, seed), thesis_extrinsics(Config()).matrix)
        b = calibrate_extrinsic(_synthetic_observations(random, true, seed), thesis_extrinsics(Config()).matrix)
        assert not a.warnings
        assert a.summary()["conditioning"]["weak_axes"] == []
        # roll about the laser's forward axis: std about 0.065 deg against about 0.11 deg
        assert a.rotation_std_deg[0] < 0.8 * b.rotation_std_deg[0]
        assert a.rotation_std_deg[0] < 0.09
        assert rotation_angle_deg(a.laser_to_camera, true) < 0.3


def test_level_boards_warn_of_a_weak_roll() -> None:
    true = cc.perturbed_extrinsic(thesis_extrinsics(Config()).matrix, 1)
    rng = np.random.default_rng(3)
    poses = [
        cc.board_pose(
            rng.uniform(1.0, 2.6), rng.uniform(-12, 12), rng.uniform(-40, 40), pitch, 0.0, -0.3, roll_in_plane=True
        )
        for pitch in np.tile([-4.0, 4.0], 10)
    ]
    start = thesis_extrinsics(Config()).matrix
    result = calibrate_extrinsic(_synthetic_observations(poses, true, 3), start, "weak.mcap")
    summary = result.summary()
    assert "roll" in summary["conditioning"]["weak_axes"]
    assert summary["conditioning"]["axis_std"]["roll"] > 0.1
    assert any("rotation about the laser's x axis (roll)" in w for w in summary["warnings"])
    assert all(w.startswith("weak.mcap: weakly observed by the 20 board poses") for w in summary["warnings"])
    assert "tilt the board forward and back" in summary["warnings"][0]


def test_unknown_pose_design(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="pose design 'grid', expected one of spread, random"):
        cc.write_board_laser_recording(tmp_path / "b.mcap", Config(), poses=5, design="grid")
    assert not list(tmp_path.iterdir())

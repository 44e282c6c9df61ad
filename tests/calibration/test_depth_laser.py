"""Depth calibration against the laser (thesis 3.1.3, figure 11) on synthetic wall-laser recordings."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from tofnav_cli.calibration import depth as dp
from tofnav_cli.cli.app import app
from tofnav_cli.config import Config
from tofnav_cli.core.camera import CameraModel
from tofnav_cli.core.frames import LaserScan, StampedTransform
from tofnav_cli.core.transforms import quaternion_from_matrix
from tofnav_cli.errors import InputError
from tofnav_cli.io.calibration_files import load_depth_correction
from tofnav_cli.io.truth_layout import truth_dir_for
from tofnav_cli.synth import calibration_captures as cc

runner = CliRunner()


@pytest.fixture(scope="module")
def recordings(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    base = tmp_path_factory.mktemp("wall_laser")
    fit = cc.write_wall_laser_recording(base / "wall.mcap", Config(), seed=3, step_m=0.25, frames_per_distance=1)
    check = cc.write_wall_laser_recording(
        base / "check.mcap", Config(), seed=4, step_m=0.5, frames_per_distance=1, noise_free=True, albedos=(0.2,)
    )
    return fit, check


@pytest.fixture(scope="module")
def command(recordings: tuple[Path, Path], tmp_path_factory: pytest.TempPathFactory) -> tuple[dict, Path, Path]:
    """``calibrate depth --reference laser`` on the fit recording, checked on the other; (summary, yaml, ext)."""
    base = tmp_path_factory.mktemp("depth_laser")
    assert runner.invoke(app, ["calibrate", "defaults", "-o", str(base / "def")]).exit_code == 0
    ext = base / "teo.yaml"
    ext.write_text((base / "def" / "teo_extrinsics.yaml").read_text())
    out = base / "calib" / "depth.yaml"
    result = _depth_cli(
        recordings[0], out, "--check", str(recordings[1]), "--extrinsic", str(ext), "--laser-topic", "/scan", "--json"
    )
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout), out, ext


def _truth(path: Path) -> dict:
    return json.loads((truth_dir_for(path) / "truth.json").read_text())


def test_laser_reference_matches_the_true_wall(recordings: tuple[Path, Path]) -> None:
    result = dp.read_laser_wall_recording(recordings[0], Config())
    assert result.extrinsic_source.endswith("/tf_static")
    assert result.stats.frames == 54 and result.stats.frames_without_wall == 0 and result.stats.stops == 27
    truth_data, _ = dp.read_truth_wall_recording(recordings[0], Config())
    assert truth_data.true_range.shape == result.data.true_range.shape
    both = (result.data.count > 0) & (truth_data.count > 0)
    diff = result.data.true_range[both] - truth_data.true_range[both]
    assert np.sqrt(np.mean(diff**2)) < 0.002
    turns = {f["stop"]: f["turn_rad"] for f in _truth(recordings[0])["frames"]}
    assert max(abs(t) for t in turns.values()) > np.deg2rad(5.0)  # the wall is not square to the camera


def test_systematic_error_after_laser_correction_is_under_5_mm(
    recordings: tuple[Path, Path], command: tuple[dict, Path, Path]
) -> None:
    corr = load_depth_correction(command[1])
    check, _ = dp.read_truth_wall_recording(recordings[1], Config())
    stats = dp.evaluate_correction(check, corr)
    assert stats["rms_before_m"] > 0.015
    assert stats["rms_after_m"] < 0.005
    assert max(abs(v) for v in stats["mean_error_after_m"]) < 0.002
    assert corr.valid_range_m[0] < 0.55 and corr.valid_range_m[1] > 7.0
    amplitudes = {k: np.hypot(a, b) for k, a, b in zip(corr.harmonics, corr.cos_m, corr.sin_m, strict=True)}
    assert max(amplitudes, key=amplitudes.get) == 4
    assert amplitudes[4] == pytest.approx(_truth(recordings[0])["wiggling_amplitude_m"], rel=0.1)


def test_fit_line_of_a_scan() -> None:
    angles = np.deg2rad(-135.0) + np.deg2rad(0.25) * np.arange(1081)
    normal = np.array([np.cos(0.2), np.sin(0.2)])
    with np.errstate(divide="ignore"):
        ranges = 3.0 / (np.cos(angles) * normal[0] + np.sin(angles) * normal[1])
    ranges = np.where(ranges > 0, ranges, np.inf)
    ranges[500:520] = 1.0  # something standing in front of the wall
    scan = LaserScan(0, "front_laser", float(angles[0]), float(np.deg2rad(0.25)), 0.05, 30.0, ranges)
    line = dp.fit_wall_line(scan, (-0.6, 0.6))
    assert line is not None
    assert line.offset_m == pytest.approx(3.0, abs=1e-6)
    assert line.normal == pytest.approx(normal, abs=1e-6)
    assert dp.fit_wall_line(scan, (2.6, 2.7)) is None


def _tiny_recording(path: Path, *, scan: bool, wall_seen: bool, stops: int = 10) -> Path:
    """A small recording of a wall square to the camera: depth, amplitude, camera_info, scan, tf_static."""
    from tofnav_cli.io.writer import RecordingWriter

    camera = CameraModel(24, 20, 30.0, 30.0, 11.5, 9.5)
    laser_from_camera = cc.thesis_laser_to_camera(Config())
    with RecordingWriter(path) as out:
        tf = StampedTransform(
            0,
            "front_laser",
            "camera",
            laser_from_camera[:3, 3].copy(),
            quaternion_from_matrix(laser_from_camera),
            static=True,
        )
        out.write("/tf_static", "tf2_msgs/msg/TFMessage", out.msgs.tf_message([tf]), cc.START_NS)
        for i in range(stops):
            stamp = cc.START_NS + (i + 1) * 100_000_000
            dist = 1.0 + 0.5 * i
            normal, offset = cc.wall_plane_in_camera(
                np.array([1.0, 0.0, 0.0]), float(laser_from_camera[0, 3] + dist), laser_from_camera
            )
            ranges = dp.plane_ranges(camera.pixel_rays(), normal, offset)
            depth = (ranges * camera.pixel_rays()[..., 2]).astype(np.float32)
            amp = np.full(depth.shape, 800.0, np.float32)
            for topic, image in (("/camcube/depth", depth), ("/camcube/amplitude", amp)):
                msg = out.msgs.image(stamp, "camera", image, "32FC1")
                out.write(topic, "sensor_msgs/msg/Image", msg, stamp)
            info = out.msgs.camera_info(stamp, "camera", camera)
            out.write("/camcube/camera_info", "sensor_msgs/msg/CameraInfo", info, stamp)
            if scan:
                beams = np.full(1081, np.inf, np.float32)
                if wall_seen:
                    angles = np.deg2rad(-135.0) + np.deg2rad(0.25) * np.arange(1081)
                    with np.errstate(divide="ignore"):
                        hit = (laser_from_camera[0, 3] + dist) / np.cos(angles)
                    beams = np.where((hit > 0) & (hit < 30.0), hit, np.inf).astype(np.float32)
                s = LaserScan(stamp, "front_laser", np.deg2rad(-135.0), np.deg2rad(0.25), 0.05, 30.0, beams)
                out.write("/scan", "sensor_msgs/msg/LaserScan", out.msgs.laser_scan(s), stamp)
    return path


def _depth_cli(recording: Path, out: Path, *extra: str):
    args = ["calibrate", "depth", str(recording), "--reference", "laser", "-o", str(out), *extra]
    return runner.invoke(app, args)


@pytest.mark.parametrize(
    ("kind", "message"),
    [
        ("no_scan", "no LaserScan messages"),
        ("unseen", "sees no wall in front of the camera"),
        ("few", "8 or more distances, got 5"),
    ],
)
def test_bad_laser_wall_input_exits_2_and_writes_nothing(tmp_path: Path, kind: str, message: str) -> None:
    rec = tmp_path / "rec.mcap"
    if kind == "few":
        _tiny_recording(rec, scan=True, wall_seen=True, stops=5)
    else:
        _tiny_recording(rec, scan=kind != "no_scan", wall_seen=False)
    before = rec.read_bytes()
    out = tmp_path / "depth.yaml"
    result = _depth_cli(rec, out)
    assert result.exit_code == 2, result.output
    assert message in result.stderr and len(result.stderr.strip().splitlines()) == 1
    assert not out.exists() and rec.read_bytes() == before
    with pytest.raises(InputError, match=message):
        dp.read_laser_wall_recording(rec, Config())


def test_tiny_square_wall_without_error_fits_zero(tmp_path: Path) -> None:
    rec = _tiny_recording(tmp_path / "ok.mcap", scan=True, wall_seen=True)
    result = dp.read_laser_wall_recording(rec, Config())
    corr = dp.fit_laser_depth_correction(result.data, result.unambiguous_range_m, amplitude_term=False)
    assert result.stats.stops == 10
    assert corr.fit["rms_after_m"] < 1e-4
    assert abs(corr.global_error(np.array([2.0]), np.array([800.0]))[0]) < 1e-4


def test_extrinsic_file_with_other_frames_is_refused(tmp_path: Path) -> None:
    rec = _tiny_recording(tmp_path / "ok.mcap", scan=True, wall_seen=True)
    ext = tmp_path / "ext.yaml"
    ext.write_text("parent_frame: base_link\nchild_frame: camera\ntranslation: [0, 0, 0]\nrotation_rpy: [0, 0, 0]\n")
    result = _depth_cli(rec, tmp_path / "d.yaml", "--extrinsic", str(ext))
    assert result.exit_code == 2
    assert "expected front_laser -> camera" in result.stderr
    result = _depth_cli(rec, tmp_path / "d.yaml", "--distances", str(ext))
    assert result.exit_code == 2 and "--distances is for --reference known" in result.stderr


def test_depth_laser_command(command: tuple[dict, Path, Path]) -> None:
    summary, out, ext = command
    assert summary["reference"] == "laser" and summary["extrinsic"] == str(ext)
    assert summary["distances"] == 27 and summary["frames_without_wall"] == 0
    assert summary["check_rms_before_m"] > 0.015 and summary["check_rms_after_m"] < 0.005
    corr = load_depth_correction(out)
    assert corr.fit["reference"] == "laser" and corr.pixel_offset_m is not None
    assert corr.fit["check"]["rms_after_m"] == pytest.approx(summary["check_rms_after_m"])


def test_synth_wall_laser_command(tmp_path: Path) -> None:
    out = tmp_path / "w.mcap"
    result = runner.invoke(
        app, ["calibrate", "synth", "wall-laser", "-o", str(out), "--step", "1.0", "--frames", "1", "--seed", "2"]
    )
    assert result.exit_code == 0, result.output
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with out.open("rb") as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        topics = {}
        for _, channel, _, msg in reader.iter_decoded_messages():
            topics.setdefault(channel.topic, msg)
    assert set(topics) == {"/camcube/depth", "/camcube/amplitude", "/camcube/camera_info", "/scan", "/tf_static"}
    assert topics["/scan"].header.frame_id == "front_laser"
    frames = _truth(out)["frames"]
    assert len(frames) == 7 * 2 and {f["wall_distance_m"] for f in frames} == {0.5 + i for i in range(7)}
    result = runner.invoke(app, ["calibrate", "synth", "wall-laser", "-o", str(tmp_path / "x.mcap"), "--step", "0"])
    assert result.exit_code == 2


def _wall_frames(keep: list[float], seed: int) -> tuple[CameraModel, list[tuple[np.ndarray, np.ndarray, tuple]]]:
    """Stops of a wall square to the optical axis at 1, 1.5, 2 .. m; at stop k only ``keep[k]`` of the
    pixels return, every return exactly on the wall."""
    camera = cc.thesis_camera(Config())
    rays = camera.pixel_rays()
    normal = np.array([0.0, 0.0, 1.0])
    rng = np.random.default_rng(seed)
    frames = []
    for k, fraction in enumerate(keep):
        offset = 1.0 + 0.5 * k
        ranges = dp.plane_ranges(rays, normal, offset)
        returned = rng.random(ranges.shape) < fraction
        frames += [(np.where(returned, ranges, np.nan), np.where(returned, 500.0, 0.0), (normal, offset))] * 2
    return camera, frames


def test_a_stop_with_few_returns_is_judged_on_the_pixels_that_returned() -> None:
    camera, frames = _wall_frames([1.0] * 7 + [0.3], 0)  # the last stop: 70 % without a return
    stats = dp.PlaneWallStats()
    dp.accumulate_plane_wall(frames, camera, 7.49, "mem", stats)
    assert stats.stops == 8 and stats.stops_rejected == []


def test_a_stop_with_almost_no_returns_is_rejected() -> None:
    camera, frames = _wall_frames([1.0] * 8 + [0.001], 1)
    stats = dp.PlaneWallStats()
    dp.accumulate_plane_wall(frames, camera, 7.49, "mem", stats)
    assert stats.stops == 8
    assert [r["reason"] for r in stats.stops_rejected] == ["too few ToF returns"]

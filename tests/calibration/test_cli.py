import json
import re
from pathlib import Path

import numpy as np
from typer.testing import CliRunner

from tofnav_cli.cli.app import app
from tofnav_cli.io.calibration_files import load_camera_info_yaml, load_depth_correction, load_extrinsics_yaml

from .conftest import CalibrationRun, truth

runner = CliRunner()


def test_intrinsics_command(intrinsics_run: CalibrationRun, board_views: Path) -> None:
    summary = intrinsics_run.summary
    assert summary["views_used"] >= 10 and summary["rms_reprojection_px"] < 0.3
    assert {"views", "coverage", "std_devs", "distortion_terms"} <= set(summary)
    cam = load_camera_info_yaml(intrinsics_run.output)
    assert abs(cam.fx / truth(board_views)["camera"]["fx"] - 1) < 0.006
    assert (intrinsics_run.report_dir / "intrinsics.html").stat().st_size > 10_000


def test_intrinsics_bad_input_writes_nothing(tmp_path: Path) -> None:
    import cv2

    folder = tmp_path / "blank"
    folder.mkdir()
    for i in range(3):
        cv2.imwrite(str(folder / f"{i}.png"), np.full((60, 80), 100, np.uint8))
    out = tmp_path / "x.yaml"
    result = runner.invoke(
        app, ["calibrate", "intrinsics", str(folder), "--board", "8x6", "--square", "0.03", "-o", str(out)]
    )
    assert result.exit_code == 2
    assert "no 8x6 board found" in result.stderr and len(result.stderr.strip().splitlines()) == 1
    assert not out.exists()
    result = runner.invoke(app, ["calibrate", "intrinsics", str(folder), "--board", "eight", "--square", "0.03"])
    assert result.exit_code == 2


def test_depth_command(depth_run: CalibrationRun) -> None:
    # the noise-free check capture's per-pixel RMS is its systematic error: under 5 mm after correction
    figures = re.findall(r"^check \S+: per-pixel error.*: ([\d.]+) mm -> ([\d.]+) mm$", depth_run.stdout, re.MULTILINE)
    assert len(figures) == 1, depth_run.stdout
    before, after = map(float, figures[0])
    assert after < 5.0 < before
    assert depth_run.stdout.splitlines()[-1] == str(depth_run.output)
    assert load_depth_correction(depth_run.output).pixel_offset_m.shape == (204, 204)


def test_depth_without_distances(tmp_path: Path, wall_captures: tuple[Path, Path]) -> None:
    import shutil

    copy = tmp_path / "wall"
    shutil.copytree(wall_captures[1], copy)
    result = runner.invoke(app, ["calibrate", "depth", str(copy), "-o", str(tmp_path / "d.yaml")])
    assert result.exit_code == 2 and "no wall distances" in result.stderr
    assert not (tmp_path / "d.yaml").exists()


def test_extrinsic_command(board_laser: Path, depth_yaml: Path, tmp_path: Path) -> None:
    depth = depth_yaml
    out = tmp_path / "extrinsics.yaml"
    result = runner.invoke(
        app,
        [
            "calibrate",
            "extrinsic",
            str(board_laser),
            "--depth-correction",
            str(depth),
            "-o",
            str(out),
            "--report",
            str(tmp_path / "rep"),
        ],
    )
    assert result.exit_code == 0, result.output
    assert f"initial transform: {board_laser} /tf_static" in result.stdout and "<joint" in result.stdout
    ext = load_extrinsics_yaml(out)
    t = truth(board_laser)["extrinsic_true"]
    assert np.linalg.norm(ext.matrix[:3, 3] - np.array(t["translation"])) < 0.008
    assert {"residuals", "per_pose", "uncertainty", "urdf"} <= set(ext.extra)
    assert (tmp_path / "rep" / "extrinsic.html").is_file()


def test_extrinsic_bad_topic(board_laser: Path, tmp_path: Path) -> None:
    out = tmp_path / "e.yaml"
    result = runner.invoke(app, ["calibrate", "extrinsic", str(board_laser), "--laser-topic", "/nope", "-o", str(out)])
    assert result.exit_code == 2 and "--laser-topic /nope: no such topic" in result.stderr
    assert not out.exists()


def test_defaults_and_synth_commands(tmp_path: Path) -> None:
    result = runner.invoke(app, ["calibrate", "defaults", "-o", str(tmp_path / "calib")])
    assert result.exit_code == 0
    repo = Path(__file__).resolve().parents[2]
    for name in ("camcube_thesis.yaml", "teo_extrinsics.yaml"):
        assert (tmp_path / "calib" / name).read_text() == (repo / "calib" / name).read_text()
    result = runner.invoke(
        app, ["calibrate", "synth", "board", "-o", str(tmp_path / "b"), "--poses", "2", "--seed", "9"]
    )
    assert result.exit_code == 0, result.output
    assert len(list((tmp_path / "b").glob("*.png"))) == 2
    assert len(json.loads((tmp_path / "b.truth" / "truth.json").read_text())["board_poses"]) == 2
    assert runner.invoke(app, ["calibrate", "synth", "cube", "-o", str(tmp_path / "c")]).exit_code == 2
    result = runner.invoke(app, ["calibrate", "synth", "board", "-o", str(tmp_path / "b.mcap"), "--poses", "3"])
    assert result.exit_code == 0, result.output
    from tofnav_cli.calibration.recording import read_amplitude_images

    assert len(read_amplitude_images(tmp_path / "b.mcap")) == 3


def test_intrinsics_from_a_recording(board_views: Path, intrinsics_run: CalibrationRun, tmp_path: Path) -> None:
    from tofnav_cli.calibration.intrinsics import load_image_folder
    from tofnav_cli.io.writer import RecordingWriter

    rec = tmp_path / "amp.bag"
    with RecordingWriter(rec) as out:
        for i, (_, image) in enumerate(load_image_folder(board_views)):
            stamp = 1_000_000_000 * (i + 1)
            msg = out.msgs.image(stamp, "camera", image.astype(np.float32), "32FC1")
            out.write("/camcube/amplitude", "sensor_msgs/msg/Image", msg, stamp)
    target = tmp_path / "cam.yaml"
    result = runner.invoke(
        app,
        [
            "calibrate",
            "intrinsics",
            str(rec),
            "--board",
            "8x6",
            "--square",
            "0.05",
            "-o",
            str(target),
            "--json",
        ],
    )
    assert result.exit_code == 0, result.output
    assert json.loads(result.stdout)["camera"] == intrinsics_run.summary["camera"]


def test_synth_board_laser_noise_flag(tmp_path: Path) -> None:
    bad = runner.invoke(
        app, ["calibrate", "synth", "board-laser", "-o", str(tmp_path / "b.mcap"), "--laser-noise", "-1"]
    )
    assert bad.exit_code == 2 and "--laser-noise -1.0: expected 0 .. 0.5 m" in bad.stderr
    assert not (tmp_path / "b.mcap").exists()
    good = runner.invoke(
        app,
        ["calibrate", "synth", "board-laser", "-o", str(tmp_path / "q.mcap"), "--poses", "5", "--laser-noise", "0"],
    )
    assert good.exit_code == 0, good.output
    truth = json.loads((tmp_path / "q.mcap.truth" / "truth.json").read_text())
    assert truth["laser"]["noise_m"] == 0.0


def test_extrinsic_prints_a_warning_line_for_a_weak_axis(tmp_path: Path) -> None:
    bad = runner.invoke(
        app, ["calibrate", "synth", "board-laser", "-o", str(tmp_path / "g.mcap"), "--pose-design", "grid"]
    )
    assert bad.exit_code == 2 and "'grid' is not one of 'spread', 'random'" in bad.stderr
    assert not (tmp_path / "g.mcap").exists()
    rec = tmp_path / "few.mcap"
    made = runner.invoke(
        app, ["calibrate", "synth", "board-laser", "-o", str(rec), "--poses", "8", "--pose-design", "random"]
    )
    assert made.exit_code == 0, made.output
    out = tmp_path / "ext.yaml"
    result = runner.invoke(app, ["calibrate", "extrinsic", str(rec), "-o", str(out), "--json"])
    assert result.exit_code == 0, result.output
    lines = [line for line in result.stderr.splitlines() if line.startswith("tofnav: warning: ")]
    assert lines and all("weakly observed by the 8 board poses" in line for line in lines)
    assert json.loads(result.stdout)["warnings"] == [line.removeprefix("tofnav: warning: ") for line in lines]
    assert out.exists()


def _renamed_frames_recording(path: Path) -> Path:
    """A board-laser recording whose scans are in laser_front and depth images in tof_optical, with the
    TF chain between them in /tf_static."""
    import dataclasses

    from tofnav_cli.config import Config
    from tofnav_cli.synth.calibration_captures import write_board_laser_recording

    config = Config()
    names = {"front_laser": "laser_front", "camera": "tof_optical"}
    chain = [
        dataclasses.replace(t, parent=names.get(t.parent, t.parent), child=names.get(t.child, t.child))
        for t in config.frames.tf_chain
    ]
    config.frames = dataclasses.replace(config.frames, laser_frame="laser_front", tf_chain=chain)
    config.camera = dataclasses.replace(config.camera, frame_id="tof_optical")
    return write_board_laser_recording(path, config, seed=2, poses=8)


def test_extrinsic_frames_come_from_the_headers(tmp_path: Path) -> None:
    rec = _renamed_frames_recording(tmp_path / "renamed.mcap")
    out = tmp_path / "ext.yaml"
    result = runner.invoke(app, ["calibrate", "extrinsic", str(rec), "-o", str(out)])
    assert result.exit_code == 0, result.output
    ext = load_extrinsics_yaml(out)
    assert (ext.parent_frame, ext.child_frame) == ("laser_front", "tof_optical")
    assert "--frame-id laser_front --child-frame-id tof_optical" in ext.extra["static_transform_publisher_ros2"]
    assert ext.extra["initial"]["source"] == f"{rec} /tf_static"
    assert "laser_front -> tof_optical" in result.stdout
    renamed = tmp_path / "named.yaml"
    flags = ["--parent-frame", "base_laser", "--child-frame", "camcube_optical_frame"]
    result = runner.invoke(app, ["calibrate", "extrinsic", str(rec), *flags, "-o", str(renamed), "--json"])
    assert result.exit_code == 0, result.output
    named = load_extrinsics_yaml(renamed)
    assert (named.parent_frame, named.child_frame) == ("base_laser", "camcube_optical_frame")
    assert '<child link="camcube_optical_frame"/>' in json.loads(result.stdout)["snippets"]["urdf"]
    assert np.allclose(named.matrix, ext.matrix)
    # a start between other frames than the data's is refused, naming both
    start = tmp_path / "start.yaml"
    start.write_text((Path(__file__).resolve().parents[2] / "calib" / "teo_extrinsics.yaml").read_text())
    bad = runner.invoke(
        app, ["calibrate", "extrinsic", str(rec), "--initial", str(start), "-o", str(tmp_path / "b.yaml")]
    )
    assert bad.exit_code == 2
    assert "front_laser -> camera, expected laser_front -> tof_optical" in bad.stderr
    assert not (tmp_path / "b.yaml").exists()

from pathlib import Path

import numpy as np
import pytest
from ruamel.yaml import YAML

from tofnav_cli.config import Config
from tofnav_cli.core.camera import CameraModel
from tofnav_cli.core.transforms import matrix_from_rpy
from tofnav_cli.errors import InputError
from tofnav_cli.io import calibration_files as files

REPO = Path(__file__).resolve().parents[2]
LAYOUT = [
    "image_width",
    "image_height",
    "camera_name",
    "camera_matrix",
    "distortion_model",
    "distortion_coefficients",
    "rectification_matrix",
    "projection_matrix",
]


def test_committed_defaults_are_generated_from_config() -> None:
    for name, text in files.default_files(Config()).items():
        assert (REPO / "calib" / name).read_text(encoding="utf-8") == text, (
            f"calib/{name}: run tofnav calibrate defaults"
        )


def test_camera_info_layout_and_round_trip(tmp_path: Path) -> None:
    cam = CameraModel(204, 204, 280.1, 282.2, 94.5, 115.3, (-0.4, 0.2, 0.001, -0.002, 0.0))
    path = tmp_path / "cam.yaml"
    path.write_text(files.camera_info_yaml(cam, "camcube"))
    data = YAML(typ="safe").load(path.read_text())
    assert list(data) == LAYOUT
    assert data["camera_matrix"]["rows"] == 3 and len(data["camera_matrix"]["data"]) == 9
    assert data["projection_matrix"]["cols"] == 4 and len(data["projection_matrix"]["data"]) == 12
    assert data["distortion_model"] == "plumb_bob"
    assert files.load_camera_info_yaml(path) == cam


def test_extrinsics_round_trip(tmp_path: Path) -> None:
    m = matrix_from_rpy([0.1, -0.02, 0.03], [-2.0, 0.05, -1.5])
    ext = files.Extrinsics(
        "front_laser", "camera", m, {"residuals": {"rms_m": 0.004, "per_pose_rms_m": [0.003, 0.005]}}
    )
    path = tmp_path / "ext.yaml"
    path.write_text(files.extrinsics_yaml(ext))
    back = files.load_extrinsics_yaml(path)
    assert (back.parent_frame, back.child_frame) == ("front_laser", "camera")
    assert np.allclose(back.matrix, m, atol=1e-12)
    assert back.extra["residuals"]["per_pose_rms_m"] == [0.003, 0.005]
    data = YAML(typ="safe").load(path.read_text())
    assert {"parent_frame", "child_frame", "translation", "rotation_rpy", "rotation_quaternion"} <= set(data)


def test_thesis_defaults_match_config() -> None:
    cfg = Config()
    cam = files.thesis_intrinsics(cfg)
    assert (cam.fx, cam.fy, cam.cx, cam.cy) == (
        cfg.intrinsics.fx,
        cfg.intrinsics.fy,
        cfg.intrinsics.cx,
        cfg.intrinsics.cy,
    )
    ext = files.load_extrinsics_yaml(REPO / "calib" / files.EXTRINSICS_FILE)
    assert np.allclose(ext.matrix, matrix_from_rpy([0.13, 0.0, 0.0], [-2.090, 0.0, -1.5707]))


def test_a_directory_is_read_by_content(tmp_path: Path) -> None:
    files.write_default_files(tmp_path, Config())
    calib = files.load_calibration(tmp_path)
    assert calib.camera_file == tmp_path / files.INTRINSICS_FILE and calib.depth is None
    assert calib.extrinsics is not None and calib.extrinsics.source == tmp_path / files.EXTRINSICS_FILE
    (tmp_path / "second.yaml").write_text(files.camera_info_yaml(CameraModel(10, 8, 5, 5, 4, 3), "x"))
    with pytest.raises(InputError, match="a second intrinsics file"):
        files.load_calibration(tmp_path)


def test_a_file_in_another_encoding_is_one_line(tmp_path: Path) -> None:
    path = tmp_path / "cam.yaml"
    path.write_text(files.camera_info_yaml(CameraModel(10, 8, 5, 5, 4, 3), "x"), encoding="utf-16")
    with pytest.raises(InputError, match="not UTF-8"):
        files.load_camera_info_yaml(path)


def test_bad_calibration_files(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("image_width: 4\nimage_height: 3\ncamera_matrix: {rows: 2, cols: 2, data: [1, 0, 0, 1]}\n")
    with pytest.raises(InputError, match="camera_matrix"):
        files.load_camera_info_yaml(bad)
    with pytest.raises(InputError, match="not found"):
        files.load_extrinsics_yaml(tmp_path / "missing.yaml")
    with pytest.raises(InputError, match="directory"):
        files.load_calibration(bad)

from pathlib import Path

import numpy as np
import pytest

from tofnav_cli.chain.calib_inputs import correct_depth
from tofnav_cli.config import Config
from tofnav_cli.core.camera import CameraModel
from tofnav_cli.core.depth_correction import DepthCorrection
from tofnav_cli.core.frames import ToFFrame
from tofnav_cli.errors import InputError
from tofnav_cli.io.calibration_files import depth_correction_yaml, load_calibration, write_default_files


def constant_correction(offset_m: float) -> DepthCorrection:
    return DepthCorrection(
        unambiguous_range_m=7.4948,
        constant_m=offset_m,
        slope=0.0,
        cos_m=[0.0, 0.0],
        sin_m=[0.0, 0.0],
        amplitude_term_m=0.0,
        pixel_offset_m=None,
        harmonics=[4, 8],
    )


def test_directory_of_every_kind(tmp_path: Path) -> None:
    write_default_files(tmp_path, Config())
    (tmp_path / "my-depth.yaml").write_text(depth_correction_yaml(constant_correction(0.02)))
    (tmp_path / "notes.yaml").write_text("comment: not a calibration\n")
    calib = load_calibration(tmp_path)
    assert calib.camera is not None and calib.camera.width == 204
    assert calib.extrinsics is not None and calib.extrinsics.child_frame == "camera"
    assert calib.depth_file == tmp_path / "my-depth.yaml"
    assert calib.not_applied == [tmp_path / "notes.yaml"]
    assert calib.describe()["depth_correction"].endswith("my-depth.yaml")


def test_depth_correction_moves_points_along_their_rays(tmp_path: Path) -> None:
    (tmp_path / "depth.yaml").write_text(depth_correction_yaml(constant_correction(0.02)))
    calib = load_calibration(tmp_path)
    cam = CameraModel(8, 6, 10.0, 10.0, 3.5, 2.5)
    frame = ToFFrame.from_points(0, "camera", cam.radial_to_points(np.full((6, 8), 2.0)), np.full((6, 8), 500.0))
    corrected = correct_depth(frame, calib)
    assert np.allclose(corrected.range_m, 1.98, atol=1e-5)
    assert np.allclose(np.cross(corrected.points.reshape(-1, 3), frame.points.reshape(-1, 3)), 0.0, atol=1e-5)


def test_directory_without_calibration_files(tmp_path: Path) -> None:
    (tmp_path / "notes.yaml").write_text("comment: nothing\n")
    with pytest.raises(InputError, match="no intrinsics"):
        load_calibration(tmp_path)

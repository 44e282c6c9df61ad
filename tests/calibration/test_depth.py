from pathlib import Path

import numpy as np
import pytest
from ruamel.yaml import YAML

from tofnav_cli.calibration.depth import accumulate_wall, evaluate_correction, read_wall_capture
from tofnav_cli.core.camera import CameraModel
from tofnav_cli.core.depth_correction import DepthCorrection, apply_depth_correction, correct_frame
from tofnav_cli.core.frames import ToFFrame
from tofnav_cli.errors import InputError
from tofnav_cli.io.calibration_files import depth_correction_from, depth_correction_yaml, load_depth_correction

from .conftest import truth


@pytest.fixture(scope="module")
def fitted(depth_yaml: Path) -> tuple[DepthCorrection, float]:
    corr = load_depth_correction(depth_yaml)
    return corr, corr.unambiguous_range_m


def test_systematic_error_after_correction_is_under_5_mm(fitted: tuple[DepthCorrection, float], wall_captures) -> None:
    clean, _ = read_wall_capture(wall_captures[1])
    stats = evaluate_correction(clean, fitted[0])
    assert truth(wall_captures[1])["wall"]["noise_free"]
    assert stats["rms_before_m"] > 0.015
    assert stats["rms_after_m"] < 0.005
    assert max(abs(v) for v in stats["mean_error_after_m"]) < 0.006


def test_wiggling_of_period_l_over_4_is_found(fitted: tuple[DepthCorrection, float], wall_captures) -> None:
    corr = fitted[0]
    amplitudes = {k: np.hypot(a, b) for k, a, b in zip(corr.harmonics, corr.cos_m, corr.sin_m, strict=True)}
    assert max(amplitudes, key=amplitudes.get) == 4
    assert amplitudes[4] == pytest.approx(truth(wall_captures[0])["wiggling_amplitude_m"], rel=0.25)


def test_yaml_round_trip(fitted: tuple[DepthCorrection, float], tmp_path: Path) -> None:
    corr = fitted[0]
    text = depth_correction_yaml(corr)
    back = depth_correction_from(YAML(typ="safe").load(text), "depth.yaml")
    assert back.cos_m == corr.cos_m and back.harmonics == corr.harmonics
    assert back.pixel_offset_m is not None and corr.pixel_offset_m is not None
    assert np.array_equal(back.pixel_offset_m, corr.pixel_offset_m)
    d = np.full(corr.pixel_offset_m.shape, 2.3)
    assert np.array_equal(apply_depth_correction(d, d * 100, back), apply_depth_correction(d, d * 100, corr))


def test_apply_is_pure_and_keeps_nan() -> None:
    corr = DepthCorrection(7.5, 0.01, 0.0, [0.0], [0.02], 0.0, np.full((2, 3), 0.001, np.float32), harmonics=[4])
    d = np.array([[1.0, np.nan, 2.0], [3.0, 4.0, 5.0]])
    before = d.copy()
    out = apply_depth_correction(d, np.ones_like(d), corr)
    assert np.array_equal(d, before, equal_nan=True)
    assert np.isnan(out[0, 1])
    expected = 1.0 - (0.01 + 0.02 * np.sin(2 * np.pi * 4 * 1.0 / 7.5) + 0.001)
    assert out[0, 0] == pytest.approx(expected, abs=1e-6)
    with pytest.raises(InputError, match="3x2 images"):
        apply_depth_correction(np.ones((4, 4)), np.ones((4, 4)), corr)


def test_correct_frame_moves_points_along_rays() -> None:
    cam = CameraModel(3, 2, 2.0, 2.0, 1.0, 0.5)
    frame = ToFFrame.from_points(0, "camera", cam.radial_to_points(np.full((2, 3), 2.0)), np.ones((2, 3)), camera=cam)
    corr = DepthCorrection(7.5, 0.1, 0.0, [0.0], [0.0], 0.0, None, harmonics=[4])
    out = correct_frame(frame, corr)
    assert np.allclose(out.range_m, 1.9, atol=1e-5)
    assert np.allclose(np.cross(out.points, frame.points), 0.0, atol=1e-5)


def test_too_few_distances() -> None:
    cam = CameraModel(4, 3, 3.0, 3.0, 1.5, 1.0)
    frames = [(np.full((3, 4), d), np.full((3, 4), 500.0), d) for d in (1.0, 2.0, 3.0)]
    with pytest.raises(InputError, match="8 or more distances, got 3"):
        accumulate_wall(frames, cam, 7.5)

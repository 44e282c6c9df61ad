"""Real photographs of a checkerboard from an ordinary camera (OpenCV's sample data, tests/data/SOURCES.md):
tofnav's calibration against OpenCV's own pipeline on the same images."""

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from tofnav_cli.cli.app import app
from tofnav_cli.io.calibration_files import load_camera_info_yaml

DATA = Path(__file__).resolve().parents[1] / "data"
PHOTOS = DATA / "opencv-left"
PATTERN = (9, 6)
SQUARE = 0.025
runner = CliRunner()


def plain_opencv(files: list[Path]) -> tuple[float, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """OpenCV's calibration sample: classic detector, 11 x 11 cornerSubPix, calibrateCamera (k3 fixed)."""
    objp = np.zeros((PATTERN[0] * PATTERN[1], 3), np.float32)
    objp[:, :2] = np.mgrid[0 : PATTERN[0], 0 : PATTERN[1]].T.reshape(-1, 2) * SQUARE
    corners = []
    for f in files:
        image = cv2.imread(str(f), cv2.IMREAD_GRAYSCALE)
        found, pts = cv2.findChessboardCorners(image, PATTERN)
        assert found, f
        criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 0.01)
        corners.append(cv2.cornerSubPix(image, pts, (11, 11), (-1, -1), criteria))
    rms, k, d, _, _, std, _, per_view = cv2.calibrateCameraExtended(
        [objp] * len(corners), corners, (640, 480), None, None, flags=cv2.CALIB_FIX_K3
    )
    return float(rms), k, d.ravel(), std.ravel(), per_view.ravel()


@pytest.fixture(scope="module")
def ours(tmp_path_factory: pytest.TempPathFactory) -> dict:
    out = tmp_path_factory.mktemp("photos") / "left.yaml"
    args = ["calibrate", "intrinsics", str(PHOTOS), "--board", "9x6", "--square", str(SQUARE), "-o", str(out)]
    result = runner.invoke(app, [*args, "--json"])
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)
    summary["file"] = load_camera_info_yaml(out)
    return summary


def test_every_photograph_is_used_with_subpixel_residuals(ours: dict) -> None:
    assert ours["views_used"] == 13 and ours["views_rejected"] == 0
    assert ours["distortion_terms"] == "k1 k2 p1 p2"
    assert ours["rms_reprojection_px"] < 0.25
    camera = ours["file"]
    assert (camera.width, camera.height, camera.distortion_model) == (640, 480, "plumb_bob")
    assert camera.fx == pytest.approx(ours["camera"]["fx"], rel=1e-9)


def test_the_same_camera_as_opencvs_own_pipeline(ours: dict) -> None:
    files = sorted(PHOTOS.glob("*.jpg"))
    _, _, _, _, per_view = plain_opencv(files)
    # OpenCV's corners in one photograph (left02) are off by several pixels: its own per-view error
    # stands out (above 3 x the median); any user of the sample leaves that view out
    consistent = [f for f, e in zip(files, per_view, strict=True) if e <= 3 * np.median(per_view)]
    assert [f.name for f in files if f not in consistent] == ["left02.jpg"]
    rms, k, d, std, _ = plain_opencv(consistent)
    cam, mine = ours["camera"], ours["std_devs"]
    for name, value, index in (
        ("fx", k[0, 0], 0),
        ("fy", k[1, 1], 1),
        ("cx", k[0, 2], 2),
        ("cy", k[1, 2], 3),
    ):
        assert abs(cam[name] - value) <= 3 * np.hypot(mine[name], std[index]), name
    assert abs(cam["distortion"][0] - d[0]) <= 3 * np.hypot(mine["k1"], std[4])
    assert ours["rms_reprojection_px"] < rms  # tofnav's corners fit the same model more closely


def test_near_opencvs_shipped_calibration_of_the_same_photographs(ours: dict) -> None:
    stored = cv2.FileStorage(str(DATA / "opencv-left-intrinsics.yml"), cv2.FILE_STORAGE_READ)
    k = stored.getNode("camera_matrix").mat()
    assert stored.getNode("nframes").real() == 13
    cam = ours["camera"]
    # another model (aspect ratio fixed, k3 free) and left02's corners in it: 0.4 % and about 1 px apart
    assert cam["fx"] == pytest.approx(k[0, 0], rel=0.01) and cam["fy"] == pytest.approx(k[1, 1], rel=0.01)
    assert abs(cam["cx"] - k[0, 2]) < 2.0 and abs(cam["cy"] - k[1, 2]) < 2.0

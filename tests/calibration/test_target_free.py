"""Target-free laser -> ToF refinement on a synthetic recording of two walls (tests/calibration/data)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from typer.testing import CliRunner

from tofnav_cli.calibration.recording import read_frame_scan_pairs
from tofnav_cli.calibration.target_free import _compose, collect_frames, refine_target_free
from tofnav_cli.cli.app import app
from tofnav_cli.config import Config
from tofnav_cli.core.transforms import matrix_from_rpy
from tofnav_cli.errors import InputError
from tofnav_cli.io.calibration_files import Extrinsics, extrinsics_yaml, load_extrinsics_yaml
from tofnav_cli.synth.generate import synthesize

SCENES = Path(__file__).parent / "data"
# 1 deg of yaw and 2 cm in x and y: the axes that upright surfaces determine
OFFSET = np.array([0.0, 0.0, np.radians(1.0), 0.02, 0.02, 0.0])


@pytest.fixture(scope="module")
def corner(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("corner") / "corner.mcap"
    synthesize(SCENES / "corner.toml", out, frames=4, seed=3, config=Config())
    return out


def _true(recording: Path) -> np.ndarray:
    truth = json.loads((recording.with_name(recording.name + ".truth") / "truth.json").read_text())
    (tf,) = [t for t in truth["static_transforms"] if (t["parent"], t["child"]) == ("front_laser", "camera")]
    return matrix_from_rpy(tf["translation"], tf["rpy"])


def _errors(m: np.ndarray, true: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation (deg, about the laser axes) and translation (m) of ``m`` relative to ``true``."""
    step = m @ np.linalg.inv(true)
    return np.degrees(Rotation.from_matrix(step[:3, :3]).as_rotvec()), step[:3, 3]


def test_converges_to_the_truth(corner: Path) -> None:
    true = _true(corner)
    initial = _compose(OFFSET, true)
    config = Config()
    cfg = config.target_free
    frames = collect_frames(read_frame_scan_pairs(corner), initial, cfg, config.amplitude_filter.threshold)
    result = refine_target_free(frames, initial, cfg)
    rot, trans = _errors(result.laser_to_camera, true)
    # measured: 1.0 deg, 28 mm -> 0.09 deg, 3.8 mm (seed 3, 4 frames)
    assert abs(rot[2]) < 0.3
    assert np.hypot(trans[0], trans[1]) < 0.008
    assert abs(trans[0]) < 0.002
    # roll, pitch and z are held at the initial transform
    held_rot, held_trans = _errors(result.laser_to_camera, initial)
    assert np.allclose(held_rot[:2], 0.0, atol=1e-9) and abs(held_trans[2]) < 1e-9
    summary = result.summary()
    assert summary["correspondences"] > 300
    assert summary["frames_used"] == 4
    assert 0.005 < summary["rms_m"] < 0.015  # the laser's 1 cm noise and the ToF's
    unc = summary["uncertainty"]
    assert unc["refined"] == ["yaw", "x", "y"] and unc["held_at_initial"] == ["roll", "pitch", "z"]
    assert unc["determined_by_the_data"] == {
        "roll": False,
        "pitch": False,
        "yaw": True,
        "x": True,
        "y": True,
        "z": False,
    }
    # the truth lies within three standard deviations of the estimate
    assert abs(rot[2]) < 3 * unc["rotation_std_deg"][2]
    assert abs(trans[1]) < 3 * unc["translation_std_m"][1]


def test_collect_frames_keeps_at_most_max_frames(corner: Path) -> None:
    import dataclasses

    cfg = dataclasses.replace(Config().target_free, max_frames=2)
    frames = collect_frames(read_frame_scan_pairs(corner), _true(corner), cfg, Config().amplitude_filter.threshold)
    assert [f.stamp_ns for f in frames] == sorted(f.stamp_ns for f in frames)
    assert len(frames) == 2


def test_cli_target_free(corner: Path, tmp_path: Path) -> None:
    true = _true(corner)
    start = tmp_path / "start.yaml"
    start.write_text(extrinsics_yaml(Extrinsics("front_laser", "camera", _compose(OFFSET, true), {})))
    out = tmp_path / "extrinsics.yaml"
    result = CliRunner().invoke(
        app,
        [
            "calibrate",
            "extrinsic",
            str(corner),
            "--target-free",
            "--initial",
            str(start),
            "-o",
            str(out),
            "--report",
            str(tmp_path / "rep"),
            "--json",
        ],
    )
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)
    assert summary["correspondences"] > 300
    ext = load_extrinsics_yaml(out)
    assert (ext.parent_frame, ext.child_frame) == ("front_laser", "camera")
    rot, trans = _errors(ext.matrix, true)
    assert abs(rot[2]) < 0.3 and np.hypot(trans[0], trans[1]) < 0.008
    text = out.read_text()
    assert "correspondences" in text and "held_at_initial" in text and "urdf" in text
    html = (tmp_path / "rep" / "extrinsic.html").read_text()
    assert "Laser points over the ToF cloud" in html and "data:image/png;base64," in html
    assert "Gap between the laser and the ToF surfaces" in html and html.count("data:image/png;base64,") >= 2


def test_too_few_correspondences(tmp_path: Path) -> None:
    """A flat floor: nothing upright that the laser cuts; one line naming the recording, exit 2."""
    flat = tmp_path / "flat.mcap"
    synthesize("flat", flat, frames=2, seed=1, config=Config())
    out = tmp_path / "extrinsics.yaml"
    result = CliRunner().invoke(app, ["calibrate", "extrinsic", str(flat), "--target-free", "-o", str(out)])
    assert result.exit_code == 2
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and str(flat) in lines[0] and "correspondences" not in lines[0].split(":")[0]
    assert "laser returns on steep ToF surfaces" in lines[0]
    assert not out.exists()


def test_unknown_axis() -> None:
    import dataclasses

    cfg = dataclasses.replace(Config().target_free, axes=["x", "tilt"])
    with pytest.raises(InputError, match="unknown axes tilt"):
        refine_target_free([], np.eye(4), cfg)

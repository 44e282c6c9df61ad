"""The real lidar bag of tests/data and what tofnav needs to process it: the lidar's mounting, no odometry."""

from __future__ import annotations

from pathlib import Path

REAL_LIDAR = Path(__file__).parents[1] / "data" / "embag_test.bag"


def lidar_flags(directory: Path) -> list[str]:
    """``--calib`` with the lidar 1.5 m above base_footprint and ``--config`` without an odometry frame."""
    calib = directory / "calib"
    calib.mkdir()
    (calib / "extrinsics.yaml").write_text(
        "parent_frame: base_footprint\nchild_frame: luminar_lidar\ntranslation: [0, 0, 1.5]\n"
        "rotation_quaternion: [0, 0, 0, 1]\n"
    )
    cfg = directory / "lidar.toml"
    cfg.write_text('[frames]\nodom_frame = "base_footprint"\n')
    return ["--calib", str(calib), "--config", str(cfg)]

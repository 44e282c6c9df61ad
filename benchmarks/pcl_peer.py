"""The thesis stages in C++ with PCL (``benchmarks/peers/pcl_stages.cpp``), built and run on tofnav's frames.

``build`` configures and compiles the peer with CMake into a directory outside the tree (``None`` when
PCL's development files, CMake or a C++ compiler are missing: the caller skips the peer). ``dump``
writes the decoded frames (the camera-frame points tofnav's reader made, NaN where invalid, and the
amplitudes) in the peer's binary format; ``run`` times the stages on them and returns the mean
milliseconds per frame of each. Every parameter comes from :class:`tofnav_cli.config.Config`.
"""

from __future__ import annotations

import shutil
import subprocess
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from tofnav_cli.config import Config
from tofnav_cli.core.frames import ToFFrame

SOURCE = Path(__file__).resolve().parent / "peers"
MAGIC = b"TOFNAVF1"
PCL_MODULES = ("pcl_common", "pcl_filters", "pcl_features", "pcl_search", "pcl_kdtree")


def missing() -> str | None:
    """What the peer's build lacks, or None."""
    for tool in ("cmake", "pkg-config", "c++"):
        if shutil.which(tool) is None:
            return f"{tool} not found"
    if subprocess.run(["pkg-config", "--exists", *PCL_MODULES], check=False).returncode != 0:
        return "PCL's development files not found (apt-get install libpcl-dev)"
    return None


def build(build_dir: Path) -> Path:
    """The compiled peer in ``build_dir`` (configured and built there; an earlier build is reused)."""
    build_dir.mkdir(parents=True, exist_ok=True)
    log = build_dir / "build.log"
    with log.open("w") as out:
        for cmd in (
            ["cmake", "-S", str(SOURCE), "-B", str(build_dir), "-DCMAKE_BUILD_TYPE=Release"],
            ["cmake", "--build", str(build_dir), "-j", "2"],
        ):
            if subprocess.run(cmd, stdout=out, stderr=subprocess.STDOUT, check=False).returncode != 0:
                raise SystemExit(f"the PCL peer did not build: {' '.join(cmd)}; see {log}")
    return build_dir / "pcl_stages"


def dump(frames: Sequence[ToFFrame], path: Path) -> None:
    """The frames' camera-frame points (NaN where invalid) and amplitudes in the peer's format."""
    height, width = frames[0].height, frames[0].width
    with path.open("wb") as out:
        out.write(MAGIC + np.array([len(frames), height, width], "<u4").tobytes())
        for f in frames:
            pts = np.where(f.valid[..., None], f.points, np.nan).astype("<f4")
            out.write(np.ascontiguousarray(pts).tobytes())
            out.write(np.ascontiguousarray(f.amplitude, "<f4").tobytes())


def arguments(config: Config) -> list[str]:
    """The thesis parameters, from the configuration, as the peer's ``key=value`` arguments."""
    h = config.holes
    values = {
        "amplitude": config.amplitude_filter.threshold,
        "pass_min": config.pass_through.min_m,
        "pass_max": config.pass_through.max_m,
        "leaf": config.voxel.obstacle_leaf_m,
        "sor_k": config.outliers.neighbours,
        "sor_std": config.outliers.std_multiplier,
        "normals_k": config.normals.neighbours,
        "normal_y": config.traversability.normal_limit_camera[1],
        "hole_leaf": config.voxel.hole_leaf_m,
        "zone_width": h.zone_width_m,
        "zone_y": f"{h.zone_y_m[0]},{h.zone_y_m[1]}",
        "zone_z": f"{h.zone_z_m[0]},{h.zone_z_m[1]}",
        "hole_points": h.min_points,
    }
    return [f"{k}={v}" for k, v in values.items()]


def run(binary: Path, frames_file: Path, config: Config) -> dict[str, float]:
    """Mean ms per frame of each stage (and ``total``), and the peer's counts (``count:NAME``)."""
    done = subprocess.run(
        [str(binary), str(frames_file), *arguments(config)], check=True, capture_output=True, text=True
    )
    rows = [line.split(",") for line in done.stdout.splitlines()[1:] if "," in line]
    return {name: float(value) for name, value in rows}

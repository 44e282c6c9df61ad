"""Calibration files of a ``--calib DIR`` that the chain applies: intrinsics and the camera extrinsics.

``DIR/*.yaml`` holding ``camera_matrix`` is read as intrinsics in the ROS camera_info layout
(camera_calibration_parsers: image_width, image_height, camera_matrix, distortion_model,
distortion_coefficients); one holding ``parent_frame`` and ``child_frame`` as extrinsics
(translation [x, y, z] m, rotation_quaternion [x, y, z, w] or rotation_rpy [r, p, y] rad); one with
``kind: tofnav_depth_correction`` as the depth correction (docs/calibration.md). Other YAML files are
listed as not applied.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from tofnav_cli.core.camera import CameraModel
from tofnav_cli.core.frames import ToFFrame
from tofnav_cli.errors import InputError


@dataclass
class Extrinsics:
    parent: str
    child: str
    matrix: npt.NDArray[np.float64]
    source: Path


@dataclass
class Calibration:
    """What a calibration directory provides (None: use the recording's or the defaults)."""

    directory: Path
    camera: CameraModel | None = None
    camera_file: Path | None = None
    extrinsics: Extrinsics | None = None
    depth: Any | None = None
    depth_file: Path | None = None
    not_applied: list[Path] = field(default_factory=list)

    def describe(self) -> dict[str, Any]:
        return {
            "directory": str(self.directory),
            "intrinsics": str(self.camera_file) if self.camera_file else None,
            "extrinsics": str(self.extrinsics.source) if self.extrinsics else None,
            "depth_correction": str(self.depth_file) if self.depth_file else None,
            "not_applied": [str(p) for p in self.not_applied],
        }


def load_calibration(directory: Path) -> Calibration:
    """Read the intrinsics, extrinsics and depth-correction YAML files of a calibration directory.

    Files are recognised by their content, whatever their names; the parsers are those of
    :mod:`tofnav_cli.calibration.files`, which writes them.
    """
    from tofnav_cli.calibration import files

    directory = Path(directory)
    if not directory.is_dir():
        raise InputError(f"{directory}: not a calibration directory")
    calib = Calibration(directory)
    for path in sorted(directory.glob("*.yaml")) + sorted(directory.glob("*.yml")):
        data = files.read_yaml_mapping(path)
        if "camera_matrix" in data:
            if calib.camera is not None:
                raise InputError(f"{path}: a second intrinsics file (first: {calib.camera_file})")
            calib.camera, calib.camera_file = files.load_camera_info_yaml(path), path
        elif "parent_frame" in data and "child_frame" in data:
            if calib.extrinsics is not None:
                raise InputError(f"{path}: a second extrinsics file (first: {calib.extrinsics.source})")
            ext = files.load_extrinsics_yaml(path)
            calib.extrinsics = Extrinsics(ext.parent_frame.lstrip("/"), ext.child_frame.lstrip("/"), ext.matrix, path)
        elif data.get("kind") == "tofnav_depth_correction":
            if calib.depth is not None:
                raise InputError(f"{path}: a second depth correction (first: {calib.depth_file})")
            calib.depth, calib.depth_file = files.load_depth_correction(path), path
        else:
            calib.not_applied.append(path)
    if calib.camera is None and calib.extrinsics is None and calib.depth is None:
        raise InputError(
            f"{directory}: no intrinsics (camera_matrix), extrinsics (parent_frame) or depth correction YAML file"
        )
    return calib


def correct_depth(frame: ToFFrame, calibration: Calibration) -> ToFFrame:
    """The frame with the calibration's depth correction applied (unchanged when there is none)."""
    if calibration.depth is None:
        return frame
    from tofnav_cli.calibration.depth import correct_frame

    return correct_frame(frame, calibration.depth)


def reproject(frame: ToFFrame, camera: CameraModel, zdepth: bool) -> ToFFrame:
    """The frame's measurements re-projected through another camera model.

    A depth image measured z-depth (REP 118), a ToF cloud or capture the radial range; that measurement
    is kept and the rays change.
    """
    if not frame.organized or (frame.height, frame.width) != (camera.height, camera.width):
        raise InputError(
            f"calibration intrinsics are {camera.width}x{camera.height}, "
            f"the frames {frame.width}x{frame.height}{'' if frame.organized else ' (unorganized)'}"
        )
    with np.errstate(invalid="ignore"):
        if zdepth:
            points = camera.zdepth_to_points(frame.points[..., 2])
        else:
            points = camera.radial_to_points(np.linalg.norm(frame.points, axis=-1))
    kept = np.where(frame.valid[..., None], points, np.nan).astype(np.float32)
    return replace(frame, points=kept, camera=camera)

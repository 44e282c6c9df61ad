"""Calibration files of a ``--calib DIR`` that the chain applies: intrinsics and the camera extrinsics.

``DIR/*.yaml`` holding ``camera_matrix`` is read as intrinsics in the ROS camera_info layout
(camera_calibration_parsers: image_width, image_height, camera_matrix, distortion_model,
distortion_coefficients); one holding ``parent_frame`` and ``child_frame`` as extrinsics
(translation [x, y, z] m, rotation_quaternion [x, y, z, w] or rotation_rpy [r, p, y] rad). Other YAML
files (depth correction) are listed as not applied by the chain.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from tofnav_cli.core.camera import CameraModel
from tofnav_cli.core.frames import ToFFrame
from tofnav_cli.core.transforms import matrix_from_quaternion, matrix_from_rpy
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
    not_applied: list[Path] = field(default_factory=list)

    def describe(self) -> dict[str, Any]:
        return {
            "directory": str(self.directory),
            "intrinsics": str(self.camera_file) if self.camera_file else None,
            "extrinsics": str(self.extrinsics.source) if self.extrinsics else None,
            "not_applied": [str(p) for p in self.not_applied],
        }


def _load_yaml(path: Path) -> dict[str, Any]:
    from ruamel.yaml import YAML
    from ruamel.yaml.error import YAMLError

    try:
        data = YAML(typ="safe", pure=True).load(path.read_text(encoding="utf-8"))
    except (YAMLError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: not a valid YAML file ({str(exc).splitlines()[0]})") from None
    if not isinstance(data, dict):
        raise InputError(f"{path}: expected a YAML mapping")
    return data


def _matrix_data(value: Any, size: int, where: str) -> list[float]:
    data = value.get("data") if isinstance(value, dict) else value
    if not isinstance(data, list) or len(data) < size:
        raise InputError(f"{where}: expected {size} numbers")
    return [float(v) for v in data]


def camera_from_yaml(data: dict[str, Any], path: Path) -> CameraModel:
    """A camera_info YAML mapping as a CameraModel."""
    try:
        k = _matrix_data(data["camera_matrix"], 9, f"{path} camera_matrix")
        d = _matrix_data(data.get("distortion_coefficients", [0.0] * 5), 0, f"{path} distortion_coefficients")
        model = str(data.get("distortion_model", "plumb_bob"))
        if model != "plumb_bob":
            raise InputError(f"{path}: distortion_model {model!r}, expected plumb_bob")
        return CameraModel(
            int(data["image_width"]),
            int(data["image_height"]),
            k[0],
            k[4],
            k[2],
            k[5],
            tuple((d + [0.0] * 5)[:5]),
            model,
        )
    except KeyError as exc:
        raise InputError(
            f"{path}: missing {exc.args[0]} (expected the ROS camera_info YAML layout)"
        ) from None


def extrinsics_from_yaml(data: dict[str, Any], path: Path) -> Extrinsics:
    """An extrinsics YAML mapping (parent_frame, child_frame, translation, rotation) as a matrix."""
    try:
        t = [float(v) for v in data["translation"]]
        if "rotation_quaternion" in data:
            m = matrix_from_quaternion(t, [float(v) for v in data["rotation_quaternion"]])
        else:
            m = matrix_from_rpy(t, [float(v) for v in data["rotation_rpy"]])
        return Extrinsics(
            str(data["parent_frame"]).lstrip("/"), str(data["child_frame"]).lstrip("/"), m, path
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(
            f"{path}: {exc} (expected parent_frame, child_frame, translation "
            "and rotation_quaternion or rotation_rpy)"
        ) from None


def load_calibration(directory: Path) -> Calibration:
    """Read the intrinsics and extrinsics YAML files of a calibration directory."""
    directory = Path(directory)
    if not directory.is_dir():
        raise InputError(f"{directory}: not a calibration directory")
    calib = Calibration(directory)
    for path in sorted(directory.glob("*.yaml")) + sorted(directory.glob("*.yml")):
        data = _load_yaml(path)
        if "camera_matrix" in data:
            if calib.camera is not None:
                raise InputError(f"{path}: a second intrinsics file (first: {calib.camera_file})")
            calib.camera, calib.camera_file = camera_from_yaml(data, path), path
        elif "parent_frame" in data and "child_frame" in data:
            if calib.extrinsics is not None:
                raise InputError(f"{path}: a second extrinsics file (first: {calib.extrinsics.source})")
            calib.extrinsics = extrinsics_from_yaml(data, path)
        else:
            calib.not_applied.append(path)
    if calib.camera is None and calib.extrinsics is None:
        raise InputError(f"{directory}: no intrinsics (camera_matrix) or extrinsics (parent_frame) YAML file")
    return calib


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
    frame.points = np.where(frame.valid[..., None], points, np.nan).astype(np.float32)
    frame.camera = camera
    return frame

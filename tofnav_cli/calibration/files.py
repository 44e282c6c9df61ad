"""Calibration files in ``calib/``: camera_info YAML, extrinsics YAML, depth correction YAML.

Layouts (docs/calibration.md):

- intrinsics: the ROS ``camera_info`` YAML of camera_calibration_parsers;
- extrinsics: ``parent_frame``, ``child_frame``, ``translation``, ``rotation_rpy``,
  ``rotation_quaternion`` and the fit's residuals (the matrix maps child points into the parent);
- depth correction: see :mod:`tofnav_cli.calibration.depth`.

The thesis defaults (CamCube intrinsics, Teo's front_laser -> camera transform) are generated from
:mod:`tofnav_cli.config`, so the values live once; :func:`load_calibration` falls back to them and says so.
"""

from __future__ import annotations

import io
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from tofnav_cli.config import CameraConfig, Config, IntrinsicsConfig, check_parameter
from tofnav_cli.core.camera import CameraModel
from tofnav_cli.core.transforms import (
    matrix_from_quaternion,
    matrix_from_rpy,
    quaternion_from_matrix,
    rpy_from_matrix,
)
from tofnav_cli.errors import InputError

Matrix = npt.NDArray[np.float64]
INTRINSICS_FILE = "camcube_thesis.yaml"
EXTRINSICS_FILE = "teo_extrinsics.yaml"
CALIBRATED_INTRINSICS = "intrinsics.yaml"
CALIBRATED_EXTRINSICS = "extrinsics.yaml"
DEPTH_FILE = "depth.yaml"


def _num(value: float) -> str:
    return repr(float(value)) if np.isfinite(value) else ".nan"


def _flow(values: Any) -> str:
    return "[" + ", ".join(_num(v) for v in np.asarray(values, np.float64).ravel()) + "]"


def _matrix_block(name: str, m: npt.ArrayLike) -> list[str]:
    arr = np.atleast_2d(np.asarray(m, np.float64))
    return [f"{name}:", f"  rows: {arr.shape[0]}", f"  cols: {arr.shape[1]}", f"  data: {_flow(arr)}"]


def camera_info_yaml(camera: CameraModel, camera_name: str) -> str:
    """The camera_info YAML text (projection matrix = [K | 0], no rectification: a monocular camera)."""
    p = np.zeros((3, 4))
    p[:3, :3] = camera.k
    lines = [f"image_width: {camera.width}", f"image_height: {camera.height}", f"camera_name: {camera_name}"]
    lines += _matrix_block("camera_matrix", camera.k)
    lines.append(f"distortion_model: {camera.distortion_model}")
    lines += _matrix_block("distortion_coefficients", camera.d.reshape(1, -1))
    lines += _matrix_block("rectification_matrix", np.eye(3))
    lines += _matrix_block("projection_matrix", p)
    return "\n".join(lines) + "\n"


def read_yaml_mapping(path: Path) -> dict[str, Any]:
    from ruamel.yaml import YAML
    from ruamel.yaml.error import YAMLError

    try:
        raw = Path(path).read_bytes()
    except FileNotFoundError as exc:
        raise InputError(f"{path}: calibration file not found") from exc
    except OSError as exc:
        raise InputError(f"{path}: cannot read the calibration file ({exc.strerror or exc})") from exc
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        found = " (UTF-16, by its byte order mark)" if raw[:2] in (b"\xff\xfe", b"\xfe\xff") else ""
        raise InputError(f"{path}: not UTF-8 text{found} at byte {exc.start}; expected a UTF-8 YAML file") from exc
    try:
        data = YAML(typ="safe", pure=True).load(io.StringIO(text))
    except YAMLError as exc:
        raise InputError(f"{path}: not valid YAML ({str(exc).splitlines()[0]})") from exc
    if not isinstance(data, dict):
        raise InputError(f"{path}: expected a YAML mapping")
    return data


def _matrix(data: dict[str, Any], key: str, shape: tuple[int, int], path: Path) -> Matrix:
    try:
        block = data[key]
        arr = np.asarray(block["data"], np.float64)
        if (int(block["rows"]), int(block["cols"])) != shape or arr.size != shape[0] * shape[1]:
            raise ValueError
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(
            f"{path}: '{key}' must be a {shape[0]}x{shape[1]} matrix (rows, cols, data)"
        ) from exc
    return arr.reshape(shape)


def load_camera_info_yaml(path: Path) -> CameraModel:
    """A camera_info YAML file -> CameraModel."""
    data = read_yaml_mapping(path)
    try:
        width, height = int(data["image_width"]), int(data["image_height"])
    except (KeyError, TypeError, ValueError, OverflowError) as exc:
        raise InputError(f"{path}: image_width and image_height are required") from exc
    check_parameter(CameraConfig, "width", width, f"{path}: image_width")
    check_parameter(CameraConfig, "height", height, f"{path}: image_height")
    k = _matrix(data, "camera_matrix", (3, 3), path)
    for name, value in (("fx", k[0, 0]), ("fy", k[1, 1]), ("cx", k[0, 2]), ("cy", k[1, 2])):
        check_parameter(IntrinsicsConfig, name, float(value), f"{path}: camera_matrix {name}")
    dist_block = data.get("distortion_coefficients", {"rows": 1, "cols": 5, "data": [0.0] * 5})
    try:
        dist = tuple(float(v) for v in dist_block["data"])
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(f"{path}: 'distortion_coefficients' must hold a data list") from exc
    model = str(data.get("distortion_model", "plumb_bob"))
    if model != "plumb_bob":
        raise InputError(f"{path}: distortion_model {model!r}, expected plumb_bob")
    return CameraModel(
        width, height, float(k[0, 0]), float(k[1, 1]), float(k[0, 2]), float(k[1, 2]), dist, model
    )


@dataclass
class Extrinsics:
    """A rigid transform parent -> child: ``matrix`` maps child points into the parent frame."""

    parent_frame: str
    child_frame: str
    matrix: Matrix
    extra: dict[str, Any] = field(default_factory=dict)
    rpy: list[float] | None = None  # as given, when the transform was stated in roll pitch yaw


def extrinsics_yaml(ext: Extrinsics) -> str:
    """The extrinsics YAML text; ``extra`` (residuals, per-pose errors, uncertainty) follows the transform."""
    rpy = ext.rpy if ext.rpy is not None else rpy_from_matrix(ext.matrix)
    lines = [
        f"parent_frame: {ext.parent_frame}",
        f"child_frame: {ext.child_frame}",
        f"translation: {_flow(ext.matrix[:3, 3])}",
        f"rotation_rpy: {_flow(rpy)}",
        f"rotation_quaternion: {_flow(quaternion_from_matrix(ext.matrix))}",
    ]
    if ext.extra:
        from ruamel.yaml import YAML

        buffer = io.StringIO()
        yaml = YAML(typ="safe", pure=True)
        yaml.default_flow_style = False
        yaml.width = 4096
        yaml.dump(_plain(ext.extra), buffer)
        lines.append(buffer.getvalue().rstrip("\n"))
    return "\n".join(lines) + "\n"


def _plain(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    return value


def load_extrinsics_yaml(path: Path) -> Extrinsics:
    """An extrinsics YAML file -> Extrinsics (the quaternion wins over rpy when both are given)."""
    data = read_yaml_mapping(path)
    try:
        parent, child = str(data["parent_frame"]), str(data["child_frame"])
        translation = [float(v) for v in data["translation"]]
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(f"{path}: parent_frame, child_frame and translation [x, y, z] are required") from exc
    try:
        if "rotation_quaternion" in data:
            matrix = matrix_from_quaternion(translation, [float(v) for v in data["rotation_quaternion"]])
        else:
            matrix = matrix_from_rpy(translation, [float(v) for v in data["rotation_rpy"]])
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(
            f"{path}: rotation_quaternion [x, y, z, w] or rotation_rpy [r, p, y] is required"
        ) from exc
    if not np.isfinite(matrix).all():
        raise InputError(f"{path}: translation and rotation must be finite numbers")
    known = {"parent_frame", "child_frame", "translation", "rotation_rpy", "rotation_quaternion"}
    return Extrinsics(parent, child, matrix, {k: v for k, v in data.items() if k not in known})


def thesis_intrinsics(config: Config | None = None) -> CameraModel:
    cfg = config or Config()
    intr = cfg.intrinsics
    return CameraModel(
        cfg.camera.width, cfg.camera.height, intr.fx, intr.fy, intr.cx, intr.cy, tuple(intr.distortion)
    )


def thesis_extrinsics(config: Config | None = None) -> Extrinsics:
    """front_laser -> camera from the configured TF chain."""
    cfg = config or Config()
    for tf in cfg.frames.tf_chain:
        if tf.parent == cfg.frames.laser_frame and tf.child == cfg.camera.frame_id:
            return Extrinsics(tf.parent, tf.child, matrix_from_rpy(tf.translation, tf.rpy), rpy=list(tf.rpy))
    msg = f"configuration: frames.tf_chain has no {cfg.frames.laser_frame} -> {cfg.camera.frame_id} transform"
    raise InputError(msg)


def default_files(config: Config | None = None) -> dict[str, str]:
    """The text of the thesis default files of ``calib/``, by file name."""
    cfg = config or Config()
    ext = thesis_extrinsics(cfg)
    ext.extra = {"source": "thesis section 4.1 (config frames.tf_chain)"}
    return {
        INTRINSICS_FILE: "# PMD CamCube 3.0 intrinsics of the thesis, section 4.1 (config intrinsics)\n"
        + camera_info_yaml(thesis_intrinsics(cfg), "camcube"),
        EXTRINSICS_FILE: "# Teo: front_laser -> camera of the thesis, section 4.1 (config frames.tf_chain)\n"
        + extrinsics_yaml(ext),
    }


def write_default_files(directory: Path, config: Config | None = None) -> list[Path]:
    from tofnav_cli.io.writer import AtomicFile

    written = []
    for name, text in default_files(config).items():
        with AtomicFile(Path(directory) / name) as handle:
            handle.write(text)
        written.append(Path(directory) / name)
    return written


@dataclass
class Calibration:
    """What ``--calib DIR`` gives the chain; ``notes`` says which parts are thesis defaults."""

    camera: CameraModel
    extrinsics: Extrinsics
    depth: Any | None
    notes: list[str]


def load_depth_correction(path: Path) -> Any:
    """A depth correction YAML file (see :mod:`tofnav_cli.calibration.depth`)."""
    from tofnav_cli.calibration.depth import DepthCorrection

    return DepthCorrection.from_yaml(read_yaml_mapping(path), path)


def load_calibration(directory: Path | None, config: Config | None = None) -> Calibration:
    """Load ``intrinsics.yaml``, ``extrinsics.yaml``, ``depth.yaml`` of a directory, else thesis defaults.

    A calibrated file wins over the thesis default file of the same kind in the directory
    (``camcube_thesis.yaml``, ``teo_extrinsics.yaml``); a missing kind falls back to config.py.
    """
    notes: list[str] = []
    base = Path(directory) if directory is not None else None
    if base is not None and not base.is_dir():
        raise InputError(f"{base}: --calib expects a directory of calibration files")

    def pick(*names: str) -> Path | None:
        if base is None:
            return None
        return next((base / n for n in names if (base / n).is_file()), None)

    intr_path = pick(CALIBRATED_INTRINSICS, INTRINSICS_FILE)
    if intr_path is None:
        camera = thesis_intrinsics(config)
        notes.append("intrinsics: thesis defaults (config intrinsics)")
    else:
        camera = load_camera_info_yaml(intr_path)
        notes.append(
            f"intrinsics: {intr_path}" + (" (thesis defaults)" if intr_path.name == INTRINSICS_FILE else "")
        )
    ext_path = pick(CALIBRATED_EXTRINSICS, EXTRINSICS_FILE)
    if ext_path is None:
        extrinsics = thesis_extrinsics(config)
        notes.append("extrinsics: thesis defaults (config frames.tf_chain)")
    else:
        extrinsics = load_extrinsics_yaml(ext_path)
        notes.append(
            f"extrinsics: {ext_path}" + (" (thesis defaults)" if ext_path.name == EXTRINSICS_FILE else "")
        )
    depth_path = pick(DEPTH_FILE)
    depth = load_depth_correction(depth_path) if depth_path is not None else None
    notes.append(f"depth correction: {depth_path}" if depth_path else "depth correction: none")
    return Calibration(camera, extrinsics, depth, notes)

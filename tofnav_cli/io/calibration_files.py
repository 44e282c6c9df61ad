"""Calibration files: camera_info YAML, extrinsics YAML, depth correction YAML, read and written with ruamel.

Layouts (docs/calibration.md):

- intrinsics: the ROS ``camera_info`` YAML of camera_calibration_parsers (image_width, image_height,
  camera_name, camera_matrix, distortion_model, distortion_coefficients, rectification_matrix,
  projection_matrix);
- extrinsics: ``parent_frame``, ``child_frame``, ``translation`` [x, y, z] m, ``rotation_rpy`` [r, p, y]
  rad, ``rotation_quaternion`` [x, y, z, w] and the fit's residuals (the matrix maps child points into
  the parent);
- depth correction: ``kind: tofnav_depth_correction`` and the terms of
  :class:`tofnav_cli.core.depth_correction.DepthCorrection`.

A calibration directory (``--calib DIR``) is read by content, whatever the file names. The thesis
defaults (CamCube intrinsics, Teo's front_laser -> camera transform) are generated from the
configuration, so the values live once.
"""

from __future__ import annotations

import base64
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from tofnav_cli.config import CameraConfig, Config, IntrinsicsConfig, check_parameter
from tofnav_cli.core.camera import CameraModel
from tofnav_cli.core.depth_correction import AMPLITUDE_REF, DEPTH_CORRECTION_KIND, DepthCorrection
from tofnav_cli.core.transforms import (
    matrix_from_quaternion,
    matrix_from_rpy,
    quaternion_from_matrix,
    rpy_from_matrix,
)
from tofnav_cli.errors import InputError
from tofnav_cli.io.yaml_files import dump_yaml, read_yaml_mapping

Matrix = npt.NDArray[np.float64]
INTRINSICS_FILE = "camcube_thesis.yaml"
EXTRINSICS_FILE = "teo_extrinsics.yaml"
DEPTH_MODEL = (
    "e = constant_m + slope d + sum_k (cos_m[k] cos(2 pi k d / L) + sin_m[k] sin(2 pi k d / L))"
    " + amplitude_term_m ln(A / amplitude_ref) + pixel_offset_m[row, col]"
)
OFFSET_ENCODING = "base64 of zlib of float32 little-endian, row-major"


# -- YAML text in and out ---------------------------------------------------------------------------


def _flow(values: Any) -> Any:
    """A list of floats written on one line, as camera_calibration_parsers writes ``data``."""
    from ruamel.yaml.comments import CommentedSeq

    seq = CommentedSeq([float(v) for v in np.asarray(values, np.float64).ravel()])
    seq.fa.set_flow_style()
    return seq


def _plain(value: Any) -> Any:
    """numpy scalars and arrays as the Python values YAML can represent."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    return value


# -- intrinsics --------------------------------------------------------------------------------------


def _matrix_block(matrix: npt.ArrayLike) -> dict[str, Any]:
    arr = np.atleast_2d(np.asarray(matrix, np.float64))
    return {"rows": int(arr.shape[0]), "cols": int(arr.shape[1]), "data": _flow(arr)}


INTRINSICS_MARK = "tofnav camera intrinsics (ROS camera_info layout)"
EXTRINSICS_MARK = "tofnav extrinsics: the transform parent_frame -> child_frame"


def _with_mark(header: str | None, mark: str) -> str:
    """The leading comment: what the caller says, then the line by which tofnav knows its own file."""
    return f"{header}\n{mark}" if header else mark


def camera_info_yaml(camera: CameraModel, camera_name: str, header: str | None = None) -> str:
    """The camera_info YAML text (projection matrix = [K | 0], no rectification: a monocular camera)."""
    projection = np.zeros((3, 4))
    projection[:3, :3] = camera.k
    return dump_yaml(
        {
            "image_width": camera.width,
            "image_height": camera.height,
            "camera_name": camera_name,
            "camera_matrix": _matrix_block(camera.k),
            "distortion_model": camera.distortion_model,
            "distortion_coefficients": _matrix_block(camera.d.reshape(1, -1)),
            "rectification_matrix": _matrix_block(np.eye(3)),
            "projection_matrix": _matrix_block(projection),
        },
        _with_mark(header, INTRINSICS_MARK),
    )


def _matrix(data: dict[str, Any], key: str, shape: tuple[int, int], path: Path) -> Matrix:
    try:
        block = data[key]
        arr = np.asarray(block["data"], np.float64)
        if (int(block["rows"]), int(block["cols"])) != shape or arr.size != shape[0] * shape[1]:
            raise ValueError
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(f"{path}: '{key}' must be a {shape[0]}x{shape[1]} matrix (rows, cols, data)") from exc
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
    return CameraModel(width, height, float(k[0, 0]), float(k[1, 1]), float(k[0, 2]), float(k[1, 2]), dist, model)


# -- extrinsics --------------------------------------------------------------------------------------


@dataclass
class Extrinsics:
    """A rigid transform parent -> child: ``matrix`` maps child points into the parent frame."""

    parent_frame: str
    child_frame: str
    matrix: Matrix
    extra: dict[str, Any] = field(default_factory=dict)
    rpy: list[float] | None = None  # as given, when the transform was stated in roll pitch yaw
    source: Path | None = None


def extrinsics_yaml(ext: Extrinsics, header: str | None = None) -> str:
    """The extrinsics YAML text; ``extra`` (residuals, per-pose errors, uncertainty) follows the transform."""
    rpy = ext.rpy if ext.rpy is not None else rpy_from_matrix(ext.matrix)
    mapping: dict[str, Any] = {
        "parent_frame": ext.parent_frame,
        "child_frame": ext.child_frame,
        "translation": _flow(ext.matrix[:3, 3]),
        "rotation_rpy": _flow(rpy),
        "rotation_quaternion": _flow(quaternion_from_matrix(ext.matrix)),
    }
    mapping.update(_plain(ext.extra))
    return dump_yaml(mapping, _with_mark(header, EXTRINSICS_MARK))


EXTRINSICS_KEYS = frozenset({"parent_frame", "child_frame", "translation", "rotation_rpy", "rotation_quaternion"})


def _extrinsics_from(data: dict[str, Any], path: Path) -> Extrinsics:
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
        raise InputError(f"{path}: rotation_quaternion [x, y, z, w] or rotation_rpy [r, p, y] is required") from exc
    if not np.isfinite(matrix).all():
        raise InputError(f"{path}: translation and rotation must be finite numbers")
    extra = {k: v for k, v in data.items() if k not in EXTRINSICS_KEYS}
    return Extrinsics(parent, child, matrix, extra, source=Path(path))


def load_extrinsics_yaml(path: Path) -> Extrinsics:
    """An extrinsics YAML file -> Extrinsics (the quaternion wins over rpy when both are given)."""
    return _extrinsics_from(read_yaml_mapping(path), Path(path))


# -- depth correction --------------------------------------------------------------------------------


def depth_correction_yaml(correction: DepthCorrection) -> str:
    """The depth correction YAML text; the per-pixel offsets as compressed float32 (a 204 x 204 image)."""
    mapping: dict[str, Any] = {
        "kind": DEPTH_CORRECTION_KIND,
        "format_version": 1,
        "model": DEPTH_MODEL,
        "unambiguous_range_m": float(correction.unambiguous_range_m),
        "harmonics": [int(k) for k in correction.harmonics],
        "constant_m": float(correction.constant_m),
        "slope": float(correction.slope),
        "cos_m": [float(v) for v in correction.cos_m],
        "sin_m": [float(v) for v in correction.sin_m],
        "amplitude_term_m": float(correction.amplitude_term_m),
        "amplitude_ref": float(correction.amplitude_ref),
        "valid_range_m": [float(v) for v in correction.valid_range_m],
    }
    if correction.pixel_offset_m is not None:
        rows, cols = correction.pixel_offset_m.shape
        payload = zlib.compress(np.ascontiguousarray(correction.pixel_offset_m, "<f4").tobytes(), 9)
        mapping["pixel_offset_m"] = {
            "rows": int(rows),
            "cols": int(cols),
            "encoding": OFFSET_ENCODING,
            "data": base64.b64encode(payload).decode(),
        }
    mapping["fit"] = _plain(dict(sorted(correction.fit.items())))
    return dump_yaml(mapping, "tofnav depth correction (docs/calibration.md): corrected = d - e(d, A, pixel)")


def depth_correction_from(data: dict[str, Any], path: Path | str) -> DepthCorrection:
    """A mapping read from a depth correction file -> DepthCorrection."""
    if data.get("kind") != DEPTH_CORRECTION_KIND:
        raise InputError(f"{path}: not a tofnav depth correction (kind: {DEPTH_CORRECTION_KIND} expected)")
    try:
        offset = None
        block = data.get("pixel_offset_m")
        if block is not None:
            rows, cols = int(block["rows"]), int(block["cols"])
            raw = zlib.decompress(base64.b64decode(str(block["data"])), bufsize=4 * rows * cols)
            offset = np.frombuffer(raw, "<f4").reshape(rows, cols).astype(np.float32)
        harmonics = [int(k) for k in data["harmonics"]]
        cos_m = [float(v) for v in data["cos_m"]]
        sin_m = [float(v) for v in data["sin_m"]]
        if not len(harmonics) == len(cos_m) == len(sin_m):
            raise ValueError("harmonics, cos_m and sin_m differ in length")
        low, high = (float(v) for v in data.get("valid_range_m", [0.0, np.inf])[:2])
        return DepthCorrection(
            unambiguous_range_m=float(data["unambiguous_range_m"]),
            constant_m=float(data["constant_m"]),
            slope=float(data["slope"]),
            cos_m=cos_m,
            sin_m=sin_m,
            amplitude_term_m=float(data.get("amplitude_term_m", 0.0)),
            pixel_offset_m=offset,
            harmonics=harmonics,
            amplitude_ref=float(data.get("amplitude_ref", AMPLITUDE_REF)),
            valid_range_m=(low, high),
            fit=dict(data.get("fit") or {}),
        )
    except (KeyError, TypeError, ValueError, zlib.error) as exc:
        raise InputError(f"{path}: malformed depth correction ({exc})") from exc


def load_depth_correction(path: Path) -> DepthCorrection:
    """A depth correction YAML file."""
    return depth_correction_from(read_yaml_mapping(path), path)


# -- the thesis defaults -----------------------------------------------------------------------------


def thesis_intrinsics(config: Config) -> CameraModel:
    intr = config.intrinsics
    width, height = config.camera.width, config.camera.height
    return CameraModel(width, height, intr.fx, intr.fy, intr.cx, intr.cy, tuple(intr.distortion))


def thesis_extrinsics(config: Config) -> Extrinsics:
    """front_laser -> camera from the configured TF chain."""
    for tf in config.frames.tf_chain:
        if tf.parent == config.frames.laser_frame and tf.child == config.camera.frame_id:
            return Extrinsics(tf.parent, tf.child, matrix_from_rpy(tf.translation, tf.rpy), rpy=list(tf.rpy))
    msg = f"configuration: frames.tf_chain has no {config.frames.laser_frame} -> {config.camera.frame_id} transform"
    raise InputError(msg)


def default_files(config: Config) -> dict[str, str]:
    """The text of the thesis default files of ``calib/``, by file name."""
    ext = thesis_extrinsics(config)
    ext.extra = {"source": "thesis section 4.1 (config frames.tf_chain)"}
    return {
        INTRINSICS_FILE: camera_info_yaml(
            thesis_intrinsics(config),
            "camcube",
            "PMD CamCube 3.0 intrinsics of the thesis, section 4.1 (config intrinsics)",
        ),
        EXTRINSICS_FILE: extrinsics_yaml(
            ext, "Teo: front_laser -> camera of the thesis, section 4.1 (config frames.tf_chain)"
        ),
    }


def write_default_files(directory: Path, config: Config) -> list[Path]:
    from tofnav_cli.io.writer import AtomicFile

    written = []
    for name, text in default_files(config).items():
        with AtomicFile(Path(directory) / name) as handle:
            handle.write(text)
        written.append(Path(directory) / name)
    return written


# -- a calibration directory -------------------------------------------------------------------------


@dataclass
class Calibration:
    """What a calibration directory provides (None: use the recording's or the defaults)."""

    directory: Path
    camera: CameraModel | None = None
    camera_file: Path | None = None
    extrinsics: Extrinsics | None = None
    depth: DepthCorrection | None = None
    depth_file: Path | None = None
    not_applied: list[Path] = field(default_factory=list)

    def describe(self) -> dict[str, object]:
        return {
            "directory": str(self.directory),
            "intrinsics": str(self.camera_file) if self.camera_file else None,
            "extrinsics": str(self.extrinsics.source) if self.extrinsics else None,
            "depth_correction": str(self.depth_file) if self.depth_file else None,
            "not_applied": [str(p) for p in self.not_applied],
        }


def load_calibration(directory: Path) -> Calibration:
    """Read the intrinsics, extrinsics and depth-correction YAML files of a directory, by content.

    A file holding ``camera_matrix`` is intrinsics, one holding ``parent_frame`` and ``child_frame``
    extrinsics, one with ``kind: tofnav_depth_correction`` the depth correction; others are listed as
    not applied. Two files of one kind are refused.
    """
    directory = Path(directory)
    if not directory.is_dir():
        raise InputError(f"{directory}: not a calibration directory")
    calib = Calibration(directory)
    for path in sorted(directory.glob("*.yaml")) + sorted(directory.glob("*.yml")):
        data = read_yaml_mapping(path)
        if "camera_matrix" in data:
            if calib.camera is not None:
                raise InputError(f"{path}: a second intrinsics file (first: {calib.camera_file})")
            calib.camera, calib.camera_file = load_camera_info_yaml(path), path
        elif "parent_frame" in data and "child_frame" in data:
            if calib.extrinsics is not None:
                raise InputError(f"{path}: a second extrinsics file (first: {calib.extrinsics.source})")
            ext = _extrinsics_from(data, path)
            ext.parent_frame, ext.child_frame = ext.parent_frame.lstrip("/"), ext.child_frame.lstrip("/")
            calib.extrinsics = ext
        elif data.get("kind") == DEPTH_CORRECTION_KIND:
            if calib.depth is not None:
                raise InputError(f"{path}: a second depth correction (first: {calib.depth_file})")
            calib.depth, calib.depth_file = depth_correction_from(data, path), path
        else:
            calib.not_applied.append(path)
    if calib.camera is None and calib.extrinsics is None and calib.depth is None:
        raise InputError(
            f"{directory}: no intrinsics (camera_matrix), extrinsics (parent_frame) or depth correction YAML file"
        )
    return calib

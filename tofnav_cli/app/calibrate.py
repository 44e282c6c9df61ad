"""The workflows of ``tofnav calibrate``: inputs checked, outputs guarded, the fit run, files and reports written."""

from __future__ import annotations

import json
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from tofnav_cli.errors import InputError

if TYPE_CHECKING:
    import numpy as np
    import numpy.typing as npt

    from tofnav_cli.calibration.depth import ErrorFigure, LaserWallResult
    from tofnav_cli.calibration.intrinsics import IntrinsicsResult
    from tofnav_cli.calibration.recording import CalibrationTopics
    from tofnav_cli.config import Config
    from tofnav_cli.core.depth_correction import DepthCorrection
    from tofnav_cli.core.frames import LaserScan, ToFFrame

RECORDING_FORMATS = ("mcap", "ros2", "ros1")


def _header(input_path: Path) -> dict[str, str]:
    from tofnav_cli.io.writer import provenance

    meta = provenance(None, None)
    return {"input": str(input_path), "tofnav": meta["tofnav_version"], "command": meta["command_line"]}


def _write_text(path: Path, text: str) -> None:
    from tofnav_cli.io.writer import AtomicFile

    with AtomicFile(path) as handle:
        handle.write(text)


@dataclass(frozen=True, kw_only=True)
class CalibrationOutputs:
    """Where a calibration writes its file (``-o``) and its report page, and whether to replace them."""

    output: Path
    report: Path | None = None
    force: bool = False

    def check(self, page: str, inputs: Iterable[Path | None]) -> None:
        """The file and the report page may be written (io/output_guard.py); before any work."""
        from tofnav_cli.io.output_guard import check_outputs, report_outputs
        from tofnav_cli.io.output_guard import output as planned

        given = [p for p in inputs if p is not None]
        check_outputs([planned(self.output, "-o"), *report_outputs(self.report, page)], given, self.force)


@dataclass(frozen=True)
class IntrinsicsOptions(CalibrationOutputs):
    input_path: Path
    board: str
    square_m: float
    amplitude_topic: str | None = None
    camera_name: str = "camcube"


@dataclass(frozen=True)
class IntrinsicsRun:
    output: Path
    report: Path | None
    result: IntrinsicsResult

    def to_json(self) -> dict[str, Any]:
        summary: dict[str, Any] = {"output": str(self.output), **self.result.summary()}
        if self.report is not None:
            summary["report"] = str(self.report)
        return summary


def calibrate_intrinsics(options: IntrinsicsOptions) -> IntrinsicsRun:
    """Camera matrix and distortion from checkerboard views, written as camera_info YAML."""
    from tofnav_cli.calibration import intrinsics
    from tofnav_cli.io.calibration_files import camera_info_yaml

    source = options.input_path
    pattern = intrinsics.parse_board(options.board)
    if not options.square_m > 0:
        raise InputError(f"--square {options.square_m}: expected a positive size in metres")
    options.check("intrinsics.html", [source])
    images: list[tuple[str, npt.NDArray[Any]]]
    if source.is_dir() and not (source / "metadata.yaml").is_file():
        images = list(intrinsics.load_image_folder(source))
    elif source.exists():
        from tofnav_cli.calibration.recording import read_amplitude_images

        images = list(read_amplitude_images(source, options.amplitude_topic))
    else:
        raise InputError(f"{source}: not found (expected a folder of images or a recording)")
    result = intrinsics.calibrate_intrinsics(images, pattern, options.square_m, str(source))
    _write_text(options.output, camera_info_yaml(result.camera, options.camera_name))
    report = None
    if options.report is not None:
        from tofnav_cli.report.calibration_report import intrinsics_report

        example = next(img for (_, img), v in zip(images, result.views, strict=True) if v.used)
        report = intrinsics_report(options.report, result, example, _header(source))
    return IntrinsicsRun(options.output, report, result)


@dataclass(frozen=True)
class DepthOptions(CalibrationOutputs):
    input_path: Path
    topics: CalibrationTopics
    reference: str = "known"
    distances: Path | None = None
    intrinsics: Path | None = None
    extrinsic: Path | None = None
    check_capture: Path | None = None
    amplitude_term: bool = True


@dataclass(frozen=True)
class DepthCheck:
    capture: Path
    stats: dict[str, Any]

    @property
    def rms_before_m(self) -> float:
        return float(self.stats["rms_before_m"])

    @property
    def rms_after_m(self) -> float:
        return float(self.stats["rms_after_m"])


@dataclass(frozen=True)
class DepthRun:
    output: Path
    report: Path | None
    reference: str
    correction: DepthCorrection
    laser: LaserWallResult | None = None
    check: DepthCheck | None = None

    def error_figures(self) -> list[ErrorFigure]:
        from tofnav_cli.calibration.depth import error_figures

        return error_figures(self.correction.fit, self.check.stats if self.check else None)

    def to_json(self) -> dict[str, Any]:
        c = self.correction
        summary: dict[str, Any] = {
            "output": str(self.output),
            "reference": self.reference,
            "distances": c.fit["distances"],
            "valid_range_m": list(c.valid_range_m),
            "fit_rms_before_m": c.fit["rms_before_m"],
            "fit_rms_after_m": c.fit["rms_after_m"],
            "fit_rms_of_means_before_m": c.fit["rms_of_means_before_m"],
            "fit_rms_of_means_after_m": c.fit["rms_of_means_after_m"],
            "wiggling_cos_m": c.cos_m,
            "wiggling_sin_m": c.sin_m,
            "harmonics": c.harmonics,
            "amplitude_term_m": c.amplitude_term_m,
            **_laser_info(self.laser),
        }
        if self.check is not None:
            summary["check_rms_before_m"] = self.check.stats["rms_before_m"]
            summary["check_rms_after_m"] = self.check.stats["rms_after_m"]
        if self.report is not None:
            summary["report"] = str(self.report)
        return summary


def _laser_info(laser: LaserWallResult | None) -> dict[str, Any]:
    if laser is None:
        return {}
    return {
        "reference": "laser",
        "extrinsic": laser.extrinsic_source,
        "frames": laser.stats.frames,
        "frames_without_wall": laser.stats.frames_without_wall,
        "stops_rejected": laser.stats.stops_rejected,
    }


def _wall_distances(path: Path) -> list[float]:
    try:
        return [float(v) for v in json.loads(path.read_text(encoding="utf-8"))["wall_distance_m"]]
    except (OSError, KeyError, TypeError, ValueError) as exc:
        raise InputError(f"{path}: expected JSON with a 'wall_distance_m' list ({exc})") from exc


def calibrate_depth(options: DepthOptions, config: Config) -> DepthRun:
    """Wiggling, per-pixel offset and amplitude term of the depth error, written as depth correction YAML."""
    from tofnav_cli.calibration import depth
    from tofnav_cli.calibration.recording import CalibrationTopics
    from tofnav_cli.io.calibration_files import depth_correction_yaml, load_camera_info_yaml

    o = options
    if o.reference not in ("known", "laser"):
        raise InputError(f"--reference {o.reference}: expected known or laser")
    o.check("depth.html", [o.input_path, o.distances, o.intrinsics, o.extrinsic, o.check_capture])
    camera = load_camera_info_yaml(o.intrinsics) if o.intrinsics else None
    laser = None
    if o.reference == "laser":
        if o.distances is not None:
            raise InputError("--distances is for --reference known (the laser gives the distances)")
        laser = depth.read_laser_wall_recording(o.input_path, config, o.topics, o.extrinsic, camera)
        correction = depth.fit_laser_depth_correction(
            laser.data, laser.unambiguous_range_m, amplitude_term=o.amplitude_term
        )
    else:
        if o.extrinsic is not None or o.topics != CalibrationTopics():
            raise InputError("--extrinsic and the topic flags are for --reference laser")
        wall_distances = _wall_distances(o.distances) if o.distances is not None else None
        data, unambiguous = depth.read_wall_capture(o.input_path, wall_distances, camera)
        correction = depth.fit_depth_correction(data, unambiguous, amplitude_term=o.amplitude_term)
    correction.fit.update(_laser_info(laser))
    check = None
    if o.check_capture is not None:
        if laser is not None:
            check_data, _ = depth.read_truth_wall_recording(o.check_capture, config, o.topics, camera)
        else:
            check_data, _ = depth.read_wall_capture(o.check_capture, None, camera)
        check = DepthCheck(o.check_capture, depth.evaluate_correction(check_data, correction))
        correction.fit["check"] = {
            "capture": str(o.check_capture),
            "rms_before_m": check.stats["rms_before_m"],
            "rms_after_m": check.stats["rms_after_m"],
            "rms_of_means_before_m": check.stats["rms_of_means_before_m"],
            "rms_of_means_after_m": check.stats["rms_of_means_after_m"],
        }
    _write_text(o.output, depth_correction_yaml(correction))
    report = None
    if o.report is not None:
        from tofnav_cli.report.calibration_report import depth_report

        report = depth_report(o.report, correction, check.stats if check else None, _header(o.input_path))
    return DepthRun(o.output, report, o.reference, correction, laser, check)


@dataclass(frozen=True)
class ExtrinsicOptions(CalibrationOutputs):
    recording: Path
    topics: CalibrationTopics
    initial: Path | None = None
    depth_correction: Path | None = None
    target_free: bool = False
    parent_frame: str | None = None
    child_frame: str | None = None


@dataclass(frozen=True)
class ExtrinsicRun:
    """Either method's result: ``summary`` is the method's own (translation, rotation, uncertainty, ...)."""

    output: Path
    report: Path | None
    parent_frame: str
    child_frame: str
    initial: str
    initial_given: bool
    target_free: bool
    summary: dict[str, Any]
    snippets: dict[str, str]
    warnings: list[str] = field(default_factory=list)

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "output": str(self.output),
            "initial": self.initial,
            **self.summary,
            "snippets": self.snippets,
        }
        if self.report is not None:
            out["report"] = str(self.report)
        return out


def _pairs(options: ExtrinsicOptions, correction: DepthCorrection | None) -> Iterator[tuple[ToFFrame, LaserScan]]:
    from tofnav_cli.calibration.recording import read_frame_scan_pairs
    from tofnav_cli.core.depth_correction import correct_frame

    for frame, scan in read_frame_scan_pairs(options.recording, options.topics):
        yield (correct_frame(frame, correction) if correction is not None else frame), scan


def _frame_source(o: ExtrinsicOptions) -> str:
    given = [flag for flag, name in (("--parent-frame", o.parent_frame), ("--child-frame", o.child_frame)) if name]
    return f"header frame_id, {' and '.join(given)} given" if given else "header frame_id of the scans and depth images"


def calibrate_extrinsic(options: ExtrinsicOptions, config: Config) -> ExtrinsicRun:
    """Laser -> ToF camera from a board at many poses, or target-free; written as extrinsics YAML."""
    import itertools

    from tofnav_cli.calibration import extrinsic
    from tofnav_cli.calibration.recording import data_frames, laser_from_camera
    from tofnav_cli.calibration.uncertainty import depth_error_m
    from tofnav_cli.io.calibration_files import Extrinsics, extrinsics_yaml, load_depth_correction

    o = options
    o.check("extrinsic.html", [o.recording, o.initial, o.depth_correction])
    for flag, name in (("--parent-frame", o.parent_frame), ("--child-frame", o.child_frame)):
        if name is not None and not name.strip():
            raise InputError(f"{flag}: expected a frame name, got an empty one")
    correction = load_depth_correction(o.depth_correction) if o.depth_correction else None
    depth_error = depth_error_m(correction, config.camera.uncorrected_depth_error_m)
    pairs = _pairs(o, correction)
    first = next(pairs, None)
    if first is None:
        raise InputError(f"{o.recording}: no depth frame has a laser scan within 50 ms")
    laser_frame, camera_frame = data_frames(first[0], first[1], config)
    start_matrix, initial_source = laser_from_camera(
        o.recording, laser_frame, camera_frame, o.initial, config, flag="--initial", thesis_for_any_frames=True
    )
    parent = o.parent_frame or laser_frame
    child = o.child_frame or camera_frame
    pairs = itertools.chain([first], pairs)
    header = _header(o.recording)
    laser_to_camera: np.ndarray[Any, Any]
    if o.target_free:
        from tofnav_cli.calibration.target_free import collect_frames, refine_target_free

        cfg = config.target_free
        frames = collect_frames(pairs, start_matrix, cfg, config.amplitude_filter.threshold)
        tf_result = refine_target_free(frames, start_matrix, cfg, str(o.recording), depth_error)
        summary = tf_result.summary()
        laser_to_camera = tf_result.laser_to_camera
        recorded: dict[str, Any] = {
            "method": summary["method"],
            "residuals": {
                "rms_m": summary["rms_m"],
                "median_abs_m": summary["median_abs_residual_m"],
                "correspondences": summary["correspondences"],
                "frames_used": summary["frames_used"],
            },
            "uncertainty": summary["uncertainty"],
        }

        def write_report(directory: Path) -> Path:
            from tofnav_cli.report.calibration_report import target_free_report

            return target_free_report(directory, tf_result, header)
    else:
        observations = [
            extrinsic.observe_board(frame, scan, config.amplitude_filter.threshold, config.pass_through.max_m)
            for frame, scan in pairs
        ]
        board_result = extrinsic.calibrate_extrinsic(observations, start_matrix, str(o.recording), depth_error)
        summary = board_result.summary()
        laser_to_camera = board_result.laser_to_camera
        recorded = {
            "residuals": {
                "rms_m": summary["rms_m"],
                "per_pose_rms_m": [p["rms_m"] for p in summary["poses"]],
            },
            "per_pose": summary["poses"],
            "uncertainty": summary["uncertainty"],
            "conditioning": summary["conditioning"],
        }

        def write_report(directory: Path) -> Path:
            from tofnav_cli.report.calibration_report import extrinsic_report

            return extrinsic_report(directory, board_result, header)

    lines = extrinsic.snippets(parent, child, laser_to_camera)
    recorded |= {
        "initial": {"source": initial_source, "change": summary["change_from_initial"]},
        "depth_correction": str(o.depth_correction) if o.depth_correction else "none",
        "static_transform_publisher_ros1": lines["ros1"],
        "static_transform_publisher_ros2": lines["ros2"],
        "urdf": lines["urdf"],
    }
    recorded["frames"] = {"data": {"laser": laser_frame, "camera": camera_frame}, "named": _frame_source(o)}
    _write_text(o.output, extrinsics_yaml(Extrinsics(parent, child, laser_to_camera, recorded)))
    return ExtrinsicRun(
        output=o.output,
        report=write_report(o.report) if o.report is not None else None,
        parent_frame=parent,
        child_frame=child,
        initial=initial_source,
        initial_given=o.initial is not None,
        target_free=o.target_free,
        summary=summary,
        snippets=lines,
        warnings=list(summary.get("warnings", [])),
    )


def write_defaults(output: Path, config: Config, force: bool = False) -> list[Path]:
    """The thesis intrinsics and Teo's laser -> camera transform, from the configuration, as files."""
    from tofnav_cli.io.calibration_files import default_files, write_default_files
    from tofnav_cli.io.output_guard import check_outputs
    from tofnav_cli.io.output_guard import output as planned

    names = list(default_files(config))
    check_outputs([planned(output, "-o", "into"), *(planned(output / n, "-o") for n in names)], [], force)
    return write_default_files(output, config)


@dataclass(frozen=True)
class SynthOptions:
    kind: str
    output: Path
    seed: int = 0
    poses: int = 0
    camera_seed: int = 0
    noise_free: bool = False
    fmt: str | None = None
    step_m: float = 0.1
    frames: int = 2
    laser_noise_m: float | None = None
    pose_design: str = "spread"
    force: bool = False


@dataclass(frozen=True)
class SynthRun:
    path: Path
    truth_dir: Path


def _check_format(fmt: str | None) -> None:
    if fmt is not None and fmt not in RECORDING_FORMATS:
        raise InputError(f"--format {fmt}: expected mcap, ros2 or ros1")


def synthesize_capture(options: SynthOptions, config: Config) -> SynthRun:
    """A synthetic calibration capture with its truth in OUT.truth/."""
    from tofnav_cli.io.output_guard import check_outputs, recording_outputs
    from tofnav_cli.io.truth_layout import truth_dir_for
    from tofnav_cli.synth import calibration_captures as cc

    o = options
    if o.kind in ("board", "wall"):
        folder = o.kind == "wall" or o.output.suffix not in (".mcap", ".bag")
        planned = recording_outputs(o.output, "camcube" if folder else None, truth=True)
    elif o.kind in ("board-laser", "wall-laser"):
        planned = recording_outputs(o.output, o.fmt if o.fmt in RECORDING_FORMATS else None, truth=True)
    else:
        planned = []
    check_outputs(planned, [], o.force)
    if o.kind == "board":
        path = cc.write_board_images(o.output, config, o.seed, o.poses or 40, camera_seed=o.camera_seed)
    elif o.kind == "board-laser":
        _check_format(o.fmt)
        if o.laser_noise_m is not None and not 0.0 <= o.laser_noise_m <= 0.5:
            raise InputError(f"--laser-noise {o.laser_noise_m}: expected 0 .. 0.5 m")
        path = cc.write_board_laser_recording(
            o.output, config, o.seed, o.poses or 30, o.fmt, o.camera_seed, o.laser_noise_m, design=o.pose_design
        )
    elif o.kind in ("wall", "wall-laser"):
        if not 0.01 <= o.step_m <= 3.25 or o.frames < 1:
            raise InputError(f"--step {o.step_m} --frames {o.frames}: expected 0.01 .. 3.25 m and 1 or more")
        if o.kind == "wall":
            path = cc.write_wall_capture(
                o.output,
                config,
                o.seed,
                frames_per_distance=o.frames,
                step_m=o.step_m,
                noise_free=o.noise_free,
                camera_seed=o.camera_seed,
            )
        else:
            _check_format(o.fmt)
            path = cc.write_wall_laser_recording(
                o.output,
                config,
                o.seed,
                frames_per_distance=o.frames,
                step_m=o.step_m,
                noise_free=o.noise_free,
                camera_seed=o.camera_seed,
                fmt=o.fmt,
            )
    else:
        raise InputError(f"calibration capture {o.kind!r}: expected one of {', '.join(cc.KINDS)}")
    return SynthRun(path, truth_dir_for(path))

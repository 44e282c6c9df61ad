"""``tofnav calibrate intrinsics | depth | extrinsic | defaults | synth``: the files of ``calib/``."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Protocol

import typer

from tofnav_cli.cli.common import (
    echo,
    echo_lines,
    group,
    guarded,
    load_config_option,
    output_option,
    print_json,
    print_warning,
)
from tofnav_cli.cli.flag_groups import Shared, with_shared
from tofnav_cli.cli.topic_options import CALIBRATION_ROLES, with_topics

if TYPE_CHECKING:
    from tofnav_cli.app.calibrate import DepthRun, ExtrinsicRun, IntrinsicsRun
    from tofnav_cli.calibration.recording import CalibrationTopics
    from tofnav_cli.io.reader import TopicSelection

ImagesOrRecording = Annotated[Path, typer.Argument(metavar="PATH", help="Folder of images or a recording.")]
Board = Annotated[
    str, typer.Option("--board", metavar="COLSxROWS", help="Inner corners COLSxROWS (OpenCV patternSize).")
]
Square = Annotated[float, typer.Option("--square", metavar="METRES", help="Square size in metres.")]
IntrinsicsOutput = Annotated[Path, output_option("camera_info YAML to write.")]
CameraName = Annotated[str, typer.Option("--camera-name", metavar="NAME", help="camera_name in the YAML.")]
WallCapture = Annotated[
    Path,
    typer.Argument(
        metavar="PATH", help="CamCube capture of a wall at known distances, or (--reference laser) a recording."
    ),
]


class DepthReference(StrEnum):
    known = "known"
    laser = "laser"


class CaptureKind(StrEnum):
    board = "board"
    board_laser = "board-laser"
    wall = "wall"
    wall_laser = "wall-laser"


class RecordingFormat(StrEnum):
    mcap = "mcap"
    ros2 = "ros2"
    ros1 = "ros1"


class PoseDesignChoice(StrEnum):
    spread = "spread"
    random = "random"


Reference = Annotated[
    DepthReference,
    typer.Option("--reference", help="known: wall distances of the capture's truth; laser: the laser's wall."),
]
Distances = Annotated[
    Path | None,
    typer.Option("--distances", metavar="FILE", help="truth.json with wall_distance_m (default: INPUT.truth/)."),
]
IntrinsicsFile = Annotated[
    Path | None, typer.Option("--intrinsics", metavar="FILE", help="camera_info YAML (default: the capture's).")
]
ExtrinsicFile = Annotated[
    Path | None,
    typer.Option(
        "--extrinsic",
        metavar="FILE",
        help="laser: front_laser -> camera YAML (default: /tf_static, else the thesis chain).",
    ),
]
CheckCapture = Annotated[
    Path | None,
    typer.Option(
        "--check",
        metavar="PATH",
        help="Another capture (recording for laser) to measure the correction on, against its truth.",
    ),
]
NoAmplitudeTerm = Annotated[bool, typer.Option("--no-amplitude-term", help="Leave the amplitude term out.")]
DepthOutput = Annotated[Path, output_option("Depth correction YAML to write.")]
BoardRecording = Annotated[Path, typer.Argument(metavar="PATH", help="Recording of a board cut by the laser plane.")]
Initial = Annotated[
    Path | None, typer.Option("--initial", metavar="FILE", help="Extrinsics YAML to start from (default: thesis).")
]
DepthCorrection = Annotated[
    Path | None, typer.Option("--depth-correction", metavar="FILE", help="Depth correction YAML to apply first.")
]
ExtrinsicsOutput = Annotated[Path, output_option("Extrinsics YAML to write.")]
TargetFree = Annotated[
    bool,
    typer.Option(
        "--target-free", help="No board: refine x, y, yaw against upright ToF surfaces that the scan plane cuts."
    ),
]
ParentFrame = Annotated[
    str | None,
    typer.Option("--parent-frame", metavar="FRAME", help="Parent frame written (default: the laser scans' frame_id)."),
]
ChildFrame = Annotated[
    str | None,
    typer.Option("--child-frame", metavar="FRAME", help="Child frame written (default: the depth images' frame_id)."),
]
DefaultsOutput = Annotated[Path, output_option("Directory for the thesis default files.", "DIR")]
SynthKind = Annotated[CaptureKind, typer.Argument(help="What to synthesize.")]
SynthOutput = Annotated[
    Path, output_option("Output folder (board, wall) or recording (board-laser, wall-laser).", "PATH")
]
Seed = Annotated[int, typer.Option("--seed", metavar="N", min=0, help="Seed of the poses and the noise.")]
Poses = Annotated[
    int,
    typer.Option("--poses", metavar="N", min=0, max=10_000, help="Board poses (default 40 board, 30 board-laser)."),
]
CameraSeed = Annotated[
    int, typer.Option("--camera-seed", metavar="N", min=0, help="Seed of the camera's fixed pattern (one camera).")
]
NoiseFree = Annotated[
    bool, typer.Option("--noise-free", help="wall, wall-laser: no ToF noise (systematic error only).")
]
SynthFormat = Annotated[
    RecordingFormat | None, typer.Option("--format", help="board-laser, wall-laser: the format (default by name).")
]
Step = Annotated[
    float,
    typer.Option(
        "--step", metavar="METRES", help="wall, wall-laser: distance step in metres, 0.01 .. 3.25 (walls 0.5 .. 7 m)."
    ),
]
Frames = Annotated[int, typer.Option("--frames", metavar="N", help="wall, wall-laser: frames per distance and albedo.")]
LaserNoise = Annotated[
    float | None,
    typer.Option(
        "--laser-noise", metavar="METRES", help="board-laser: the laser's range noise in metres (default 0.01)."
    ),
]
PoseDesign = Annotated[
    PoseDesignChoice,
    typer.Option(
        "--pose-design", help="board-laser: spread (stratified: tilts, bearings and distances all covered) or random."
    ),
]


class _Result(Protocol):
    def to_json(self) -> dict[str, Any]: ...


def show(result: _Result, json_out: bool, lines: Callable[[], Iterable[str]]) -> None:
    """A workflow's result: its JSON summary on stdout, or its human lines."""
    if json_out:
        print_json(result.to_json())
        return
    for line in lines():
        echo_lines(line)


def _topics(topics: TopicSelection) -> CalibrationTopics:
    from tofnav_cli.calibration.recording import CalibrationTopics

    return CalibrationTopics(topics.depth, topics.amplitude, topics.camera_info, topics.laser)


def _intrinsics_lines(run: IntrinsicsRun) -> Iterable[str]:
    result = run.result
    cam = result.camera
    used = sum(v.used for v in result.views)
    yield f"fx {cam.fx:.3f}  fy {cam.fy:.3f}  cx {cam.cx:.3f}  cy {cam.cy:.3f}  ({result.model})"
    yield f"distortion {', '.join(f'{d:.6f}' for d in cam.distortion)}"
    yield (
        f"RMS {result.rms_px:.4f} px, {used} views used, {len(result.views) - used} rejected, "
        f"coverage {result.coverage:.0%}"
    )
    yield str(run.output)


def _depth_lines(run: DepthRun) -> Iterable[str]:
    fit = run.correction.fit
    if run.laser is not None:
        yield (
            f"laser reference, extrinsic from {run.laser.extrinsic_source}; {run.laser.stats.frames} frames, "
            f"{run.laser.stats.frames_without_wall} without a wall"
        )
    yield f"{fit['distances']} distances"
    for figure in run.error_figures():
        source = "fit data" if figure.data == "fit" else f"check {run.check.capture if run.check else ''}"
        yield f"{source}: {figure.label}: {1000 * figure.before_m:.1f} mm -> {1000 * figure.after_m:.1f} mm"
    yield str(run.output)


def _extrinsic_lines(run: ExtrinsicRun) -> Iterable[str]:
    summary = run.summary
    if not run.initial_given:
        yield f"initial transform: {run.initial}"
    t, rpy = summary["translation"], summary["rotation_rpy"]
    unc = summary["uncertainty"]
    yield (
        f"{run.parent_frame} -> {run.child_frame}: xyz {t[0]:.4f} {t[1]:.4f} {t[2]:.4f} m, "
        f"rpy {rpy[0]:.5f} {rpy[1]:.5f} {rpy[2]:.5f} rad"
    )
    if run.target_free:
        known = unc["determined_by_the_data"]

        def std(axis: str, value: float, unit: str) -> str:
            return f"{axis} {value:.3f} {unit}" if known.get(axis) else f"{axis} -"

        yield (
            f"target-free: {summary['correspondences']} correspondences in {summary['frames_used']} "
            f"frames, RMS {1000 * summary['rms_m']:.1f} mm; refined {', '.join(unc['refined'])} "
            f"(std {std('x', 1000 * unc['translation_std_m'][0], 'mm')}, "
            f"{std('y', 1000 * unc['translation_std_m'][1], 'mm')}, "
            f"{std('yaw', unc['rotation_std_deg'][2], 'deg')}); held {', '.join(unc['held_at_initial'])}"
        )
        undetermined = [a for a in unc["refined"] if not known.get(a)]
        if undetermined:
            yield f"  not determined by these surfaces (kept near the initial value): {', '.join(undetermined)}"
    else:
        yield (
            f"RMS {1000 * summary['rms_m']:.1f} mm over {summary['poses_used']} poses "
            f"({summary['poses_rejected']} rejected); std along x y z "
            f"{' '.join(f'{1000 * v:.1f}' for v in unc['translation_std_m'])} mm, about x y z "
            f"{' '.join(f'{v:.3f}' for v in unc['rotation_std_deg'])} deg"
        )
    if "terms" in unc:
        terms = unc["terms"]
        yield (
            f"  std: noise, residuals sharing a ToF surface and a ToF range bias of "
            f"{1000 * terms['depth_bias']['range_error_m']:.1f} mm"
            + (f", times {terms['inflation']:g} (measured coverage)" if terms["inflation"] != 1.0 else "")
        )
    yield run.snippets["urdf"]
    yield run.snippets["ros2"]
    yield str(run.output)


def register(app: typer.Typer) -> None:
    calibrate = group("Camera, depth-error and laser-vs-ToF calibration.")

    @calibrate.command("intrinsics")
    @guarded
    @with_topics("amplitude")
    @with_shared("report", "json", "config", "force", "strict")
    def intrinsics(
        input_path: ImagesOrRecording,
        *,
        topics: TopicSelection,
        shared: Shared,
        board: Board,
        square: Square,
        output: IntrinsicsOutput = Path("calib/intrinsics.yaml"),
        camera_name: CameraName = "camcube",
    ) -> None:
        """Camera matrix and distortion from checkerboard views."""
        from tofnav_cli.app.calibrate import IntrinsicsOptions, calibrate_intrinsics

        load_config_option(shared.config)
        options = IntrinsicsOptions(
            input_path,
            board,
            square,
            topics.amplitude,
            camera_name,
            output=output,
            report=shared.report,
            force=shared.force,
        )
        run = calibrate_intrinsics(options)
        show(run, shared.json_out, lambda: _intrinsics_lines(run))

    @calibrate.command("depth")
    @guarded
    @with_topics(*CALIBRATION_ROLES)
    @with_shared("report", "json", "config", "force", "strict")
    def depth(
        input_path: WallCapture,
        *,
        topics: TopicSelection,
        shared: Shared,
        reference: Reference = DepthReference.known,
        distances: Distances = None,
        intrinsics_file: IntrinsicsFile = None,
        extrinsic: ExtrinsicFile = None,
        check: CheckCapture = None,
        no_amplitude_term: NoAmplitudeTerm = False,
        output: DepthOutput = Path("calib/depth.yaml"),
    ) -> None:
        """Wiggling, per-pixel offset and amplitude term of the depth error, from a flat wall."""
        from tofnav_cli.app.calibrate import DepthOptions, calibrate_depth

        config = load_config_option(shared.config)
        options = DepthOptions(
            input_path,
            _topics(topics),
            reference.value,
            distances,
            intrinsics_file,
            extrinsic,
            check,
            not no_amplitude_term,
            output=output,
            report=shared.report,
            force=shared.force,
        )
        run = calibrate_depth(options, config)
        show(run, shared.json_out, lambda: _depth_lines(run))

    @calibrate.command("extrinsic")
    @guarded
    @with_topics(*CALIBRATION_ROLES)
    @with_shared("report", "json", "config", "force", "strict")
    def extrinsic(
        recording: BoardRecording,
        *,
        topics: TopicSelection,
        shared: Shared,
        initial: Initial = None,
        depth_correction: DepthCorrection = None,
        output: ExtrinsicsOutput = Path("calib/extrinsics.yaml"),
        target_free: TargetFree = False,
        parent_frame: ParentFrame = None,
        child_frame: ChildFrame = None,
    ) -> None:
        """Laser -> ToF camera transform from a planar board at many poses (point-to-plane), or target-free."""
        from tofnav_cli.app.calibrate import ExtrinsicOptions, calibrate_extrinsic

        config = load_config_option(shared.config)
        options = ExtrinsicOptions(
            recording,
            _topics(topics),
            initial,
            depth_correction,
            target_free,
            parent_frame,
            child_frame,
            output=output,
            report=shared.report,
            force=shared.force,
        )
        run = calibrate_extrinsic(options, config)
        for warning in run.warnings:
            print_warning(warning)
        show(run, shared.json_out, lambda: _extrinsic_lines(run))

    @calibrate.command("defaults")
    @guarded
    @with_shared("config", "force")
    def defaults(*, shared: Shared, output: DefaultsOutput = Path("calib")) -> None:
        """Write the thesis intrinsics and Teo's laser -> camera transform (from the configuration) as files."""
        from tofnav_cli.app.calibrate import write_defaults

        for path in write_defaults(output, load_config_option(shared.config), shared.force):
            echo(str(path))

    @calibrate.command("synth")
    @guarded
    @with_shared("config", "force")
    def synth(
        kind: SynthKind,
        *,
        shared: Shared,
        output: SynthOutput,
        seed: Seed = 0,
        poses: Poses = 0,
        camera_seed: CameraSeed = 0,
        noise_free: NoiseFree = False,
        fmt: SynthFormat = None,
        step: Step = 0.1,
        frames: Frames = 2,
        laser_noise: LaserNoise = None,
        pose_design: PoseDesign = PoseDesignChoice.spread,
    ) -> None:
        """Synthetic calibration captures with their truth in OUT.truth/."""
        from tofnav_cli.app.calibrate import SynthOptions, synthesize_capture

        config = load_config_option(shared.config)
        options = SynthOptions(
            kind.value,
            output,
            seed,
            poses,
            camera_seed,
            noise_free,
            None if fmt is None else fmt.value,
            step,
            frames,
            laser_noise,
            pose_design.value,
            shared.force,
        )
        run = synthesize_capture(options, config)
        echo(str(run.path))
        echo(str(run.truth_dir))

    app.add_typer(calibrate, name="calibrate")

"""``tofnav calibrate intrinsics | depth | extrinsic | defaults | synth``: the files of ``calib/``."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Protocol

import typer

from tofnav_cli.cli.common import (
    ConfigOption,
    ReportDir,
    echo,
    echo_lines,
    guarded,
    load_config_option,
    output_option,
    print_json,
    print_warning,
)
from tofnav_cli.cli.topic_options import (
    AmplitudeTopic,
    CameraInfoTopic,
    DepthTopic,
    ForceFlag,
    JsonFlag,
    LaserTopic,
    StrictFlag,
)

if TYPE_CHECKING:
    from tofnav_cli.app.calibrate import DepthRun, ExtrinsicRun, IntrinsicsRun
    from tofnav_cli.calibration.recording import CalibrationTopics


class _Result(Protocol):
    def to_json(self) -> dict[str, Any]: ...


def show(result: _Result, json_out: bool, lines: Callable[[], Iterable[str]]) -> None:
    """A workflow's result: its JSON summary on stdout, or its human lines."""
    if json_out:
        print_json(result.to_json())
        return
    for line in lines():
        echo_lines(line)


def _topics(depth: str | None, amplitude: str | None, camera_info: str | None, laser: str | None) -> CalibrationTopics:
    from tofnav_cli.calibration.recording import CalibrationTopics

    return CalibrationTopics(depth, amplitude, camera_info, laser)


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
    group = typer.Typer(help="Camera, depth-error and laser-vs-ToF calibration.", no_args_is_help=True)

    @group.command("intrinsics")
    @guarded
    def intrinsics(
        *,
        input_path: Annotated[Path, typer.Argument(metavar="INPUT", help="Folder of images or a recording.")],
        board: Annotated[str, typer.Option("--board", help="Inner corners COLSxROWS (OpenCV patternSize).")],
        square: Annotated[float, typer.Option("--square", help="Square size in metres.")],
        output: Annotated[Path, output_option("camera_info YAML to write.")] = Path("calib/intrinsics.yaml"),
        report: ReportDir = None,
        amplitude_topic: AmplitudeTopic = None,
        camera_name: Annotated[str, typer.Option("--camera-name", help="camera_name in the YAML.")] = "camcube",
        json_out: JsonFlag = False,
        config_file: ConfigOption = None,
        force: ForceFlag = False,
        strict: StrictFlag = False,
    ) -> None:
        """Camera matrix and distortion from checkerboard views."""
        from tofnav_cli.app.calibrate import IntrinsicsOptions, calibrate_intrinsics

        load_config_option(config_file)
        options = IntrinsicsOptions(
            input_path, board, square, amplitude_topic, camera_name, output=output, report=report, force=force
        )
        run = calibrate_intrinsics(options)
        show(run, json_out, lambda: _intrinsics_lines(run))

    @group.command("depth")
    @guarded
    def depth(
        *,
        input_path: Annotated[
            Path,
            typer.Argument(
                metavar="INPUT",
                help="CamCube capture of a wall at known distances, or (--reference laser) a recording.",
            ),
        ],
        reference: Annotated[
            str,
            typer.Option("--reference", help="known: wall distances of the capture's truth; laser: the laser's wall."),
        ] = "known",
        distances: Annotated[
            Path | None,
            typer.Option("--distances", help="truth.json with wall_distance_m (default: INPUT.truth/)."),
        ] = None,
        intrinsics_file: Annotated[
            Path | None, typer.Option("--intrinsics", help="camera_info YAML (default: the capture's).")
        ] = None,
        extrinsic: Annotated[
            Path | None,
            typer.Option(
                "--extrinsic",
                help="laser: front_laser -> camera YAML (default: /tf_static, else the thesis chain).",
            ),
        ] = None,
        depth_topic: DepthTopic = None,
        amplitude_topic: AmplitudeTopic = None,
        camera_info_topic: CameraInfoTopic = None,
        laser_topic: LaserTopic = None,
        check: Annotated[
            Path | None,
            typer.Option(
                "--check",
                help="Another capture (recording for laser) to measure the correction on, against its truth.",
            ),
        ] = None,
        no_amplitude_term: Annotated[
            bool, typer.Option("--no-amplitude-term", help="Leave the amplitude term out.")
        ] = False,
        output: Annotated[Path, output_option("Depth correction YAML to write.")] = Path("calib/depth.yaml"),
        report: ReportDir = None,
        json_out: JsonFlag = False,
        config_file: ConfigOption = None,
        force: ForceFlag = False,
        strict: StrictFlag = False,
    ) -> None:
        """Wiggling, per-pixel offset and amplitude term of the depth error, from a flat wall."""
        from tofnav_cli.app.calibrate import DepthOptions, calibrate_depth
        from tofnav_cli.errors import InputError

        if reference not in ("known", "laser"):
            raise InputError(f"--reference {reference}: expected known or laser")
        config = load_config_option(config_file)
        topics = _topics(depth_topic, amplitude_topic, camera_info_topic, laser_topic)
        options = DepthOptions(
            input_path,
            topics,
            reference,
            distances,
            intrinsics_file,
            extrinsic,
            check,
            not no_amplitude_term,
            output=output,
            report=report,
            force=force,
        )
        run = calibrate_depth(options, config)
        show(run, json_out, lambda: _depth_lines(run))

    @group.command("extrinsic")
    @guarded
    def extrinsic(
        *,
        recording: Annotated[Path, typer.Argument(help="Recording of a board cut by the laser plane.")],
        depth_topic: DepthTopic = None,
        amplitude_topic: AmplitudeTopic = None,
        camera_info_topic: CameraInfoTopic = None,
        laser_topic: LaserTopic = None,
        initial: Annotated[
            Path | None, typer.Option("--initial", help="Extrinsics YAML to start from (default: thesis).")
        ] = None,
        depth_correction: Annotated[
            Path | None, typer.Option("--depth-correction", help="Depth correction YAML to apply first.")
        ] = None,
        output: Annotated[Path, output_option("Extrinsics YAML to write.")] = Path("calib/extrinsics.yaml"),
        report: ReportDir = None,
        json_out: JsonFlag = False,
        config_file: ConfigOption = None,
        target_free: Annotated[
            bool,
            typer.Option(
                "--target-free",
                help="No board: refine x, y, yaw against upright ToF surfaces that the scan plane cuts.",
            ),
        ] = False,
        parent_frame: Annotated[
            str | None,
            typer.Option("--parent-frame", help="Parent frame written (default: the laser scans' frame_id)."),
        ] = None,
        child_frame: Annotated[
            str | None,
            typer.Option("--child-frame", help="Child frame written (default: the depth images' frame_id)."),
        ] = None,
        force: ForceFlag = False,
        strict: StrictFlag = False,
    ) -> None:
        """Laser -> ToF camera transform from a planar board at many poses (point-to-plane), or target-free."""
        from tofnav_cli.app.calibrate import ExtrinsicOptions, calibrate_extrinsic

        config = load_config_option(config_file)
        topics = _topics(depth_topic, amplitude_topic, camera_info_topic, laser_topic)
        options = ExtrinsicOptions(
            recording,
            topics,
            initial,
            depth_correction,
            target_free,
            parent_frame,
            child_frame,
            output=output,
            report=report,
            force=force,
        )
        run = calibrate_extrinsic(options, config)
        for warning in run.warnings:
            print_warning(warning)
        show(run, json_out, lambda: _extrinsic_lines(run))

    @group.command("defaults")
    @guarded
    def defaults(
        output: Annotated[Path, output_option("Directory for the thesis default files.")] = Path("calib"),
        config_file: ConfigOption = None,
        force: ForceFlag = False,
    ) -> None:
        """Write the thesis intrinsics and Teo's laser -> camera transform (from the configuration) as files."""
        from tofnav_cli.app.calibrate import write_defaults

        for path in write_defaults(output, load_config_option(config_file), force):
            echo(str(path))

    @group.command("synth")
    @guarded
    def synth(
        *,
        kind: Annotated[str, typer.Argument(help="board | board-laser | wall | wall-laser")],
        output: Annotated[Path, output_option("Output folder (board, wall) or recording (board-laser, wall-laser).")],
        seed: Annotated[int, typer.Option("--seed", min=0, help="Seed of the poses and the noise.")] = 0,
        poses: Annotated[
            int, typer.Option("--poses", min=0, max=10_000, help="Board poses (default 40 board, 30 board-laser).")
        ] = 0,
        camera_seed: Annotated[
            int, typer.Option("--camera-seed", min=0, help="Seed of the camera's fixed pattern (one camera).")
        ] = 0,
        noise_free: Annotated[
            bool,
            typer.Option("--noise-free", help="wall, wall-laser: no ToF noise (systematic error only)."),
        ] = False,
        fmt: Annotated[
            str | None,
            typer.Option("--format", help="board-laser, wall-laser: mcap | ros2 | ros1 (default by name)."),
        ] = None,
        step: Annotated[
            float,
            typer.Option("--step", help="wall, wall-laser: distance step in metres, 0.01 .. 3.25 (walls 0.5 .. 7 m)."),
        ] = 0.1,
        frames: Annotated[int, typer.Option("--frames", help="wall, wall-laser: frames per distance and albedo.")] = 2,
        laser_noise: Annotated[
            float | None,
            typer.Option("--laser-noise", help="board-laser: the laser's range noise in metres (default 0.01)."),
        ] = None,
        pose_design: Annotated[
            str,
            typer.Option(
                "--pose-design",
                help="board-laser: spread (stratified: tilts, bearings and distances all covered) | random.",
            ),
        ] = "spread",
        config_file: ConfigOption = None,
        force: ForceFlag = False,
    ) -> None:
        """Synthetic calibration captures with their truth in OUT.truth/."""
        from tofnav_cli.app.calibrate import SynthOptions, synthesize_capture

        config = load_config_option(config_file)
        options = SynthOptions(
            kind, output, seed, poses, camera_seed, noise_free, fmt, step, frames, laser_noise, pose_design, force
        )
        run = synthesize_capture(options, config)
        echo(str(run.path))
        echo(str(run.truth_dir))

    app.add_typer(group, name="calibrate")

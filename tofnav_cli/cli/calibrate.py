"""``tofnav calibrate intrinsics | depth | extrinsic | defaults | synth``: the files of ``calib/``."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from tofnav_cli.cli.common import ConfigOption, echo, echo_lines, guarded, load_config_option, print_json, print_warning
from tofnav_cli.cli.topic_options import ForceFlag, StrictFlag


def _header(input_path: Path) -> dict[str, str]:
    from tofnav_cli.io.writer import provenance

    meta = provenance(None, None)
    return {"input": str(input_path), "tofnav": meta["tofnav_version"], "command": meta["command_line"]}


def _write_text(path: Path, text: str) -> None:
    from tofnav_cli.io.writer import AtomicFile

    with AtomicFile(path) as handle:
        handle.write(text)


def _check(
    output: Path, report: Path | None, page: str, inputs: list[Path | None], force: bool
) -> None:
    """The calibration file and its report page may be written (io/output_guard.py); before any work."""
    from tofnav_cli.io.output_guard import check_outputs, report_outputs
    from tofnav_cli.io.output_guard import output as planned

    given = [p for p in inputs if p is not None]
    check_outputs([planned(output, "-o"), *report_outputs(report, page)], given, force)


def register(app: typer.Typer) -> None:
    group = typer.Typer(help="Camera, depth-error and laser-vs-ToF calibration.", no_args_is_help=True)

    @group.command("intrinsics")
    @guarded
    def intrinsics(
        *,
        input_path: Annotated[Path, typer.Argument(metavar="INPUT", help="Folder of images or a recording.")],
        board: Annotated[str, typer.Option("--board", help="Inner corners COLSxROWS (OpenCV patternSize).")],
        square: Annotated[float, typer.Option("--square", help="Square size in metres.")],
        output: Annotated[Path, typer.Option("-o", "--output", help="camera_info YAML to write.")] = Path(
            "calib/intrinsics.yaml"
        ),
        report: Annotated[
            Path | None, typer.Option("--report", help="Directory for the HTML report.")
        ] = None,
        amplitude_topic: Annotated[
            str | None, typer.Option("--amplitude-topic", help="Image topic of a recording.")
        ] = None,
        camera_name: Annotated[
            str, typer.Option("--camera-name", help="camera_name in the YAML.")
        ] = "camcube",
        json_out: Annotated[bool, typer.Option("--json", help="One JSON summary on stdout.")] = False,
        config_file: ConfigOption = None,
        force: ForceFlag = False,
        strict: StrictFlag = False,
    ) -> None:
        """Camera matrix and distortion from checkerboard views."""
        from tofnav_cli.calibration.intrinsics import calibrate_intrinsics, load_image_folder, parse_board
        from tofnav_cli.errors import InputError
        from tofnav_cli.io.calibration_files import camera_info_yaml

        load_config_option(config_file)
        pattern = parse_board(board)
        if not square > 0:
            raise InputError(f"--square {square}: expected a positive size in metres")
        _check(output, report, "intrinsics.html", [input_path], force)
        if input_path.is_dir() and not (input_path / "metadata.yaml").is_file():
            images = load_image_folder(input_path)
        elif input_path.exists():
            from tofnav_cli.calibration.recording import read_amplitude_images

            images = read_amplitude_images(input_path, amplitude_topic)
        else:
            raise InputError(f"{input_path}: not found (expected a folder of images or a recording)")
        result = calibrate_intrinsics(images, pattern, square, str(input_path))
        _write_text(output, camera_info_yaml(result.camera, camera_name))
        summary: dict[str, Any] = {"output": str(output), **result.summary()}
        if report is not None:
            from tofnav_cli.report.calibration_report import intrinsics_report

            example = next(img for (name, img), v in zip(images, result.views, strict=True) if v.used)
            summary["report"] = str(intrinsics_report(report, result, example, _header(input_path)))
        if json_out:
            print_json(summary)
            return
        cam = result.camera
        echo(f"fx {cam.fx:.3f}  fy {cam.fy:.3f}  cx {cam.cx:.3f}  cy {cam.cy:.3f}  ({result.model})")
        echo(f"distortion {', '.join(f'{d:.6f}' for d in cam.distortion)}")
        echo(
            f"RMS {result.rms_px:.4f} px, {summary['views_used']} views used, "
            f"{summary['views_rejected']} rejected, "
            f"coverage {result.coverage:.0%}"
        )
        echo(str(output))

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
            typer.Option(
                "--reference", help="known: wall distances of the capture's truth; laser: the laser's wall."
            ),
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
        depth_topic: Annotated[
            str | None, typer.Option("--depth-topic", help="laser: depth image topic.")
        ] = None,
        amplitude_topic: Annotated[
            str | None, typer.Option("--amplitude-topic", help="laser: amplitude image topic.")
        ] = None,
        camera_info_topic: Annotated[
            str | None, typer.Option("--camera-info-topic", help="laser: CameraInfo topic.")
        ] = None,
        laser_topic: Annotated[str | None, typer.Option("--laser-topic", help="laser: LaserScan topic.")] = None,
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
        output: Annotated[
            Path, typer.Option("-o", "--output", help="Depth correction YAML to write.")
        ] = Path("calib/depth.yaml"),
        report: Annotated[
            Path | None, typer.Option("--report", help="Directory for the HTML report.")
        ] = None,
        json_out: Annotated[bool, typer.Option("--json", help="One JSON summary on stdout.")] = False,
        config_file: ConfigOption = None,
        force: ForceFlag = False,
        strict: StrictFlag = False,
    ) -> None:
        """Wiggling, per-pixel offset and amplitude term of the depth error, from a flat wall."""
        import json

        from tofnav_cli.calibration.depth import (
            evaluate_correction,
            fit_depth_correction,
            fit_laser_depth_correction,
            read_laser_wall_recording,
            read_truth_wall_recording,
            read_wall_capture,
        )
        from tofnav_cli.calibration.recording import CalibrationTopics
        from tofnav_cli.errors import InputError
        from tofnav_cli.io.calibration_files import depth_correction_yaml, load_camera_info_yaml

        if reference not in ("known", "laser"):
            raise InputError(f"--reference {reference}: expected known or laser")
        config = load_config_option(config_file)
        _check(output, report, "depth.html", [input_path, distances, intrinsics_file, extrinsic, check], force)
        camera = load_camera_info_yaml(intrinsics_file) if intrinsics_file else None
        topics = CalibrationTopics(depth_topic, amplitude_topic, camera_info_topic, laser_topic)
        laser_info: dict[str, Any] = {}
        if reference == "laser":
            if distances is not None:
                raise InputError("--distances is for --reference known (the laser gives the distances)")
            result = read_laser_wall_recording(input_path, config, topics, extrinsic, camera)
            correction = fit_laser_depth_correction(
                result.data, result.unambiguous_range_m, amplitude_term=not no_amplitude_term
            )
            laser_info = {
                "reference": "laser",
                "extrinsic": result.extrinsic_source,
                "frames": result.stats.frames,
                "frames_without_wall": result.stats.frames_without_wall,
                "stops_rejected": result.stats.stops_rejected,
            }
            correction.fit.update(laser_info)
        else:
            if extrinsic is not None or topics != CalibrationTopics():
                raise InputError("--extrinsic and the topic flags are for --reference laser")
            wall_distances = None
            if distances is not None:
                try:
                    wall_distances = [
                        float(v) for v in json.loads(distances.read_text(encoding="utf-8"))["wall_distance_m"]
                    ]
                except (OSError, KeyError, TypeError, ValueError) as exc:
                    raise InputError(
                        f"{distances}: expected JSON with a 'wall_distance_m' list ({exc})"
                    ) from exc
            data, unambiguous = read_wall_capture(input_path, wall_distances, camera)
            correction = fit_depth_correction(data, unambiguous, amplitude_term=not no_amplitude_term)
        check_stats = None
        if check is not None:
            if reference == "laser":
                check_data, _ = read_truth_wall_recording(check, config, topics, camera)
            else:
                check_data, _ = read_wall_capture(check, None, camera)
            check_stats = evaluate_correction(check_data, correction)
            correction.fit["check"] = {
                "capture": str(check),
                "rms_before_m": check_stats["rms_before_m"],
                "rms_after_m": check_stats["rms_after_m"],
            }
        _write_text(output, depth_correction_yaml(correction))
        summary: dict[str, Any] = {
            "output": str(output),
            "reference": reference,
            "distances": correction.fit["distances"],
            "valid_range_m": list(correction.valid_range_m),
            "fit_rms_before_m": correction.fit["rms_before_m"],
            "fit_rms_after_m": correction.fit["rms_after_m"],
            "fit_rms_of_means_before_m": correction.fit["rms_of_means_before_m"],
            "fit_rms_of_means_after_m": correction.fit["rms_of_means_after_m"],
            "wiggling_cos_m": correction.cos_m,
            "wiggling_sin_m": correction.sin_m,
            "harmonics": correction.harmonics,
            "amplitude_term_m": correction.amplitude_term_m,
            **laser_info,
        }
        if check_stats is not None:
            summary["check_rms_before_m"] = check_stats["rms_before_m"]
            summary["check_rms_after_m"] = check_stats["rms_after_m"]
        if report is not None:
            from tofnav_cli.report.calibration_report import depth_report

            summary["report"] = str(depth_report(report, correction, check_stats, _header(input_path)))
        if json_out:
            print_json(summary)
            return
        if reference == "laser":
            echo(
                f"laser reference, extrinsic from {result.extrinsic_source}; {result.stats.frames} frames, "
                f"{result.stats.frames_without_wall} without a wall"
            )
        echo(
            f"{summary['distances']} distances; image-median error RMS "
            f"{1000 * summary['fit_rms_of_means_before_m']:.1f} mm "
            f"-> {1000 * summary['fit_rms_of_means_after_m']:.1f} mm"
        )
        if check_stats is not None:
            echo(
                f"check {check}: systematic error RMS {1000 * check_stats['rms_before_m']:.1f} mm -> "
                f"{1000 * check_stats['rms_after_m']:.1f} mm"
            )
        echo(str(output))

    @group.command("extrinsic")
    @guarded
    def extrinsic(
        *,
        recording: Annotated[Path, typer.Argument(help="Recording of a board cut by the laser plane.")],
        depth_topic: Annotated[
            str | None, typer.Option("--depth-topic", help="Depth image topic (32FC1 m / 16UC1 mm).")
        ] = None,
        amplitude_topic: Annotated[
            str | None, typer.Option("--amplitude-topic", help="Amplitude image topic.")
        ] = None,
        camera_info_topic: Annotated[
            str | None, typer.Option("--camera-info-topic", help="CameraInfo topic.")
        ] = None,
        laser_topic: Annotated[str | None, typer.Option("--laser-topic", help="LaserScan topic.")] = None,
        initial: Annotated[
            Path | None, typer.Option("--initial", help="Extrinsics YAML to start from (default: thesis).")
        ] = None,
        depth_correction: Annotated[
            Path | None, typer.Option("--depth-correction", help="Depth correction YAML to apply first.")
        ] = None,
        output: Annotated[Path, typer.Option("-o", "--output", help="Extrinsics YAML to write.")] = Path(
            "calib/extrinsics.yaml"
        ),
        report: Annotated[
            Path | None, typer.Option("--report", help="Directory for the HTML report.")
        ] = None,
        json_out: Annotated[bool, typer.Option("--json", help="One JSON summary on stdout.")] = False,
        config_file: ConfigOption = None,
        target_free: Annotated[
            bool,
            typer.Option(
                "--target-free",
                help="No board: refine x, y, yaw against upright ToF surfaces that the scan plane cuts.",
            ),
        ] = False,
        force: ForceFlag = False,
        strict: StrictFlag = False,
    ) -> None:
        """Laser -> ToF camera transform from a planar board at many poses (point-to-plane), or target-free."""
        from tofnav_cli.calibration.extrinsic import calibrate_extrinsic, observe_board, snippets
        from tofnav_cli.calibration.recording import CalibrationTopics, read_frame_scan_pairs
        from tofnav_cli.core.depth_correction import correct_frame
        from tofnav_cli.errors import InputError
        from tofnav_cli.io.calibration_files import (
            Extrinsics,
            extrinsics_yaml,
            load_depth_correction,
            load_extrinsics_yaml,
            thesis_extrinsics,
        )

        config = load_config_option(config_file)
        _check(output, report, "extrinsic.html", [recording, initial, depth_correction], force)
        start = load_extrinsics_yaml(initial) if initial else thesis_extrinsics(config)
        if (start.parent_frame, start.child_frame) != (config.frames.laser_frame, config.camera.frame_id):
            raise InputError(
                f"{initial}: transform {start.parent_frame} -> {start.child_frame}, expected "
                f"{config.frames.laser_frame} -> {config.camera.frame_id}"
            )
        correction = load_depth_correction(depth_correction) if depth_correction else None
        topics = CalibrationTopics(depth_topic, amplitude_topic, camera_info_topic, laser_topic)
        pairs = (
            ((correct_frame(f, correction) if correction is not None else f), s)
            for f, s in read_frame_scan_pairs(recording, topics)
        )
        initial_source = str(initial) if initial else "thesis defaults (config frames.tf_chain)"
        if target_free:
            from tofnav_cli.calibration.target_free import collect_frames, refine_target_free

            cfg = config.target_free
            tf_result = refine_target_free(
                collect_frames(pairs, start.matrix, cfg), start.matrix, cfg, str(recording)
            )
            tf_summary = tf_result.summary()
            tf_lines = snippets(start.parent_frame, start.child_frame, tf_result.laser_to_camera)
            tf_extra = {
                "method": tf_summary["method"],
                "residuals": {
                    "rms_m": tf_summary["rms_m"],
                    "median_abs_m": tf_summary["median_abs_residual_m"],
                    "correspondences": tf_summary["correspondences"],
                    "frames_used": tf_summary["frames_used"],
                },
                "uncertainty": tf_summary["uncertainty"],
                "initial": {"source": initial_source, "change": tf_summary["change_from_initial"]},
                "depth_correction": str(depth_correction) if depth_correction else "none",
                "static_transform_publisher_ros1": tf_lines["ros1"],
                "static_transform_publisher_ros2": tf_lines["ros2"],
                "urdf": tf_lines["urdf"],
            }
            _write_text(
                output,
                extrinsics_yaml(
                    Extrinsics(start.parent_frame, start.child_frame, tf_result.laser_to_camera, tf_extra)
                ),
            )
            tf_out: dict[str, Any] = {
                "output": str(output),
                "initial": initial_source,
                **tf_summary,
                "snippets": tf_lines,
            }
            if report is not None:
                from tofnav_cli.report.calibration_report import target_free_report

                tf_out["report"] = str(target_free_report(report, tf_result, _header(recording)))
            if json_out:
                print_json(tf_out)
                return
            if initial is None:
                echo("initial transform: thesis defaults (config frames.tf_chain)")
            t, rpy = tf_summary["translation"], tf_summary["rotation_rpy"]
            unc = tf_summary["uncertainty"]
            echo(
                f"{start.parent_frame} -> {start.child_frame}: xyz {t[0]:.4f} {t[1]:.4f} {t[2]:.4f} m, "
                f"rpy {rpy[0]:.5f} {rpy[1]:.5f} {rpy[2]:.5f} rad"
            )
            known = unc["determined_by_the_data"]

            def std(axis: str, value: float, unit: str) -> str:
                return f"{axis} {value:.3f} {unit}" if known.get(axis) else f"{axis} -"

            undetermined = [a for a in unc["refined"] if not known.get(a)]
            echo(
                f"target-free: {tf_summary['correspondences']} correspondences in {tf_summary['frames_used']} "
                f"frames, RMS {1000 * tf_summary['rms_m']:.1f} mm; refined {', '.join(unc['refined'])} "
                f"(std {std('x', 1000 * unc['translation_std_m'][0], 'mm')}, "
                f"{std('y', 1000 * unc['translation_std_m'][1], 'mm')}, "
                f"{std('yaw', unc['rotation_std_deg'][2], 'deg')}); held {', '.join(unc['held_at_initial'])}"
            )
            if undetermined:
                echo(
                    f"  not determined by these surfaces (kept near the initial value): {', '.join(undetermined)}"
                )
            echo_lines(tf_lines["urdf"])
            echo(tf_lines["ros2"])
            echo(str(output))
            return
        observations = []
        for frame, scan in pairs:
            observations.append(
                observe_board(frame, scan, config.amplitude_filter.threshold, config.pass_through.max_m)
            )
        result = calibrate_extrinsic(observations, start.matrix, str(recording))
        summary = result.summary()
        for warning in summary["warnings"]:
            print_warning(warning)
        lines = snippets(start.parent_frame, start.child_frame, result.laser_to_camera)
        extra = {
            "residuals": {
                "rms_m": summary["rms_m"],
                "per_pose_rms_m": [p["rms_m"] for p in summary["poses"]],
            },
            "per_pose": summary["poses"],
            "uncertainty": summary["uncertainty"],
            "conditioning": summary["conditioning"],
            "initial": {
                "source": initial_source,
                "change": summary["change_from_initial"],
            },
            "depth_correction": str(depth_correction) if depth_correction else "none",
            "static_transform_publisher_ros1": lines["ros1"],
            "static_transform_publisher_ros2": lines["ros2"],
            "urdf": lines["urdf"],
        }
        _write_text(
            output,
            extrinsics_yaml(Extrinsics(start.parent_frame, start.child_frame, result.laser_to_camera, extra)),
        )
        out: dict[str, Any] = {
            "output": str(output),
            "initial": extra["initial"]["source"],
            **summary,
            "snippets": lines,
        }
        if report is not None:
            from tofnav_cli.report.calibration_report import extrinsic_report

            out["report"] = str(extrinsic_report(report, result, _header(recording)))
        if json_out:
            print_json(out)
            return
        if initial is None:
            echo("initial transform: thesis defaults (config frames.tf_chain)")
        t, rpy = summary["translation"], summary["rotation_rpy"]
        unc = summary["uncertainty"]
        echo(
            f"{start.parent_frame} -> {start.child_frame}: xyz {t[0]:.4f} {t[1]:.4f} {t[2]:.4f} m, "
            f"rpy {rpy[0]:.5f} {rpy[1]:.5f} {rpy[2]:.5f} rad"
        )
        echo(
            f"RMS {1000 * summary['rms_m']:.1f} mm over {summary['poses_used']} poses "
            f"({summary['poses_rejected']} rejected); std xyz "
            f"{' '.join(f'{1000 * v:.1f}' for v in unc['translation_std_m'])} mm, rpy "
            f"{' '.join(f'{v:.3f}' for v in unc['rotation_std_deg'])} deg"
        )
        echo_lines(lines["urdf"])
        echo(lines["ros2"])
        echo(str(output))

    @group.command("defaults")
    @guarded
    def defaults(
        output: Annotated[
            Path, typer.Option("-o", "--output", help="Directory for the thesis default files.")
        ] = Path("calib"),
        config_file: ConfigOption = None,
        force: ForceFlag = False,
    ) -> None:
        """Write the thesis intrinsics and Teo's laser -> camera transform (from the configuration) as files."""
        from tofnav_cli.io.calibration_files import default_files, write_default_files
        from tofnav_cli.io.output_guard import check_outputs
        from tofnav_cli.io.output_guard import output as planned

        config = load_config_option(config_file)
        names = list(default_files(config))
        check_outputs([planned(output, "-o", "into"), *(planned(output / n, "-o") for n in names)], [], force)

        for path in write_default_files(output, config):
            echo(str(path))

    @group.command("synth")
    @guarded
    def synth(
        *,
        kind: Annotated[str, typer.Argument(help="board | board-laser | wall | wall-laser")],
        output: Annotated[
            Path,
            typer.Option(
                "-o", "--output", help="Output folder (board, wall) or recording (board-laser, wall-laser)."
            ),
        ],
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
        frames: Annotated[
            int, typer.Option("--frames", help="wall, wall-laser: frames per distance and albedo.")
        ] = 2,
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
        from tofnav_cli.errors import InputError
        from tofnav_cli.io.output_guard import check_outputs, recording_outputs
        from tofnav_cli.io.truth_layout import truth_dir_for
        from tofnav_cli.synth import calibration_captures as cc

        config = load_config_option(config_file)
        if kind in ("board", "wall"):
            folder = kind == "wall" or output.suffix not in (".mcap", ".bag")
            planned = recording_outputs(output, "camcube" if folder else None, truth=True)
        elif kind in ("board-laser", "wall-laser"):
            planned = recording_outputs(output, fmt if fmt in ("mcap", "ros2", "ros1") else None, truth=True)
        else:
            planned = []
        check_outputs(planned, [], force)
        if kind == "board":
            path = cc.write_board_images(output, config, seed, poses or 40, camera_seed=camera_seed)
        elif kind == "board-laser":
            if fmt is not None and fmt not in ("mcap", "ros2", "ros1"):
                raise InputError(f"--format {fmt}: expected mcap, ros2 or ros1")
            if laser_noise is not None and not 0.0 <= laser_noise <= 0.5:
                raise InputError(f"--laser-noise {laser_noise}: expected 0 .. 0.5 m")
            path = cc.write_board_laser_recording(
                output, config, seed, poses or 30, fmt, camera_seed, laser_noise, design=pose_design
            )
        elif kind in ("wall", "wall-laser"):
            if not 0.01 <= step <= 3.25 or frames < 1:
                raise InputError(f"--step {step} --frames {frames}: expected 0.01 .. 3.25 m and 1 or more")
            if kind == "wall":
                path = cc.write_wall_capture(
                    output, config, seed, frames_per_distance=frames, step_m=step, noise_free=noise_free,
                    camera_seed=camera_seed,
                )
            else:
                if fmt is not None and fmt not in ("mcap", "ros2", "ros1"):
                    raise InputError(f"--format {fmt}: expected mcap, ros2 or ros1")
                path = cc.write_wall_laser_recording(
                    output, config, seed, frames_per_distance=frames, step_m=step, noise_free=noise_free,
                    camera_seed=camera_seed, fmt=fmt,
                )
        else:
            raise InputError(f"calibration capture {kind!r}: expected one of {', '.join(cc.KINDS)}")
        echo(str(path))
        echo(str(truth_dir_for(path)))

    app.add_typer(group, name="calibrate")

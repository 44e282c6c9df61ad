"""``tofnav datasets list|synth``: synthetic ToF recordings with ground truth."""

from __future__ import annotations

from enum import StrEnum
from pathlib import Path
from typing import Annotated

import typer

from tofnav_cli.cli.common import (
    echo,
    group,
    guarded,
    load_config_option,
    output_option,
    print_json,
    progress,
    recording_output,
)
from tofnav_cli.cli.flag_groups import Shared, with_shared

SceneArg = Annotated[
    str,
    typer.Argument(
        metavar="SCENE",
        help="A scene name from `tofnav datasets list`, a scene file (.toml), or `random` (a layout from --seed).",
    ),
]
OutputOpt = Annotated[str, output_option("Recording path: .bag ROS 1, trailing / rosbag2, .mcap MCAP.", "PATH")]


class DatasetFormat(StrEnum):
    ros1 = "ros1"
    ros2 = "ros2"
    mcap = "mcap"
    camcube = "camcube"


class Mounting(StrEnum):
    thesis = "thesis"
    high = "high"
    low = "low"


class FrameKind(StrEnum):
    depth = "depth"
    cloud = "cloud"


FormatOpt = Annotated[DatasetFormat | None, typer.Option("--format", help="The format (default: from the name).")]
FramesOpt = Annotated[int | None, typer.Option("--frames", metavar="N", help="Frame count (default: the scene's).")]
RateOpt = Annotated[float | None, typer.Option("--rate", metavar="HZ", help="Frame rate in Hz (default: the scene's).")]
SeedOpt = Annotated[
    int, typer.Option("--seed", metavar="N", min=0, help="Seed of every random draw (same seed, same bytes).")
]
RawOpt = Annotated[bool, typer.Option("--raw-phase", help="Write the four phase samples m0..m3 (camcube).")]
ArtifactOpt = Annotated[
    list[str] | None,
    typer.Option(
        "--artifact",
        metavar="KEY=VALUE",
        help="KEY=VALUE over the scene's [artifacts], repeatable (e.g. wiggle_amplitude_m=0.02; docs/quality.md).",
    ),
]
MountingOpt = Annotated[Mounting | None, typer.Option("--mounting", help="Camera mounting (default: the scene's).")]
SpeedOpt = Annotated[
    float | None, typer.Option("--speed", metavar="M/S", help="Robot speed in m/s (default: the scene's).")
]
KindOpt = Annotated[
    FrameKind,
    typer.Option("--kind", help="ROS formats: depth (depth + amplitude images) or cloud (organized cloud)."),
]


def register(app: typer.Typer) -> None:
    datasets = group("Synthetic ToF recordings with ground truth.")

    @datasets.command("list")
    @guarded
    @with_shared("json", "config")
    def list_cmd(*, shared: Shared) -> None:
        """The scenes in datasets/ (or $TOFNAV_DATASETS)."""
        from tofnav_cli.synth.scenes import datasets_dir, list_scenes, load_scene

        resolved = load_config_option(shared.config)
        scenes = [load_scene(path, resolved).summary() for path in list_scenes()]
        if shared.json_out:
            print_json({"datasets_dir": str(datasets_dir()), "scenes": scenes})
            return
        for scene in scenes:
            objects = ", ".join(f"{n} {k}" for k, n in sorted(scene["objects"].items())) or "ground only"
            motion = f"driven {scene['path_length_m']:.1f} m" if scene["driven"] else "static"
            echo(f"{scene['name']:<12} {motion:<16} {objects}  -- {scene['description']}")

    @datasets.command("synth")
    @guarded
    @with_shared("config", "json", "force")
    def synth(
        scene: SceneArg,
        *,
        shared: Shared,
        output: OutputOpt,
        fmt_choice: FormatOpt = None,
        frames: FramesOpt = None,
        rate: RateOpt = None,
        seed: SeedOpt = 0,
        raw_phase: RawOpt = False,
        artifact: ArtifactOpt = None,
        mounting: MountingOpt = None,
        speed: SpeedOpt = None,
        kind: KindOpt = FrameKind.depth,
    ) -> None:
        """Render a scene into a recording and write its ground truth beside it (OUT.truth/)."""
        from tofnav_cli.io.output_guard import check_outputs, recording_outputs
        from tofnav_cli.synth.artifacts import parse_assignments
        from tofnav_cli.synth.generate import synthesize

        config = shared.config
        resolved = load_config_option(config)
        scene_file = [Path(scene)] if Path(scene).suffix == ".toml" else []
        inputs = scene_file + ([config] if config is not None else [])
        fmt = None if fmt_choice is None else fmt_choice.value
        output = recording_output(output, fmt=fmt)
        check_outputs(recording_outputs(output, fmt, truth=True), inputs, shared.force)
        result = synthesize(
            scene,
            output,
            fmt=fmt,
            frames=frames,
            rate_hz=rate,
            seed=seed,
            raw_phase=raw_phase,
            config=resolved,
            progress=lambda items, total: progress(items, "synthesizing", total),
            artifacts=parse_assignments(artifact or []),
            mounting=None if mounting is None else mounting.value,
            speed_mps=speed,
            kind=kind.value,
        )
        if shared.json_out:
            print_json(result.to_json())
        else:
            echo(f"{result.path}  ({result.format}, {result.frames} frames of {result.scene})")
            echo(f"{result.truth_dir}  (ground truth)")

    app.add_typer(datasets, name="datasets")

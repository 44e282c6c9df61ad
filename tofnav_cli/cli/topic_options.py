"""The topic flags every command that reads a ROS recording shares.

Use the annotated types as parameters of a command, named ``<role>_topic``, and build the selection
from the command's parameters with :func:`selection_of`::

    def command(..., cloud_topic: CloudTopic = None, depth_topic: DepthTopic = None, ...) -> None:
        topics = selection_of(locals())
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

if TYPE_CHECKING:
    from tofnav_cli.io.reader import TopicSelection

_PANEL = "Topics (found by message type when not given)"

CloudTopic = Annotated[
    str | None,
    typer.Option("--cloud-topic", help="PointCloud2 topic of the ToF frames.", rich_help_panel=_PANEL),
]
DepthTopic = Annotated[
    str | None,
    typer.Option("--depth-topic", help="Depth Image topic (32FC1 m or 16UC1 mm).", rich_help_panel=_PANEL),
]
AmplitudeTopic = Annotated[
    str | None, typer.Option("--amplitude-topic", help="Amplitude Image topic.", rich_help_panel=_PANEL)
]
IntensityTopic = Annotated[
    str | None, typer.Option("--intensity-topic", help="Intensity Image topic.", rich_help_panel=_PANEL)
]
CameraInfoTopic = Annotated[
    str | None, typer.Option("--camera-info-topic", help="CameraInfo topic.", rich_help_panel=_PANEL)
]
LaserTopic = Annotated[str | None, typer.Option("--laser-topic", help="LaserScan topic.", rich_help_panel=_PANEL)]
OdomTopic = Annotated[str | None, typer.Option("--odom-topic", help="Odometry topic.", rich_help_panel=_PANEL)]


def selection(
    *,
    cloud: str | None = None,
    depth: str | None = None,
    amplitude: str | None = None,
    intensity: str | None = None,
    camera_info: str | None = None,
    laser: str | None = None,
    odom: str | None = None,
) -> TopicSelection:
    """The flags as the reader's TopicSelection."""
    from tofnav_cli.io.reader import TopicSelection

    return TopicSelection(cloud, depth, amplitude, intensity, camera_info, laser, odom)


ROLES = ("cloud", "depth", "amplitude", "intensity", "camera_info", "laser", "odom")


def selection_of(parameters: Mapping[str, Any]) -> TopicSelection:
    """The selection from a command's ``<role>_topic`` parameters (roles it does not declare: None)."""
    return selection(**{role: parameters.get(f"{role}_topic") for role in ROLES})


InputPath = Annotated[
    Path,
    typer.Argument(help="A CamCube capture, a ROS 1 .bag, a rosbag2 directory, a .db3 or an .mcap file."),
]
JsonFlag = Annotated[bool, typer.Option("--json", help="One JSON summary on stdout.")]
ForceFlag = Annotated[
    bool, typer.Option("--force", help="Replace outputs tofnav did not write (files) or directories it wrote.")
]


def _set_strict(ctx: typer.Context, value: bool) -> bool:
    """The reading policy for the command's run, reset when the command ends."""
    from tofnav_cli.io.damage import strict_reading

    ctx.with_resource(strict_reading(value))
    return value


StrictFlag = Annotated[
    bool,
    typer.Option(
        "--strict",
        callback=_set_strict,
        help="Refuse a cut or damaged recording (exit 2) instead of reading its complete messages.",
    ),
]

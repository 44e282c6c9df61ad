"""The flags that commands share: topics, the input path, ``--json``, ``--force``, ``--strict``.

A command that reads a ROS recording takes its topic flags through :func:`with_topics`, which adds the
``--<role>-topic`` options to its signature and hands the command one ``topics`` selection::

    @with_topics(*ROLES)
    def command(path: InputPath, *, topics: TopicSelection, json_out: JsonFlag = False) -> None: ...
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, TypeVar

import typer

if TYPE_CHECKING:
    from tofnav_cli.io.reader import TopicSelection

F = TypeVar("F", bound=Callable[..., Any])

_PANEL = "Topics (found by message type when not given)"


def _topic(role: str, help_text: str) -> Any:
    flag = f"--{role.replace('_', '-')}-topic"
    return Annotated[str | None, typer.Option(flag, metavar="TOPIC", help=help_text, rich_help_panel=_PANEL)]


TOPIC_FLAGS: dict[str, Any] = {
    "cloud": _topic("cloud", "PointCloud2 topic of the ToF frames."),
    "depth": _topic("depth", "Depth Image topic (32FC1 m or 16UC1 mm)."),
    "amplitude": _topic("amplitude", "Amplitude Image topic."),
    "intensity": _topic("intensity", "Intensity Image topic."),
    "camera_info": _topic("camera_info", "CameraInfo topic."),
    "laser": _topic("laser", "LaserScan topic."),
    "odom": _topic("odom", "Odometry topic."),
}
ROLES = tuple(TOPIC_FLAGS)
CALIBRATION_ROLES = ("depth", "amplitude", "camera_info", "laser")
AmplitudeTopic = TOPIC_FLAGS["amplitude"]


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


def with_topics(*roles: str) -> Callable[[F], F]:
    """Give a command the ``--<role>-topic`` flags of ``roles``; it receives them as ``topics``."""
    from tofnav_cli.cli.flag_groups import with_options

    options = {f"{role}_topic": (TOPIC_FLAGS[role], None) for role in roles}
    return with_options(
        "topics", options, lambda **flags: selection(**{k[: -len("_topic")]: v for k, v in flags.items()})
    )


InputPath = Annotated[
    Path,
    typer.Argument(
        metavar="PATH", help="A CamCube capture, a ROS 1 .bag, a rosbag2 directory, a .db3 or an .mcap file."
    ),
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

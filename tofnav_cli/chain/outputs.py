"""The chain's results as ROS messages on the /tofnav topics and as per-frame CSV rows.

``/tofnav/filtered``  PointCloud2 in the camera frame, organized like the input: x y z (float32, NaN where
                      removed) and label (uint8: 0 none, 1 ground, 2 obstacle, 3 hole, 4 overhead)
``/tofnav/obstacles`` PointCloud2 in base_footprint, x y z of the obstacle voxels
``/tofnav/traversable`` PointCloud2 in base_footprint, x y z of the ground voxels
``/tofnav/holes``     MarkerArray in the odometry frame: a DELETEALL marker, then one cube per hole cell
                      detected in this frame
``/tofnav/costmap``   OccupancyGrid in the odometry frame (costmap_2d values through ``to_occupancy``)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal, Protocol

import numpy as np
import numpy.typing as npt

from tofnav_cli.chain.holes import ZONE_NAMES
from tofnav_cli.chain.pipeline import FrameResult
from tofnav_cli.errors import InputError
from tofnav_cli.io.messages import CloudFields
from tofnav_cli.io.reader import StreamKind
from tofnav_cli.io.writer import DEFAULT_COMPRESSION, Compression
from tofnav_cli.mapping.costmap import CostmapGrid
from tofnav_cli.mapping.inflation import to_occupancy

FILTERED_TOPIC = "/tofnav/filtered"
OBSTACLES_TOPIC = "/tofnav/obstacles"
TRAVERSABLE_TOPIC = "/tofnav/traversable"
HOLES_TOPIC = "/tofnav/holes"
COSTMAP_TOPIC = "/tofnav/costmap"
HOLE_MARKER_HEIGHT_M = 0.05
HOLE_RGBA = (0.9, 0.1, 0.6, 0.8)
MARKER_ADD, MARKER_DELETEALL = 0, 3
Inputs = Literal["copy", "none"]
INPUT_CHOICES: tuple[Inputs, ...] = ("copy", "none")


@dataclass(frozen=True)
class RunFiles:
    """How the run's MCAP is written: its chunk compression and whether the inputs are copied into it.

    ``copy``: the messages the frames were made of, as recorded (clouds or images; a capture's frames as
    /tof/points), and the camera model on /tof/camera_info. ``none``: they are left out and a viewer
    opens the input beside the run. Laser, odometry and /tf are copied either way: they are small, and
    ``tofnav plan --replan`` reads the robot's poses from the run.
    """

    compression: Compression = DEFAULT_COMPRESSION
    inputs: Inputs = "none"

    def __post_init__(self) -> None:
        if self.inputs not in INPUT_CHOICES:
            raise InputError(f"--inputs {self.inputs}: expected {' or '.join(INPUT_CHOICES)}")

    def stream_kinds(self) -> tuple[StreamKind, ...]:
        """What the run reads from the recording in its one pass."""
        side: tuple[StreamKind, ...] = ("frame", "scan", "odom", "tf")
        return (*side, "input") if self.inputs == "copy" else side

    def copy_frames(self, capture: bool) -> bool:
        """Whether the frames themselves go to /tof/points (a capture has no messages to copy)."""
        return self.inputs == "copy" and capture


class MessageWriter(Protocol):
    """What the output functions need of a RecordingWriter."""

    msgs: Any

    def write(self, topic: str, msgtype: str, msg: Any, stamp_ns: int) -> None: ...


def _cloud(writer: MessageWriter, stamp_ns: int, frame_id: str, xyz: npt.NDArray[np.float64]) -> Any:
    xyz = np.asarray(xyz, np.float64).reshape(-1, 3)
    fields = {"x": xyz[:, 0], "y": xyz[:, 1], "z": xyz[:, 2]}
    return writer.msgs.pointcloud2(stamp_ns, frame_id, fields, 1, xyz.shape[0], dense=True)


def write_filtered(writer: MessageWriter, result: FrameResult, log_ns: int) -> None:
    """The filtered frame with its per-pixel label, organized as the input (height 1 when unorganized).

    Only what a viewer draws and ``tofnav evaluate`` scores: the amplitude and intensity stay in the input.
    """
    pts = result.filtered
    shape = pts.shape[:-1]
    height, width = (shape[0], shape[1]) if len(shape) == 2 else (1, int(np.prod(shape)))
    labels = result.labels if result.labels.shape == shape else np.zeros(shape, np.uint8)
    fields: CloudFields = {("x", "y", "z"): pts, "label": labels.astype(np.uint8)}
    msg = writer.msgs.pointcloud2(result.stamp_ns, result.frame_id, fields, height, width, dense=False)
    writer.write(FILTERED_TOPIC, "sensor_msgs/msg/PointCloud2", msg, log_ns)


def write_clouds(writer: MessageWriter, result: FrameResult, base_frame: str, log_ns: int) -> None:
    """Obstacle and traversable voxels in the robot frame."""
    for topic, cloud in ((OBSTACLES_TOPIC, result.obstacles), (TRAVERSABLE_TOPIC, result.traversable)):
        writer.write(topic, "sensor_msgs/msg/PointCloud2", _cloud(writer, result.stamp_ns, base_frame, cloud), log_ns)


def hole_cells_odom(result: FrameResult) -> npt.NDArray[np.float64]:
    """Centres of this frame's hole cells in the odometry frame (K x 2)."""
    xy = result.holes.cells_xy
    if xy.shape[0] == 0:
        return np.zeros((0, 2))
    m = result.odom_from_base
    out: npt.NDArray[np.float64] = xy @ m[:2, :2].T + m[:2, 3]
    return out


def write_holes(writer: MessageWriter, result: FrameResult, odom_frame: str, log_ns: int) -> None:
    """DELETEALL, then one cube per hole cell of this frame (odometry frame)."""
    msgs = writer.msgs
    cell = float(result.holes.cell_m)
    markers = [
        msgs.cube_marker(result.stamp_ns, odom_frame, "holes", 0, [0, 0, 0], [0, 0, 0], HOLE_RGBA, MARKER_DELETEALL)
    ]
    for i, (x, y) in enumerate(hole_cells_odom(result), start=1):
        markers.append(
            msgs.cube_marker(
                result.stamp_ns,
                odom_frame,
                "holes",
                i,
                [float(x), float(y), HOLE_MARKER_HEIGHT_M / 2],
                [cell, cell, HOLE_MARKER_HEIGHT_M],
                HOLE_RGBA,
                MARKER_ADD,
            )
        )
    writer.write(HOLES_TOPIC, "visualization_msgs/msg/MarkerArray", msgs.marker_array(markers), log_ns)


def write_costmap(writer: MessageWriter, grid: CostmapGrid, stamp_ns: int, odom_frame: str, log_ns: int) -> None:
    """The inflated costmap as an OccupancyGrid (254 -> 100, 253 -> 99, 255 -> -1)."""
    msg = writer.msgs.occupancy_grid(stamp_ns, odom_frame, to_occupancy(grid.costs), grid.resolution, grid.origin_xy)
    writer.write(COSTMAP_TOPIC, "nav_msgs/msg/OccupancyGrid", msg, log_ns)


def csv_columns(stage_names: list[str]) -> list[str]:
    """Per-frame CSV header: stamp, points after each stage, detections, milliseconds per stage."""
    return [
        "frame",
        "stamp_ns",
        "points_input",
        *(f"points_{name}" for name in stage_names),
        "obstacle_points",
        "traversable_points",
        *(f"hole_{zone}" for zone in ZONE_NAMES),
        "hole_cells",
        "lethal_cells",
        *(f"ms_{name}" for name in stage_names),
        "ms_total",
        "skipped",
    ]


def csv_row(result: FrameResult, stage_names: list[str]) -> list[Any]:
    """One frame's row in the order of :func:`csv_columns`."""
    c, ms = result.counts, result.ms
    return [
        result.index,
        result.stamp_ns,
        c.get("input", 0),
        *(c.get(name, 0) for name in stage_names),
        c.get("obstacle_points", 0),
        c.get("traversable_points", 0),
        *(c.get(f"hole_{zone}", 0) for zone in ZONE_NAMES),
        c.get("hole_cells", 0),
        int(result.costmap.lethal.sum()),
        *(f"{ms.get(name, 0.0):.3f}" for name in stage_names),
        f"{sum(ms.values()):.3f}",
        " ".join(result.skipped),
    ]

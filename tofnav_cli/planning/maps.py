"""Where a plan's costmap comes from: a map_server map, a costmap image or a processed run.

Every grid is inflated from the robot footprint with the costmap_2d rule of
:mod:`tofnav_cli.mapping.inflation`. Inflation takes the larger of a cell's cost and the cost its
distance to the nearest lethal cell gives, so a costmap already inflated with the same parameters
comes out unchanged and a bare obstacle map gets its inscribed and decaying costs.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from tofnav_cli.config import Config
from tofnav_cli.errors import InputError
from tofnav_cli.mapping.inflation import footprint_radii, from_occupancy, inflate
from tofnav_cli.planning.grid import PlanningGrid

COSTMAP_TOPIC = "/tofnav/costmap"
OCCUPANCY_TYPES = ("nav_msgs/msg/OccupancyGrid", "nav_msgs/OccupancyGrid")


def inflate_grid(grid: PlanningGrid, config: Config) -> PlanningGrid:
    """The grid inflated from ``config.robot.footprint`` and the costmap inflation parameters."""
    inscribed, _ = footprint_radii(config.robot.footprint)
    costs = inflate(
        grid.costs,
        grid.resolution,
        inscribed,
        config.costmap.inflation_radius_m,
        config.costmap.cost_scaling_factor,
    )
    return PlanningGrid(costs, grid.resolution, grid.origin, grid.frame_id, grid.stamp_ns, grid.source)


def grid_from_occupancy_message(msg: object, stamp_ns: int, source: str) -> PlanningGrid:
    """A nav_msgs/OccupancyGrid message (rosbags object) as costmap_2d values."""
    info = msg.info  # type: ignore[attr-defined]
    data = np.asarray(msg.data, dtype=np.int8).reshape(int(info.height), int(info.width))  # type: ignore[attr-defined]
    q = info.origin.orientation
    if abs(q.z) > 1e-6 or abs(q.x) > 1e-6 or abs(q.y) > 1e-6:
        raise InputError(f"{source}: costmap origin is rotated (expected an axis-aligned OccupancyGrid)")
    header = msg.header  # type: ignore[attr-defined]
    return PlanningGrid(
        costs=from_occupancy(data),
        resolution=float(info.resolution),
        origin=(float(info.origin.position.x), float(info.origin.position.y)),
        frame_id=str(header.frame_id),
        stamp_ns=stamp_ns,
        source=source,
    )


def read_costmaps(path: Path, topic: str = COSTMAP_TOPIC) -> list[PlanningGrid]:
    """Every costmap message of a recording, in time order (not inflated further)."""
    from rosbags.highlevel import AnyReader

    from tofnav_cli.io.messages import typestore

    if not path.exists():
        raise InputError(f"{path}: recording not found")
    grids: list[PlanningGrid] = []
    try:
        with AnyReader([path], default_typestore=typestore(2)) as reader:
            connections = [c for c in reader.connections if c.topic == topic and c.msgtype in OCCUPANCY_TYPES]
            if not connections:
                topics = ", ".join(sorted({c.topic for c in reader.connections})) or "none"
                raise InputError(f"{path}: no nav_msgs/OccupancyGrid on {topic} (topics: {topics})")
            for connection, stamp, raw in reader.messages(connections=connections):
                msg = reader.deserialize(raw, connection.msgtype)
                grids.append(grid_from_occupancy_message(msg, int(stamp), str(path)))
    except InputError:
        raise
    except Exception as exc:
        raise InputError(f"{path}: not a readable recording ({exc})") from exc
    return grids


def read_robot_poses(path: Path, topic: str = "/odom") -> Callable[[int], tuple[float, float, float]] | None:
    """The run's odometry as a function stamp -> (x, y, yaw), the pose at or before the stamp; None without."""
    from rosbags.highlevel import AnyReader

    from tofnav_cli.core.transforms import yaw_from_quaternion
    from tofnav_cli.io.messages import typestore

    stamps: list[int] = []
    poses: list[tuple[float, float, float]] = []
    try:
        with AnyReader([path], default_typestore=typestore(2)) as reader:
            connections = [c for c in reader.connections if c.topic == topic and c.msgtype == "nav_msgs/msg/Odometry"]
            if not connections:
                return None
            for connection, _, raw in reader.messages(connections=connections):
                msg: Any = reader.deserialize(raw, connection.msgtype)
                p, q = msg.pose.pose.position, msg.pose.pose.orientation
                stamps.append(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
                poses.append((float(p.x), float(p.y), yaw_from_quaternion([q.x, q.y, q.z, q.w])))
    except Exception as exc:
        raise InputError(f"{path}: odometry on {topic} is not readable ({exc})") from exc
    if not poses:
        return None
    order = np.argsort(np.asarray(stamps), kind="stable")
    sorted_stamps = np.asarray(stamps)[order]
    sorted_poses: list[tuple[float, float, float]] = [poses[int(i)] for i in order]

    def pose_at(stamp_ns: int) -> tuple[float, float, float]:
        i = int(np.searchsorted(sorted_stamps, stamp_ns, side="right")) - 1
        return sorted_poses[max(i, 0)]

    return pose_at


def select_costmap(grids: list[PlanningGrid], at_ns: int | None, source: str) -> PlanningGrid:
    """The last costmap, or the last one stamped at or before ``at_ns``."""
    if at_ns is None:
        return grids[-1]
    before = [g for g in grids if g.stamp_ns <= at_ns]
    if not before:
        first = grids[0].stamp_ns
        raise InputError(f"{source}: no costmap at or before --at {at_ns} (the first is stamped {first})")
    return before[-1]


def parse_stamp(text: str) -> int:
    """``--at``: nanoseconds (an integer) or seconds with a decimal point."""
    value = text.strip()
    try:
        if "." in value or "e" in value.lower():
            return round(float(value) * 1e9)
        return int(value)
    except ValueError as exc:
        raise InputError(f"--at {text!r}: expected a stamp in nanoseconds or seconds (e.g. 1700000000.5)") from exc


def load_grid(
    config: Config,
    map_yaml: Path | None = None,
    costmap_image: Path | None = None,
    run: Path | None = None,
    at_ns: int | None = None,
) -> PlanningGrid:
    """Exactly one source, loaded and inflated."""
    from tofnav_cli.planning.map_files import load_costmap_image, load_map_yaml

    given = [p for p in (map_yaml, costmap_image, run) if p is not None]
    if len(given) != 1:
        raise InputError("expected exactly one of --map MAP.yaml, --costmap FILE.pgm, --from RUN.mcap")
    if map_yaml is not None:
        grid = load_map_yaml(map_yaml)
    elif costmap_image is not None:
        grid = load_costmap_image(costmap_image, config.costmap.resolution_m)
    else:
        assert run is not None
        grid = select_costmap(read_costmaps(run), at_ns, str(run))
    return inflate_grid(grid, config)

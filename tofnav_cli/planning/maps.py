"""Where a plan's costmap comes from: a map_server map, a costmap image or a processed run.

A processed run holds the rolling costmaps of its frames (the robot's local costmap as it drove).
``plan --from RUN`` plans on the run's global costmap, all of them fused in their frame, as Nav2's
global costmap holds what the robot has seen; ``--at SECONDS`` picks the rolling costmap of one time.

Every grid is inflated from the robot footprint with the costmap_2d rule of
:mod:`tofnav_cli.mapping.inflation`. Inflation takes the larger of a cell's cost and the cost its
distance to the nearest lethal cell gives, so a costmap already inflated with the same parameters
comes out unchanged and a bare obstacle map gets its inscribed and decaying costs.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from tofnav_cli.config import Config
from tofnav_cli.core.recording_time import TimeArg, since_start
from tofnav_cli.errors import InputError
from tofnav_cli.mapping.inflation import FREE, LETHAL, UNKNOWN, footprint_radii, from_occupancy, inflate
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


def select_costmap(grids: list[PlanningGrid], at: TimeArg, start_ns: int, source: str) -> PlanningGrid:
    """The last rolling costmap stamped at or before ``at`` (the robot's local costmap at that time)."""
    at_ns = at.stamp_ns(start_ns)
    before = [g for g in grids if g.stamp_ns <= at_ns]
    if not before:
        first = since_start(grids[0].stamp_ns, start_ns)
        raise InputError(
            f"{source}: no costmap at or before {at.describe(start_ns)} (the first is at {first}; "
            "times are seconds since the start of the recording, @SECONDS since the epoch)"
        )
    return before[-1]


def fuse_costmaps(grids: list[PlanningGrid], source: str) -> PlanningGrid:
    """The global costmap of a whole run: every rolling costmap placed in its frame, each cell as it was
    last seen (lethal or free; never seen: unknown).

    The windows' inflation is left out (a cell inflated by an obstacle that later cleared would keep
    its cost); inflating the fused grid gives every lethal cell its inflation again.
    """
    first = grids[0]
    resolution, frame = first.resolution, first.frame_id
    for grid in grids:
        if not math.isclose(grid.resolution, resolution, rel_tol=1e-9) or grid.frame_id != frame:
            raise InputError(
                f"{source}: costmaps differ in resolution or frame ({grid.resolution} m in {grid.frame_id!r}, "
                f"expected {resolution} m in {frame!r}); plan on one with --at SECONDS"
            )
    cells = [(round(g.origin[0] / resolution), round(g.origin[1] / resolution)) for g in grids]
    col0 = min(c for c, _ in cells)
    row0 = min(r for _, r in cells)
    cols = max(c + g.shape[1] for (c, _), g in zip(cells, grids, strict=True)) - col0
    rows = max(r + g.shape[0] for (_, r), g in zip(cells, grids, strict=True)) - row0
    fused = np.full((rows, cols), UNKNOWN, np.uint8)
    for (col, row), grid in zip(cells, grids, strict=True):
        window = fused[row - row0 : row - row0 + grid.shape[0], col - col0 : col - col0 + grid.shape[1]]
        seen = grid.costs != UNKNOWN
        window[seen] = np.where(grid.costs[seen] == LETHAL, LETHAL, FREE)
    # the origin of a grid at the fused corner, as written (col0 * resolution rounds a float32 cell size)
    x0 = next(g.origin[0] for (c, _), g in zip(cells, grids, strict=True) if c == col0)
    y0 = next(g.origin[1] for (_, r), g in zip(cells, grids, strict=True) if r == row0)
    return PlanningGrid(fused, resolution, (x0, y0), frame, grids[-1].stamp_ns, source)


def run_start_ns(path: Path) -> int:
    """The stamp of a recording's first message: where its times start."""
    from rosbags.highlevel import AnyReader

    from tofnav_cli.io.messages import typestore

    with AnyReader([path], default_typestore=typestore(2)) as reader:
        return int(reader.start_time)


def run_costmap(path: Path, at: TimeArg | None) -> PlanningGrid:
    """The costmap ``plan --from RUN`` plans on: the whole run's fused costmap, or with ``--at`` the
    rolling costmap of that time."""
    grids = read_costmaps(path)
    if at is None:
        return fuse_costmaps(grids, str(path))
    return select_costmap(grids, at, run_start_ns(path), str(path))


def load_grid(
    config: Config,
    map_yaml: Path | None = None,
    costmap_image: Path | None = None,
    run: Path | None = None,
    at: TimeArg | None = None,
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
        grid = run_costmap(run, at)
    return inflate_grid(grid, config)

"""Costmaps from processed runs: OccupancyGrid messages written as the chain writes them."""

import math
from pathlib import Path

import numpy as np
import pytest

from tests.planning.conftest import courtyard_costs
from tofnav_cli.app.plan import plan_blocked, replan_along
from tofnav_cli.config import Config
from tofnav_cli.core.recording_time import parse_time
from tofnav_cli.errors import InputError
from tofnav_cli.io.writer import RecordingWriter
from tofnav_cli.mapping.inflation import LETHAL, UNKNOWN, to_occupancy
from tofnav_cli.planning.grid import PlanningGrid
from tofnav_cli.planning.maps import fuse_costmaps, inflate_grid, load_grid, read_costmaps, select_costmap
from tofnav_cli.planning.outcome import PlanOptions

CONFIG = Config()
T0 = 1_700_000_000_000_000_000


def write_run(path: Path, costmaps: list[np.ndarray], origin: tuple[float, float] = (-1.0, -2.0)) -> Path:
    with RecordingWriter(path) as writer:
        for k, costs in enumerate(costmaps):
            stamp = T0 + k * 500_000_000
            msg = writer.msgs.occupancy_grid(stamp, "odom", to_occupancy(costs), 0.05, origin)
            writer.write("/tofnav/costmap", "nav_msgs/msg/OccupancyGrid", msg, stamp)
    return path


def test_reads_every_costmap_and_selects_by_stamp(tmp_path: Path) -> None:
    first = courtyard_costs()
    second = first.copy()
    second[20:40, 20:40] = LETHAL
    second[0:10, 100:110] = UNKNOWN
    run = write_run(tmp_path / "run.mcap", [first, second])
    grids = read_costmaps(run)
    assert [g.stamp_ns for g in grids] == [T0, T0 + 500_000_000]
    assert grids[0].frame_id == "odom" and grids[0].origin == (-1.0, -2.0)
    assert np.array_equal(grids[1].costs == LETHAL, second == LETHAL)
    assert np.array_equal(grids[1].costs == UNKNOWN, second == UNKNOWN)
    start = T0
    assert select_costmap(grids, parse_time("0.4999", "--at"), start, "run").stamp_ns == T0
    assert select_costmap(grids, parse_time("0.5", "--at"), start, "run").stamp_ns == T0 + 500_000_000
    assert select_costmap(grids, parse_time("@1700000000.5", "--at"), start, "run").stamp_ns == T0 + 500_000_000
    with pytest.raises(InputError, match=r"no costmap at or before --at -0.001 s \(the first is at 0.000 s"):
        select_costmap(grids, parse_time("@1699999999.999", "--at"), start, "run")
    grid = load_grid(CONFIG, run=run, at=parse_time("0", "--at"))
    assert (grid.costs == 253).any()  # inflated from the footprint


def test_fused_costmap_keeps_each_cell_as_last_seen(tmp_path: Path) -> None:
    first = np.zeros((40, 40), np.uint8)
    first[10, 10] = LETHAL  # at x 0.5, y 0.5; seen again, free, by the second window
    first[30, 5] = LETHAL  # at x 0.25, y 1.5; outside the second window
    first[20, 20] = 100  # an inflated cost: left out of the fused map
    second = np.full((40, 40), UNKNOWN, np.uint8)
    second[:, :30] = 0
    grids = [
        PlanningGrid(first, 0.05, (0.0, 0.0), "odom", T0),
        PlanningGrid(second, 0.05, (0.5 - 1e-9, 0.0), "odom", T0 + 1),
    ]
    fused = fuse_costmaps(grids, "run")
    assert fused.origin == (0.0, 0.0) and fused.shape == (40, 50) and fused.frame_id == "odom"
    assert fused.costs[10, 10] == 0  # the second window starts at x 0.5: col 10 is its col 0, free
    assert fused.costs[30, 5] == LETHAL and fused.costs[20, 20] == 0
    assert fused.costs[0, 45] == UNKNOWN  # the second window's unknown columns
    grids[1] = PlanningGrid(second, 0.05, (1.0, 0.0), "odom", T0 + 1)
    assert fuse_costmaps(grids, "run").costs[10, 10] == LETHAL  # not seen again: kept
    grids[1] = PlanningGrid(second, 0.1, (0.0, 0.0), "odom", T0 + 1)
    with pytest.raises(InputError, match="costmaps differ in resolution or frame"):
        fuse_costmaps(grids, "run")


def test_parse_time() -> None:
    assert parse_time("5", "--at").stamp_ns(T0) == T0 + 5_000_000_000
    assert parse_time("1.5", "--start").stamp_ns(T0) == T0 + 1_500_000_000
    assert parse_time("@1700000000.5", "--at").stamp_ns(T0) == 1_700_000_000_500_000_000
    assert parse_time("@1700000002", "--at").describe(T0) == "--at 2.000 s"
    for bad in ("soon", "-1", "nan", "@", "inf"):
        with pytest.raises(InputError, match=f"--at '{bad}': expected seconds since the start"):
            parse_time(bad, "--at")


def test_run_without_costmaps(tmp_path: Path) -> None:
    path = tmp_path / "other.mcap"
    with RecordingWriter(path) as writer:
        writer.write("/tofnav/cmd_vel", "geometry_msgs/msg/TwistStamped", writer.msgs.twist_stamped(T0, "b", 0, 0), T0)
    with pytest.raises(InputError, match=r"no nav_msgs/OccupancyGrid on /tofnav/costmap \(topics: /tofnav/cmd_vel\)"):
        read_costmaps(path)
    with pytest.raises(InputError, match="recording not found"):
        read_costmaps(tmp_path / "none.mcap")
    broken = tmp_path / "broken.mcap"
    broken.write_bytes(b"not an mcap file")
    with pytest.raises(InputError, match="not a readable recording"):
        read_costmaps(broken)


def test_replans_when_an_obstacle_appears_across_the_plan(tmp_path: Path) -> None:
    open_costs = np.zeros((80, 200), np.uint8)
    blocked = open_costs.copy()
    blocked[25:55, 95:105] = LETHAL  # appears across the straight plan
    run = write_run(tmp_path / "run.mcap", [open_costs, open_costs, blocked, blocked], origin=(0.0, 0.0))
    start, goal = (1.0, 2.0, 0.0), (9.0, 2.0, 0.0)
    result = replan_along(read_costmaps(run), start, goal, CONFIG, PlanOptions(local="none"))
    assert [stamp for stamp, _ in result.plans] == [T0, T0 + 1_000_000_000]
    assert [e.reason for e in result.events] == ["first costmap", "plan blocked"]
    first, second = (plan for _, plan in result.plans)
    assert plan_blocked(first, result.grids[2], False)
    assert not plan_blocked(second, result.grids[3], False)
    assert second.length_m > first.length_m
    assert max(second.heading_errors(start, goal)) <= math.radians(5)


def test_inflation_keeps_an_inflated_costmap() -> None:
    grid = inflate_grid(PlanningGrid(courtyard_costs(), 0.05, (0.0, 0.0)), CONFIG)
    assert np.array_equal(inflate_grid(grid, CONFIG).costs, grid.costs)


def test_replanning_starts_from_the_robot_pose_of_each_costmap(tmp_path: Path) -> None:
    open_costs = np.zeros((80, 200), np.uint8)
    blocked = open_costs.copy()
    blocked[25:55, 95:105] = LETHAL
    run = write_run(tmp_path / "run.mcap", [open_costs, blocked, blocked, blocked], origin=(0.0, 0.0))
    grids = read_costmaps(run)
    poses = {g.stamp_ns: (1.0 + 0.5 * i, 2.0, 0.0) for i, g in enumerate(grids)}
    result = replan_along(
        grids, (1.0, 2.0, 0.0), (9.0, 2.0, 0.0), CONFIG, PlanOptions(local="dwa"), robot_pose=poses.__getitem__
    )
    assert result.final is not None
    assert result.final.start == poses[grids[-1].stamp_ns]
    first_pose = result.plans[-1][1].poses[0]
    assert math.hypot(first_pose[0] - 2.5, first_pose[1] - 2.0) < 0.1
    assert result.events[-1].reason == "robot pose at the last costmap"
    assert result.final.local is not None and result.final.local.reached

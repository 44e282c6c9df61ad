import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from typer.testing import CliRunner

from tests.planning.conftest import courtyard_costs, write_map_server
from tests.planning.test_maps import T0, write_run
from tofnav_cli.cli.app import app
from tofnav_cli.io.writer import RecordingWriter
from tofnav_cli.mapping.inflation import LETHAL, to_occupancy
from tofnav_cli.planning.grid import PlanningGrid
from tofnav_cli.planning.map_files import write_costmap_pgm

runner = CliRunner()
START, GOAL = "0.0,0.0,1.5708", "5.0,-0.5,0.0"


@pytest.fixture
def map_yaml(tmp_path: Path) -> Path:
    return write_map_server(tmp_path, courtyard_costs())


def test_plan_on_a_map_server_map(tmp_path: Path, map_yaml: Path) -> None:
    out = tmp_path / "plan.mcap"
    result = runner.invoke(
        app,
        [
            "plan",
            "--map",
            str(map_yaml),
            "--start",
            START,
            "--goal",
            GOAL,
            "-o",
            str(out),
            "--json",
            "--report",
            str(tmp_path / "report"),
        ],
    )
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)
    assert summary["success"] is True
    assert summary["length_m"] > 5.0 and summary["cost"] > 0 and summary["planning_ms"] > 0
    assert summary["global"]["start_heading_error_deg"] <= 5 and summary["global"]["goal_heading_error_deg"] <= 5
    assert summary["metrics"]["collisions"] == 0 and summary["metrics"]["reached"] is True
    html = (tmp_path / "report" / "plan.html").read_text()
    assert "figure 25" in html and "data:image/png;base64" in html
    with AnyReader([out]) as reader:
        topics = {c.topic: c.msgtype for c in reader.connections}
        assert topics["/tofnav/plan"] == "nav_msgs/msg/Path"
        assert topics["/tofnav/cmd_vel"] == "geometry_msgs/msg/TwistStamped"
        assert topics["/tofnav/costmap"] == "nav_msgs/msg/OccupancyGrid"
        assert "/tf_static" in topics and "/tofnav/trajectory" in topics
        plan_conn = [c for c in reader.connections if c.topic == "/tofnav/plan"]
        ((_, _, raw),) = list(reader.messages(connections=plan_conn))
        path = reader.deserialize(raw, "nav_msgs/msg/Path")
        q = path.poses[0].pose.orientation
        assert 2 * math.atan2(q.z, q.w) == pytest.approx(1.5708, abs=math.radians(5))
        assert path.header.frame_id == "map"
    with out.open("rb") as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        assert sum(1 for _ in reader.iter_decoded_messages(topics=["/tofnav/cmd_vel"])) > 10
        assert "configuration" in next(iter(reader.iter_metadata())).metadata


def test_plan_on_a_costmap_image_with_lattice(tmp_path: Path) -> None:
    from tofnav_cli.config import Config
    from tofnav_cli.planning.maps import inflate_grid

    grid = inflate_grid(PlanningGrid(courtyard_costs(), 0.05, (-1.0, -2.0), "odom"), Config())
    image = write_costmap_pgm(grid, tmp_path / "costmap.pgm")
    out = tmp_path / "plan.mcap"
    result = runner.invoke(
        app,
        [
            "plan",
            "--costmap",
            str(image),
            "--start",
            START,
            "--goal",
            GOAL,
            "--planner",
            "lattice",
            "--local",
            "none",
            "-o",
            str(out),
            "--json",
            "--report",
            str(tmp_path / "r"),
        ],
    )
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)
    assert summary["global"]["planner"] == "lattice"
    assert summary["bspline_reference"]["planner"] == "dijkstra+bspline"
    assert "Lattice vs B-spline planner" in (tmp_path / "r" / "plan.html").read_text()


def test_replan_from_a_run(tmp_path: Path) -> None:
    open_costs = np.zeros((80, 200), np.uint8)
    blocked = open_costs.copy()
    blocked[25:55, 95:105] = LETHAL
    run = write_run(tmp_path / "run.mcap", [open_costs, blocked, blocked], origin=(0.0, 0.0))
    out = tmp_path / "plan.mcap"
    result = runner.invoke(
        app,
        [
            "plan",
            "--from",
            str(run),
            "--replan",
            "--start",
            "1,2,0",
            "--goal",
            "9,2,0",
            "--local",
            "rollout",
            "-o",
            str(out),
            "--json",
            "--report",
            str(tmp_path / "r"),
        ],
    )
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)
    assert [e["reason"] for e in summary["replans"]] == ["first costmap", "plan blocked"]
    with AnyReader([out]) as reader:
        plans = [c for c in reader.connections if c.topic == "/tofnav/plan"]
        assert sum(1 for _ in reader.messages(connections=plans)) == 2
        assert next(c for c in reader.connections if c.topic == "/tofnav/costmap").msgcount == 3
    # the first costmap (open) in both forms of a time, the second (blocked) by its time since the start
    for k, at in enumerate(("0.1", "@1700000000.1", "0.6")):
        args = ["plan", "--from", str(run), "--at", at, "--start", "1,2,0", "--goal", "9,2,0", "--local", "none"]
        result = runner.invoke(app, [*args, "-o", str(tmp_path / f"at{k}.mcap"), "--json"])
        assert result.exit_code == 0, result.output
        length = json.loads(result.stdout)["length_m"]
        assert (length == pytest.approx(8.0, abs=0.05)) == (at != "0.6"), (at, length)


def test_at_before_the_first_costmap_speaks_in_seconds_since_the_start(tmp_path: Path) -> None:
    run = write_run(tmp_path / "run.mcap", [np.zeros((80, 200), np.uint8)] * 2, origin=(0.0, 0.0))
    args = ["plan", "--from", str(run), "--start", "1,2,0", "--goal", "9,2,0", "-o", str(tmp_path / "p.mcap")]
    result = runner.invoke(app, [*args, "--at", "@1699999999"])
    assert result.exit_code == 2
    assert "no costmap at or before --at -1.000 s (the first is at 0.000 s" in result.stderr
    result = runner.invoke(app, [*args, "--at", "soon"])
    assert result.exit_code == 2 and "expected seconds since the start of the recording" in result.stderr
    assert not (tmp_path / "p.mcap").exists()


def test_readme_plan_example_runs_on_a_run_that_drove_away(tmp_path: Path) -> None:
    """The README's example: a run whose last rolling costmap no longer holds the start plans on the
    run's global costmap, the rolling costmaps fused."""
    windows = []
    for k, x0 in enumerate((-5.0, 0.0, 5.0, 10.6)):  # the 10 m window following the robot along x
        costs = np.zeros((200, 200), np.uint8)
        if k == 1:
            costs[95:115, 85:90] = LETHAL  # a box at x 4.25..4.5, y -0.25..0.75 seen once
        windows.append((costs, (x0, -5.0)))
    run = tmp_path / "run.mcap"
    with RecordingWriter(run) as writer:
        for k, (costs, origin) in enumerate(windows):
            stamp = T0 + k * 500_000_000
            msg = writer.msgs.occupancy_grid(stamp, "odom", to_occupancy(costs), 0.05, origin)
            writer.write("/tofnav/costmap", "nav_msgs/msg/OccupancyGrid", msg, stamp)
    readme = "tofnav plan --from run.mcap --allow-unknown --start 2,0,0 --goal 6,1,0 -o plan.mcap --json"
    args = readme.split()[1:]
    args[args.index("run.mcap")] = str(run)
    args[args.index("plan.mcap")] = str(tmp_path / "plan.mcap")
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)
    assert summary["success"] is True and summary["metrics"]["collisions"] == 0
    with AnyReader([tmp_path / "plan.mcap"]) as reader:
        connection = next(c for c in reader.connections if c.topic == "/tofnav/plan")
        _, _, raw = next(reader.messages(connections=[connection]))
        path = reader.deserialize(raw, connection.msgtype)
    xy = np.array([(p.pose.position.x, p.pose.position.y) for p in path.poses])
    assert xy[:, 0].min() < 2.1 and xy[:, 0].max() > 5.9
    box = (xy[:, 0] > 4.1) & (xy[:, 0] < 4.65) & (xy[:, 1] > -0.4) & (xy[:, 1] < 0.9)
    assert not box.any()  # the box seen by an early window only is in the global costmap


@pytest.mark.parametrize(
    ("args", "code", "message"),
    [
        (["--start", "1,2", "--goal", GOAL], 2, "--start '1,2': expected x,y,yaw"),
        (["--start", START, "--goal", "a,b,c"], 2, "--goal 'a,b,c': expected x,y,yaw"),
        (["--start", "30,0,0", "--goal", GOAL], 2, "start (30, 0) is off the map"),
        (["--start", START, "--goal", "3,2,0"], 2, "goal (3, 2) is in a lethal cell"),
        (["--start", "3,2,0", "--goal", GOAL], 2, "start (3, 2) is in a lethal cell"),
        (
            ["--start", START, "--goal", GOAL, "--planner", "rrt"],
            2,
            "'rrt' is not one of 'dijkstra', 'astar', 'lattice'",
        ),
        (["--start", START, "--goal", GOAL, "--local", "teb"], 2, "'teb' is not one of 'dwa', 'rollout', 'none'"),
        (["--start", START, "--goal", GOAL, "--replan"], 2, "--replan needs --from"),
        (["--start", START, "--goal", GOAL, "--tolerance", "-1"], 2, "--tolerance -1.0"),
    ],
)
def test_bad_input(tmp_path: Path, map_yaml: Path, args: list[str], code: int, message: str) -> None:
    out = tmp_path / "plan.mcap"
    result = runner.invoke(app, ["plan", "--map", str(map_yaml), *args, "-o", str(out)])
    assert result.exit_code == code, result.output
    assert message in result.output
    assert len(result.output.strip().splitlines()) == 1
    assert not out.exists() and not list(tmp_path.glob(".plan.mcap*"))


def test_goal_in_an_obstacle_with_tolerance(tmp_path: Path, map_yaml: Path) -> None:
    result = runner.invoke(
        app,
        [
            "plan",
            "--map",
            str(map_yaml),
            "--start",
            START,
            "--goal",
            "3,2,0",
            "--tolerance",
            "1.2",
            "--local",
            "none",
            "-o",
            str(tmp_path / "p.mcap"),
            "--json",
        ],
    )
    assert result.exit_code == 0, result.output


def test_no_path_is_exit_1(tmp_path: Path) -> None:
    costs = np.zeros((60, 60), np.uint8)
    costs[:, 28:32] = LETHAL
    yaml = write_map_server(tmp_path, costs, "split")
    out = tmp_path / "plan.mcap"
    result = runner.invoke(
        app, ["plan", "--map", str(yaml), "--start", "-0.8,-0.5,0", "--goal", "1.5,-0.5,0", "-o", str(out)]
    )
    assert result.exit_code == 1, result.output
    assert "no path to the goal" in result.output and "ended at" in result.output
    assert not out.exists()


def test_malformed_map_and_missing_source(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("image: [\n")
    result = runner.invoke(
        app, ["plan", "--map", str(bad), "--start", START, "--goal", GOAL, "-o", str(tmp_path / "p.mcap")]
    )
    assert result.exit_code == 2 and "bad.yaml: not valid YAML" in result.output
    none = runner.invoke(app, ["plan", "--start", START, "--goal", GOAL, "-o", str(tmp_path / "p.mcap")])
    assert none.exit_code == 2 and "expected exactly one of --map" in none.output


def test_planners_come_from_the_configuration_unless_a_flag_names_one(tmp_path: Path, map_yaml: Path) -> None:
    config = tmp_path / "c.toml"
    config.write_text('[global_planner]\nplanner = "astar"\n[local_planner]\nplanner = "rollout"\n')

    def planned(*flags: str) -> dict[str, Any]:
        out = tmp_path / "plan.mcap"
        args = ["plan", "--map", str(map_yaml), "--start", START, "--goal", GOAL, "-o", str(out)]
        result = runner.invoke(app, [*args, "--config", str(config), "--json", "--force", *flags])
        assert result.exit_code == 0, result.output
        summary: dict[str, Any] = json.loads(result.stdout)
        return summary

    configured = planned()
    assert configured["global"]["planner"].startswith("astar")
    assert "metrics" in configured
    flagged = planned("--planner", "dijkstra", "--local", "none")
    assert flagged["global"]["planner"].startswith("dijkstra")
    assert "metrics" not in flagged

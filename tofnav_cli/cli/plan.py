"""``tofnav plan``: a global plan on a costmap, followed by a local planner in simulation."""

from __future__ import annotations

from enum import StrEnum
from pathlib import Path
from typing import Annotated

import typer

from tofnav_cli.cli.common import echo, guarded, output_option, print_json, recording_output
from tofnav_cli.cli.flag_groups import Shared, with_shared

Start = Annotated[
    str, typer.Option("--start", metavar="X,Y,YAW", help="Start pose x,y,yaw (m, m, rad) in the costmap frame.")
]
Goal = Annotated[
    str, typer.Option("--goal", metavar="X,Y,YAW", help="Goal pose x,y,yaw (m, m, rad) in the costmap frame.")
]
Output = Annotated[str, output_option("PLAN.mcap to write (.bag: ROS 1).")]
MapYaml = Annotated[Path | None, typer.Option("--map", metavar="FILE", help="A ROS map_server map (YAML).")]
Costmap = Annotated[
    Path | None, typer.Option("--costmap", metavar="FILE", help="An image of costmap_2d values 0..255.")
]
Run = Annotated[
    Path | None,
    typer.Option(
        "--from",
        metavar="FILE",
        help="A processed run: its rolling costmaps (/tofnav/costmap) fused into one global costmap.",
    ),
]
At = Annotated[
    str | None,
    typer.Option(
        "--at",
        metavar="SECONDS",
        help="Plan on the rolling costmap of this time (seconds since the start of the recording, or @SECONDS "
        "since the epoch) instead of the run's global costmap.",
    ),
]
Replan = Annotated[
    bool,
    typer.Option("--replan", help="Plan again at every costmap that blocks the plan, from the run's odometry pose."),
]


class GlobalMethod(StrEnum):
    dijkstra = "dijkstra"
    astar = "astar"
    lattice = "lattice"


class LocalMethod(StrEnum):
    dwa = "dwa"
    rollout = "rollout"
    none = "none"


Planner = Annotated[
    GlobalMethod | None, typer.Option("--planner", help="The global planner (default: global_planner.planner).")
]
Local = Annotated[
    LocalMethod | None,
    typer.Option("--local", help="The local planner following the plan (default: local_planner.planner)."),
]
BsplineDt = Annotated[
    float | None, typer.Option("--bspline-dt", metavar="SECONDS", help="B-spline control-point time [s].")
]
NoBspline = Annotated[bool, typer.Option("--no-bspline", help="Plain navfn cost, without the B-spline.")]
AllowUnknown = Annotated[bool | None, typer.Option("--allow-unknown/--no-unknown", help="Plan through unknown.")]
Tolerance = Annotated[
    float | None, typer.Option("--tolerance", metavar="METRES", help="Goal tolerance [m] for a blocked goal.")
]


def register(app: typer.Typer) -> None:
    @app.command("plan")
    @guarded
    @with_shared("config", "report", "json", "force")
    def plan(
        *,
        shared: Shared,
        start: Start,
        goal: Goal,
        output_text: Output,
        map_yaml: MapYaml = None,
        costmap: Costmap = None,
        run: Run = None,
        at: At = None,
        replan: Replan = False,
        planner: Planner = None,
        local: Local = None,
        bspline_dt: BsplineDt = None,
        no_bspline: NoBspline = False,
        allow_unknown: AllowUnknown = None,
        tolerance: Tolerance = None,
    ) -> None:
        """Plan from a start to a goal pose and follow the plan with a local planner in simulation."""
        from tofnav_cli.app.plan import (
            parse_pose,
            plan_on_grid,
            replan_along,
            write_plan_recording,
        )
        from tofnav_cli.config import load_config
        from tofnav_cli.core.recording_time import parse_time
        from tofnav_cli.errors import InputError, WorkFailed
        from tofnav_cli.io.output_guard import check_outputs, report_outputs
        from tofnav_cli.io.output_guard import output as planned_output
        from tofnav_cli.io.writer import provenance
        from tofnav_cli.planning.maps import load_grid, read_costmaps, read_robot_poses, run_costmap
        from tofnav_cli.planning.outcome import PlanOptions

        config, report, json_out = shared.config, shared.report, shared.json_out
        start_pose = parse_pose(start, "start")
        goal_pose = parse_pose(goal, "goal")
        overrides: dict[str, object] = {}
        if bspline_dt is not None:
            if not bspline_dt > 0:
                raise InputError(f"--bspline-dt {bspline_dt}: expected a positive time in seconds")
            overrides["global_planner.bspline_dt_s"] = float(bspline_dt)
        if tolerance is not None and not tolerance >= 0:
            raise InputError(f"--tolerance {tolerance}: expected a distance >= 0 in metres")
        resolved = load_config(config, overrides)
        global_method, local_method = (None if m is None else m.value for m in (planner, local))
        options = PlanOptions(global_method, local_method, not no_bspline, allow_unknown, tolerance)
        options.check(resolved.global_planner, resolved.local_planner)
        if replan and run is None:
            raise InputError("--replan needs --from RUN.mcap (a processed run with costmaps over time)")
        at_time = parse_time(at, "--at") if at is not None else None
        sources = [p for p in (map_yaml, costmap, run) if p is not None]
        if len(sources) != 1:
            raise InputError("expected exactly one of --map MAP.yaml, --costmap FILE.pgm, --from RUN.mcap")
        if at_time is not None and run is None:
            raise InputError("--at needs --from RUN.mcap (it picks one costmap of a processed run)")
        output = Path(recording_output(output_text))
        planned = [planned_output(output, "-o"), *report_outputs(report, "plan.html")]
        check_outputs(planned, [*sources, *([config] if config else [])], shared.force)
        replanning = None
        if run is not None:
            if replan:
                replanning = replan_along(
                    read_costmaps(run), start_pose, goal_pose, resolved, options, robot_pose=read_robot_poses(run)
                )
                assert replanning.final is not None
                outcome, plans, used = replanning.final, replanning.plans, replanning.grids
            else:
                grid = run_costmap(run, at_time)
                outcome = plan_on_grid(grid, start_pose, goal_pose, resolved, options, inflated=False)
                plans, used = [(outcome.grid.stamp_ns, outcome.plan)], [outcome.grid]
        else:
            grid = load_grid(resolved, map_yaml, costmap)
            outcome = plan_on_grid(grid, start_pose, goal_pose, resolved, options)
            plans, used = [(outcome.grid.stamp_ns, outcome.plan)], [outcome.grid]
        metadata = provenance(resolved.to_dict(), sources[0])
        write_plan_recording(output, plans, used, outcome, resolved, metadata=metadata)
        summary = outcome.summary()
        summary.output = str(output)
        if replanning is not None:
            summary.replans = replanning.events
        if report is not None:
            from tofnav_cli.report.plan_report import write_plan_report

            summary.report = str(write_plan_report(report, outcome, metadata, replanning))
        if json_out:
            print_json(summary.to_json())
        else:
            echo(
                f"{output}: {summary.global_plan['planner']} plan {summary.length_m:.2f} m, "
                f"cost {summary.cost:.1f}, {summary.planning_ms:.1f} ms"
            )
            if run is not None and not replan:
                g = outcome.grid
                (x0, y0), (x1, y1) = (
                    g.origin,
                    (g.origin[0] + g.shape[1] * g.resolution, g.origin[1] + g.shape[0] * g.resolution),
                )
                fused = "the run's global costmap (its rolling costmaps fused)"
                which = fused if at is None else f"the last rolling costmap at or before --at {at}"
                echo(f"  on {which}: x {x0:.1f}..{x1:.1f}, y {y0:.1f}..{y1:.1f} m in frame {g.frame_id}")
            if outcome.local is not None:
                m = outcome.local.metrics
                echo(
                    f"local planner ({options.local_method(resolved.local_planner)}): {m['outcome']}, "
                    f"{m['length_m']:.2f} m in {m['simulated_s']:.1f} s"
                )
        if outcome.local is not None and not outcome.local.reached:
            raise WorkFailed(f"the local planner did not reach the goal: {outcome.local.outcome} (outputs written)")

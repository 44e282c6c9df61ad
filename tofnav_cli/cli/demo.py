"""``tofnav demo``: the whole job on the built-in synthetic courtyard."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from tofnav_cli.cli.common import echo, guarded, load_config_option, output_option, print_json
from tofnav_cli.cli.flag_groups import Shared, with_shared

Output = Annotated[Path, output_option("Directory for every output.", "DIR")]
Frames = Annotated[
    int | None, typer.Option("--frames", metavar="N", min=20, help="Frames to synthesize (default: the scene's).")
]


def register(app: typer.Typer) -> None:
    @app.command("demo")
    @guarded
    @with_shared("config", "json", "force")
    def demo(*, shared: Shared, output: Output = Path("reports/demo"), frames: Frames = None) -> None:
        """Synthesize the courtyard, process it, evaluate it, plan through it, and report."""
        import sys

        config, json_out = shared.config, shared.json_out

        from tofnav_cli.app.demo import demo_outputs, run_demo
        from tofnav_cli.io.output_guard import check_outputs

        def say(text: str) -> None:
            if not json_out:
                echo(f"tofnav demo: {text}", err=True)

        check_outputs(demo_outputs(output), [config] if config else [], shared.force)
        summary = run_demo(output, load_config_option(config), frames=frames, say=say)
        if json_out:
            print_json(summary)
            return
        obstacles = summary["scores"].get("obstacle_cells", {})
        plan = summary["plan_summary"]
        echo(f"recording      {summary['recording']}  (truth {summary['truth']})")
        echo(f"processed run  {summary['run']}")
        echo(f"run report     {summary['run_report']}")
        echo(f"evaluation     {summary['evaluation']}")
        echo(f"plan           {summary['plan']}")
        echo(f"plan report    {summary['plan_report']}")
        echo(f"overview       {summary['index']}")
        if obstacles:
            echo(
                f"obstacle cells: precision {obstacles.get('precision', float('nan')):.3f} "
                f"recall {obstacles.get('recall', float('nan')):.3f} F1 {obstacles.get('f1', float('nan')):.3f}"
            )
        echo(f"plan: {plan.get('length_m', 0.0):.2f} m, {plan.get('planning_ms', 0.0):.1f} ms")
        sys.stdout.flush()

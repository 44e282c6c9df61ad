"""``tofnav demo``: the whole job on the built-in synthetic courtyard."""

from __future__ import annotations

from pathlib import Path

import typer

from tofnav_cli.cli.common import guarded, print_json


def register(app: typer.Typer) -> None:
    @app.command("demo")
    @guarded
    def demo(
        output: Path = typer.Option(Path("reports/demo"), "-o", "--output", help="Directory for every output."),
        frames: int | None = typer.Option(
            None, "--frames", min=20, help="Frames to synthesize (default: the scene's)."
        ),
        config: Path | None = typer.Option(None, "--config", help="A TOML file over the thesis defaults."),
        json_out: bool = typer.Option(False, "--json", help="One JSON summary on stdout."),
        force: bool = typer.Option(False, "--force", help="Replace outputs tofnav did not write."),
    ) -> None:
        """Synthesize the courtyard, process it, evaluate it, plan through it, and report."""
        import sys

        from tofnav_cli.config import load_config
        from tofnav_cli.demo import demo_outputs, run_demo
        from tofnav_cli.io.output_guard import check_outputs

        def say(text: str) -> None:
            if not json_out:
                typer.echo(f"tofnav demo: {text}", err=True)

        check_outputs(demo_outputs(output), [config] if config else [], force)
        summary = run_demo(output, load_config(config), frames=frames, say=say)
        if json_out:
            print_json(summary)
            return
        obstacles = summary["scores"].get("obstacle_cells", {})
        plan = summary["plan_summary"]
        typer.echo(f"recording      {summary['recording']}  (truth {summary['truth']})")
        typer.echo(f"processed run  {summary['run']}")
        typer.echo(f"run report     {summary['run_report']}")
        typer.echo(f"evaluation     {summary['evaluation']}")
        typer.echo(f"plan           {summary['plan']}")
        typer.echo(f"plan report    {summary['plan_report']}")
        typer.echo(f"overview       {summary['index']}")
        if obstacles:
            typer.echo(
                f"obstacle cells: precision {obstacles.get('precision', float('nan')):.3f} "
                f"recall {obstacles.get('recall', float('nan')):.3f} F1 {obstacles.get('f1', float('nan')):.3f}"
            )
        typer.echo(f"plan: {plan.get('length_m', 0.0):.2f} m, {plan.get('planning_ms', 0.0):.1f} ms")
        sys.stdout.flush()

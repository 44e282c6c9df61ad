"""``tofnav compile``: the compiled kernels into their on-disk cache, once, at set-up."""

from __future__ import annotations

import typer

from tofnav_cli.cli.common import ConfigOption, echo, guarded, load_config_option, print_json
from tofnav_cli.cli.topic_options import JsonFlag


def register(app: typer.Typer) -> None:
    @app.command("compile")
    @guarded
    def compile_command(config: ConfigOption = None, json_out: JsonFlag = False) -> None:
        """Compile every numba kernel into the on-disk cache (a set-up step; later runs load them)."""
        from tofnav_cli.app.compile import compile_kernels

        def say(text: str) -> None:
            if not json_out:
                echo(f"tofnav compile: {text}", err=True)

        summary = compile_kernels(load_config_option(config), say=say)
        if json_out:
            print_json(summary)
            return
        echo(f"kernels compiled and cached in {summary['seconds']} s")

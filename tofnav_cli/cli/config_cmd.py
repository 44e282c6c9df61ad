"""``tofnav config init|show``: the parameters, with the thesis defaults, units and sections."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from tofnav_cli.cli.common import ConfigOption, echo, guarded, load_config_option, output_option, print_json
from tofnav_cli.cli.topic_options import JsonFlag


def register(app: typer.Typer) -> None:
    group = typer.Typer(help="The parameters, with the thesis defaults.", no_args_is_help=True)

    @group.command("init")
    @guarded
    def init(
        output: Annotated[Path, output_option("Where to write the configuration.")] = Path("tofnav.toml"),
        config_file: ConfigOption = None,
        force: Annotated[bool, typer.Option("--force", help="Replace an existing file.")] = False,
    ) -> None:
        """Write the full configuration (the thesis defaults, or --config over them), units and sections as comments."""
        from tofnav_cli.config import dump_config
        from tofnav_cli.errors import InputError
        from tofnav_cli.io.output_guard import check_outputs
        from tofnav_cli.io.output_guard import output as planned
        from tofnav_cli.io.writer import AtomicFile

        # a configuration is meant to be edited: even one tofnav wrote is replaced only with --force
        if output.is_file() and not force:
            raise InputError(f"{output}: exists already (use --force to replace it)")
        check_outputs([planned(output, "-o")], [], force)
        with AtomicFile(output) as handle:
            handle.write(dump_config(load_config_option(config_file)))
        echo(str(output))

    @group.command("show")
    @guarded
    def show(
        config_file: ConfigOption = None,
        json_out: JsonFlag = False,
    ) -> None:
        """Print the resolved configuration."""
        from tofnav_cli.config import dump_config

        resolved = load_config_option(config_file)
        if json_out:
            print_json(resolved.to_dict())
        else:
            typer.echo(dump_config(resolved))

    app.add_typer(group, name="config")

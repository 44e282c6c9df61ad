"""``tofnav config init|show``: the parameters, with the thesis defaults, units and sections."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from tofnav_cli.cli.common import echo, group, guarded, load_config_option, output_option, print_json
from tofnav_cli.cli.flag_groups import Shared, with_shared

Output = Annotated[Path, output_option("Where to write the configuration.")]
Force = Annotated[bool, typer.Option("--force", help="Replace an existing file.")]


def register(app: typer.Typer) -> None:
    config = group("The parameters, with the thesis defaults.")

    @config.command("init")
    @guarded
    @with_shared("config")
    def init(*, shared: Shared, output: Output = Path("tofnav.toml"), force: Force = False) -> None:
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
            handle.write(dump_config(load_config_option(shared.config)))
        echo(str(output))

    @config.command("show")
    @guarded
    @with_shared("config", "json")
    def show(*, shared: Shared) -> None:
        """Print the resolved configuration."""
        from tofnav_cli.config import dump_config

        resolved = load_config_option(shared.config)
        if shared.json_out:
            print_json(resolved.to_dict())
        else:
            typer.echo(dump_config(resolved))

    app.add_typer(config, name="config")

"""``tofnav config init|show``: the parameters, with the thesis defaults, units and sections."""

from __future__ import annotations

from pathlib import Path

import typer

from tofnav_cli.cli.common import guarded, print_json


def register(app: typer.Typer) -> None:
    group = typer.Typer(help="The parameters, with the thesis defaults.", no_args_is_help=True)

    @group.command("init")
    @guarded
    def init(
        output: Path = typer.Option(Path("tofnav.toml"), "-o", "--output", help="Where to write the configuration."),
        force: bool = typer.Option(False, "--force", help="Replace an existing file."),
    ) -> None:
        """Write the full configuration with the thesis defaults, units and sections as comments."""
        from tofnav_cli.config import Config, dump_config
        from tofnav_cli.errors import InputError
        from tofnav_cli.io.output_guard import check_outputs
        from tofnav_cli.io.output_guard import output as planned
        from tofnav_cli.io.writer import AtomicFile

        # a configuration is meant to be edited: even one tofnav wrote is replaced only with --force
        if output.is_file() and not force:
            raise InputError(f"{output}: exists already (use --force to replace it)")
        check_outputs([planned(output, "-o")], [], force)
        with AtomicFile(output) as handle:
            handle.write(dump_config(Config()))
        typer.echo(str(output))

    @group.command("show")
    @guarded
    def show(
        config: Path | None = typer.Option(None, "--config", help="A TOML file over the thesis defaults."),
        json_out: bool = typer.Option(False, "--json", help="One JSON object on stdout."),
    ) -> None:
        """Print the resolved configuration."""
        from tofnav_cli.config import dump_config, load_config

        resolved = load_config(config)
        if json_out:
            print_json(resolved.to_dict())
        else:
            typer.echo(dump_config(resolved))

    app.add_typer(group, name="config")

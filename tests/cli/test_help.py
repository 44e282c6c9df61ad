"""Every command's --help, as a reader sees it: units kept, flags without a value, choices listed,
one metavar style."""

from __future__ import annotations

import enum
import re

import pytest
from typer.testing import CliRunner

from tests.cli.test_every_command import leaf_commands
from tofnav_cli.cli.app import app

runner = CliRunner()
COMMANDS = [name for name, _ in leaf_commands()]
METAVAR = re.compile(r"^[A-Z][A-Z0-9,./=x]*(\.\.\.)?$")  # PATH, FILE, DIR, N, X,Y,YAW, KEY=VALUE, COLSxROWS


def help_text(*words: str) -> str:
    result = runner.invoke(app, [*words, "--help"], env={"COLUMNS": "200"})
    assert result.exit_code == 0, result.output
    return result.stdout


@pytest.mark.parametrize("name", ["", *COMMANDS])
def test_help_shows_flags_without_a_value_and_one_metavar_style(name: str) -> None:
    text = help_text(*name.split())
    assert "<bool>" not in text
    command = dict(leaf_commands()).get(name)
    if command is None:
        assert re.search(r"^\s+--version\s+Print the version\.$", text, re.M), text
        return
    for param in command.params:
        if param.param_type_name != "option" or getattr(param, "is_flag", False):
            continue
        first = param.opts[-1]
        shown = re.search(rf"^\s+(?:-\w, )?{re.escape(first)} (\S+)", text, re.M)
        assert shown is not None, (name, first, text)
        value = shown.group(1)
        descriptor = param.type_descriptor
        choices = descriptor.choices if descriptor.is_choice else None
        if choices:  # an Enum: every choice in the help
            names = [c.value if isinstance(c, enum.Enum) else str(c) for c in choices]
            assert value == "<" + "|".join(names) + ">", (name, first, value)
        else:
            assert METAVAR.match(value), (name, first, value)
        if "-o" in param.opts:
            assert param.opts == ["-o", "--output"] and value in ("FILE", "DIR", "PATH"), (name, value)


def test_units_in_brackets_are_kept() -> None:
    text = " ".join(help_text("plan").split())
    assert "B-spline control-point time [s]." in text and "Goal tolerance [m] for a blocked goal." in text


def test_choices_are_listed_and_checked_by_the_parser() -> None:
    assert "<dijkstra|astar|lattice>" in help_text("plan") and "<dwa|rollout|none>" in help_text("plan")
    assert "<board|board-laser|wall|wall-laser>" in help_text("calibrate", "synth")
    assert "<ros1|ros2|mcap|camcube>" in help_text("datasets", "synth")
    result = runner.invoke(app, ["calibrate", "depth", "x", "--reference", "ruler"])
    assert result.exit_code == 2 and "'ruler' is not one of 'known', 'laser'" in result.stderr

"""Every command, given bad arguments: one line on stderr, exit code 2, no traceback, nothing written."""

from __future__ import annotations

from pathlib import Path

import pytest
import typer
from typer.testing import CliRunner

from tofnav_cli.cli.app import app

runner = CliRunner()
DATA = Path(__file__).resolve().parents[1] / "data" / "embag_test.bag"

# {rec} a real recording, {missing} no such file, {dir} a folder of notes, {bad} a configuration out of
# range, {out} the output, every path inside the test's folder
BAD: dict[str, list[str]] = {
    "info": ["{missing}", "{dir}", "{rec} --cloud-topic /nope", "{rec} --json --json-bogus"],
    "ingest": [
        "{missing} -o {out}",
        "{rec} -o {out} --max-frames 0",
        "{rec} -o {out} --start -1",
        "{rec} -o {out} --config {bad}",
        "{rec} -o {out} --config {dir}",
    ],
    "evaluate": [
        "{missing} --truth {missing}",
        "{rec} --truth {dir} --min-f1 1.5",
        "{rec} --truth {dir} --tolerance-cells -1",
        "{rec} --truth {dir} --truth-dir {dir}",
        "{dir} --truth-dir {missing}",
        "{rec} --truth {dir} -o {out}",
    ],
    "plan": [
        "--start 0,0 --goal 1,1,0 -o {out} --map {missing}",
        "--start 0,0,0 --goal 1,1,nan -o {out} --map {missing}",
        "--start 0,0,0 --goal 1,1,0 -o {out} --map {missing} --tolerance nan",
        "--start 0,0,0 --goal 1,1,0 -o {out} --map {missing} --config {bad}",
        "--start 0,0,0 --goal 1,1,0 -o {out}",
    ],
    "demo": ["-o {outdir} --frames 0", "-o {outdir} --config {bad}", "-o {outdir} --config {dir}"],
    "datasets list": [],
    "compile": ["--config {bad}", "--config {missing}"],
    "datasets synth": [
        "courtyard -o {out} --seed -1",
        "courtyard -o {out} --frames 0",
        "courtyard -o {out} --rate 0",
        "no-such-scene -o {out}",
        "courtyard -o {out} --config {bad}",
    ],
    "calibrate intrinsics": ["{missing} --board 8x6 --square 0.05", "{dir} --board 8x6 --square 0"],
    "calibrate depth": ["{missing}"],
    "calibrate extrinsic": ["{missing}"],
    "calibrate defaults": [],
    "calibrate synth": [
        "no-such-kind -o {outdir}",
        "board -o {outdir} --seed -1",
        "wall -o {outdir} --step 0",
        "wall -o {outdir} --frames 0",
    ],
    "process bag": [
        "{missing} -o {out}",
        "{rec} -o {out} --max-frames 0",
        "{rec} {rec} -o {outdir}/ --jobs 0",
        "{rec} -o {out} --split 0",
        "{rec} -o {out} --config {bad}",
        "{rec} -o {out} --config {dir}",
    ],
    "process capture": ["{missing} -o {out}", "{rec} -o {out}", "{dir} -o {out} --config {bad}"],
    "process manifest": ["{missing} -o {outdir}/", "{bad} -o {outdir}/", "{rec} -o {outdir}/ --jobs 0"],
    "config init": [],
    "config show": ["--config {bad}", "--config {dir}", "--config {missing}"],
}


def leaf_commands() -> list[tuple[str, typer.core.TyperCommand]]:
    found = []

    def walk(command: object, path: list[str]) -> None:
        children = getattr(command, "commands", None)
        if children:
            for name, child in children.items():
                walk(child, [*path, name])
        else:
            found.append((" ".join(path), command))

    walk(typer.main.get_command(app), [])
    return found


def cases() -> list[tuple[str, str]]:
    listed = []
    for name, command in leaf_commands():
        listed.append((name, "--no-such-flag"))
        if any(p.required for p in command.params):
            listed.append((name, ""))  # a missing argument or option
        listed.extend((name, args) for args in BAD[name])
    return listed


def test_every_command_has_bad_arguments_listed() -> None:
    assert sorted(name for name, _ in leaf_commands()) == sorted(BAD)


def _tree(folder: Path) -> dict[str, bytes | None]:
    return {str(p.relative_to(folder)): p.read_bytes() if p.is_file() else None for p in sorted(folder.rglob("*"))}


@pytest.mark.parametrize(("command", "args"), cases())
def test_bad_arguments_give_one_line_and_exit_2(tmp_path: Path, command: str, args: str) -> None:
    notes = tmp_path / "notes"
    notes.mkdir()
    (notes / "a.txt").write_text("mine")
    bad = tmp_path / "bad.toml"
    bad.write_text("[costmap]\nresolution_m = 0\n")
    places = {
        "rec": str(DATA),
        "missing": str(tmp_path / "nothing.mcap"),
        "dir": str(notes),
        "bad": str(bad),
        "out": str(tmp_path / "out.mcap"),
        "outdir": str(tmp_path / "outdir"),
    }
    words = [word.format(**places) for word in args.split()]
    before = _tree(tmp_path)
    result = runner.invoke(app, [*command.split(), *words])
    lines = result.stderr.splitlines()
    assert result.exit_code == 2, (result.exit_code, result.output, result.exception)
    assert len(lines) == 1 and lines[0].startswith("tofnav: error: "), result.stderr
    assert "Traceback" not in result.output and result.stdout == ""
    assert _tree(tmp_path) == before


@pytest.mark.parametrize(
    ("args", "needles"),
    [
        ("process bag a.bag -o b.mcap --max-frames 0", ["process bag: ", "'--max-frames'", "given 0", "--help"]),
        ("evaluate r --truth t --min-f1 1.5", ["evaluate: ", "'--min-f1'", "given 1.5"]),
        ("info --bogus", ["info: No such option: --bogus"]),
        ("no-such-command", ["No such command 'no-such-command'", "'tofnav --help'"]),
        ("datasets synth courtyard -o x.mcap --seed -1", ["'--seed'", "given -1"]),
    ],
)
def test_usage_errors_name_the_command_the_flag_and_the_value(args: str, needles: list[str]) -> None:
    result = runner.invoke(app, args.split())
    assert result.exit_code == 2
    for needle in needles:
        assert needle in result.stderr, result.stderr

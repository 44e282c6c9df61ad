"""Cut recordings on the command line: info reports the cut, ingest writes the repair, --strict refuses."""

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from tests.io.test_cut_recordings import mcap_boundaries, write_chunked_mcap
from tofnav_cli.cli.app import app

runner = CliRunner()


@pytest.fixture
def cut_mcap(tmp_path: Path) -> tuple[Path, int]:
    """An MCAP cut inside the chunk after the one that completes its second frame."""
    whole = write_chunked_mcap(tmp_path / "whole.mcap")
    data = whole.read_bytes()
    end = next(end for end, frames in mcap_boundaries(whole) if frames == 2)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: end + 20])
    return cut, end


def test_info_reports_the_cut(cut_mcap: tuple[Path, int]) -> None:
    path, end = cut_mcap
    result = runner.invoke(app, ["info", str(path), "--json"])
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)
    assert summary["damage"]["kind"] == "cut" and summary["damage"]["offset"] == end
    assert summary["frame_count"] == 2
    warning = result.stderr.strip().splitlines()
    assert len(warning) == 1 and warning[0].startswith("tofnav: warning: ")
    assert str(path) in warning[0] and f"cut at byte {end}" in warning[0] and "2 complete frames" in warning[0]
    table = runner.invoke(app, ["info", str(path)])
    assert table.exit_code == 0 and f"cut at byte {end}" in table.stdout


def test_strict_refuses_in_one_line(cut_mcap: tuple[Path, int], tmp_path: Path) -> None:
    path, end = cut_mcap
    for args in (
        ["info", str(path)],
        ["ingest", str(path), "-o", str(tmp_path / "o.mcap")],
        ["process", "bag", str(path), "-o", str(tmp_path / "o.mcap")],
    ):
        result = runner.invoke(app, [*args, "--strict"])
        assert result.exit_code == 2
        lines = result.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("tofnav: error: ") and f"cut at byte {end}" in lines[0]
    assert not (tmp_path / "o.mcap").exists()


def test_strict_reaches_the_tasks_of_a_batch(cut_mcap: tuple[Path, int], tmp_path: Path) -> None:
    path, end = cut_mcap
    other = tmp_path / "other.mcap"
    other.write_bytes(path.read_bytes())
    args = ["process", "bag", str(path), str(other), "-o", f"{tmp_path / 'runs'}/", "--jobs", "1", "--strict"]
    result = runner.invoke(app, args)
    assert result.exit_code == 2
    assert result.stderr.count("--strict") == 2 and f"cut at byte {end}" in result.stderr


def test_ingest_writes_a_complete_indexed_mcap(cut_mcap: tuple[Path, int], tmp_path: Path) -> None:
    from mcap.reader import make_reader

    path, _ = cut_mcap
    out = tmp_path / "repaired.mcap"
    result = runner.invoke(app, ["ingest", str(path), "-o", str(out)])
    assert result.exit_code == 0, result.output
    with out.open("rb") as handle:
        reader = make_reader(handle)
        summary = reader.get_summary()
        assert summary is not None and summary.chunk_indexes and summary.statistics is not None
        counts = {summary.channels[c].topic: n for c, n in summary.statistics.channel_message_counts.items()}
    assert counts["/tof/points"] == 2
    again = runner.invoke(app, ["info", str(out), "--json"])
    assert again.exit_code == 0 and json.loads(again.stdout)["damage"] is None and not again.stderr


@pytest.mark.parametrize(
    "command",
    [
        ["info"],
        ["ingest"],
        ["process", "bag"],
        ["process", "capture"],
        ["calibrate", "intrinsics"],
        ["calibrate", "depth"],
        ["calibrate", "extrinsic"],
    ],
)
def test_every_reading_command_has_strict(command: list[str]) -> None:
    result = runner.invoke(app, [*command, "--help"], env={"COLUMNS": "200"})
    assert result.exit_code == 0 and "--strict" in result.stdout


def test_strict_ends_with_its_command(cut_mcap: tuple[Path, int]) -> None:
    from tofnav_cli.io.damage import strict

    path, _ = cut_mcap
    assert runner.invoke(app, ["info", str(path), "--strict"]).exit_code == 2
    assert not strict()

"""The README walk's reading of the README: which commands, in which order, with which exit codes."""

from __future__ import annotations

from pathlib import Path

from scripts.readme_walk import Command, contradiction, walk_commands

README = Path(__file__).resolve().parents[2] / "README.md"


def test_the_walk_reads_every_command_of_the_readme_in_order() -> None:
    commands = walk_commands(README.read_text())
    texts = [c.text for c in commands]
    assert not any(t.startswith("make ") for t in texts)  # the set-up block is skipped
    assert texts[0] == "tofnav info tests/data/embag_test.bag"
    plan = "tofnav plan --from out/run.mcap --allow-unknown --start 2,0,0 --goal 6,1,0 -o out/plan.mcap"
    assert any(t.startswith(plan) for t in texts)
    assert texts.index(next(t for t in texts if t.startswith(plan))) > texts.index(
        "tofnav process bag out/courtyard.mcap -o out/run.mcap --csv out/run.csv --report reports/courtyard"
    )
    heredoc = next(c for c in commands if c.text.startswith("cat > out/lidar.toml"))
    assert heredoc.text.endswith("\nTOML") and "static_sensor = true" in heredoc.text
    assert heredoc.outputs() == ["out/lidar.toml"]
    refused = next(c for c in commands if "ros_numpy_test.bag" in c.text and "process" in c.text)
    assert refused.expected_exit == 2 and "#" not in refused.text
    assert all(c.expected_exit == 0 for c in commands if "--min-f1" in c.text)  # "exit 1 below the gate"


def test_contradictions(tmp_path: Path) -> None:
    (tmp_path / "out.mcap").write_text("x")
    ok = Command("tofnav ingest a.bag -o out.mcap", 0, 1)
    assert contradiction(ok, 0, "", "", tmp_path) is None
    assert contradiction(Command("tofnav ingest a.bag -o missing.mcap", 0, 1), 0, "", "", tmp_path) == (
        "exit 0 but no missing.mcap"
    )
    assert contradiction(ok, 2, "", "tofnav: error: x", tmp_path) == "exit 2, the README gives 0"
    assert contradiction(ok, 0, "", "Traceback (most recent call last):\n", tmp_path) == "printed a traceback"
    refused = Command("tofnav process bag x.bag -o y.mcap", 2, 1)
    assert contradiction(refused, 2, "", "tofnav: error: one line\n", tmp_path) is None
    assert contradiction(refused, 2, "", "", tmp_path) == "exit 2 with 0 error lines instead of one"

"""Every writer against paths it must not touch: one line, exit 2 (or 1 for I/O), every file intact."""

import os
import shutil
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest
from typer.testing import CliRunner

from tofnav_cli.cli.app import app

runner = CliRunner()

# each command with {in} (an existing input) and {out} (the output under test); {dir} is tmp_path
COMMANDS = {
    "process": (["process", "bag", "{in}", "-o", "{out}"], "mcap"),
    "process --csv": (["process", "bag", "{in}", "-o", "{dir}/r.mcap", "--csv", "{out}"], "csv"),
    "process batch": (["process", "bag", "{in}", "{dir}/in2.mcap", "-o", "{out}/"], None),
    "ingest": (["ingest", "{in}", "-o", "{out}"], "mcap"),
    "ingest rosbag2": (["ingest", "{in}", "-o", "{out}/"], None),
    "datasets synth": (["datasets", "synth", "courtyard", "-o", "{out}", "--frames", "2"], "mcap"),
    "datasets synth rosbag2": (["datasets", "synth", "courtyard", "-o", "{out}/", "--frames", "2"], None),
    "datasets synth camcube": (
        ["datasets", "synth", "courtyard", "-o", "{out}", "--format", "camcube", "--frames", "2"],
        None,
    ),
    "plan": (["plan", "--costmap", "{in}", "--start", "0,0,0", "--goal", "1,0,0", "-o", "{out}"], "mcap"),
    "calibrate intrinsics": (
        ["calibrate", "intrinsics", "{in}", "--board", "8x6", "--square", "0.05", "-o", "{out}"],
        "yaml",
    ),
    "calibrate depth": (["calibrate", "depth", "{in}", "-o", "{out}"], "yaml"),
    "calibrate extrinsic": (["calibrate", "extrinsic", "{in}", "-o", "{out}"], "yaml"),
    "calibrate synth board": (["calibrate", "synth", "board", "-o", "{out}"], None),
    "calibrate synth wall": (["calibrate", "synth", "wall", "-o", "{out}"], None),
    "calibrate synth board-laser": (["calibrate", "synth", "board-laser", "-o", "{out}"], "mcap"),
    "config init": (["config", "init", "-o", "{out}"], "toml"),
}


def snapshot(root: Path) -> dict[str, str]:
    """Every path under root with its contents (files) or '/' (directories)."""
    return {
        str(p.relative_to(root)): "/" if p.is_dir() else p.read_text(errors="replace") for p in sorted(root.rglob("*"))
    }


def invoke(args: list[str], tmp_path: Path, out: Path, source: Path | None = None) -> list[str]:
    given = source or tmp_path / "in.mcap"
    argv = [a.format(**{"in": given, "out": out, "dir": tmp_path}) for a in args]
    result = runner.invoke(app, argv)
    return [str(result.exit_code), *result.stderr.strip().splitlines()]


def assert_refused(outcome: list[str], needle: str, code: str = "2") -> None:
    assert outcome[0] == code, outcome
    assert len(outcome) == 2 and outcome[1].startswith("tofnav: error: "), outcome
    assert needle in outcome[1], outcome


@pytest.fixture
def workspace(tmp_path: Path) -> Path:
    for name in ("in.mcap", "in2.mcap"):
        (tmp_path / name).write_bytes(b"an input that must survive")
    (tmp_path / "mydata" / "sub").mkdir(parents=True)
    (tmp_path / "mydata" / "notes.txt").write_text("field notes")
    (tmp_path / "mydata" / "sub" / "keep.txt").write_text("more notes")
    return tmp_path


@pytest.mark.parametrize("force", [False, True], ids=["", "force"])
@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_a_directory_holding_files_is_never_replaced(workspace: Path, name: str, force: bool) -> None:
    args, _ = COMMANDS[name]
    before = snapshot(workspace)
    outcome = invoke(args + (["--force"] if force else []), workspace, workspace / "mydata")
    if name == "process batch":
        # a batch writes into the directory: files beside its outputs are left alone; here it stops at
        # the inputs, which are no recordings, after the output check passed
        assert outcome[0] == "2" and all("cannot be read" in line for line in outcome[1:]), outcome
    else:
        assert_refused(outcome, "mydata")
    after = snapshot(workspace)
    assert {k: v for k, v in after.items() if k in before} == before
    if name != "process batch":
        assert after == before


@pytest.mark.parametrize("name", sorted(n for n, (_, ext) in COMMANDS.items() if ext))
def test_a_file_tofnav_did_not_write_is_kept(workspace: Path, name: str) -> None:
    args, ext = COMMANDS[name]
    mine = workspace / f"mine.{ext}"
    mine.write_text("# my own file\nframe,stamp_ns\n")
    before = snapshot(workspace)
    assert_refused(invoke(args, workspace, mine), f"mine.{ext}")
    assert snapshot(workspace) == before


@pytest.mark.parametrize(
    "args",
    [
        ["process", "bag", "{in}", "-o", "{dir}/run.mcap", "--report", "{out}"],
        ["plan", "--costmap", "{in}", "--start", "0,0,0", "--goal", "1,0,0", "-o", "{dir}/p.mcap", "--report", "{out}"],
        [
            "calibrate",
            "intrinsics",
            "{in}",
            "--board",
            "8x6",
            "--square",
            "0.05",
            "-o",
            "{dir}/i.yaml",
            "--report",
            "{out}",
        ],
        ["demo", "-o", "{out}"],
        ["calibrate", "defaults", "-o", "{out}"],
    ],
    ids=["process", "plan", "intrinsics", "demo", "defaults"],
)
def test_a_directory_written_into_must_be_one_and_its_pages_tofnav_s(workspace: Path, args: list[str]) -> None:
    before = snapshot(workspace)
    assert_refused(invoke(args, workspace, workspace / "in2.mcap"), "in2.mcap")
    for page in ("run.html", "plan.html", "intrinsics.html", "index.html", "camcube_thesis.yaml"):
        (workspace / "mydata" / page).write_text("<p>my page</p>")
    before = snapshot(workspace)
    assert_refused(invoke(args, workspace, workspace / "mydata"), "mydata/")
    assert snapshot(workspace) == before


def test_inputs_are_never_written_over(workspace: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    d = workspace / "d"
    d.mkdir()
    source = d / "in.mcap"
    source.write_bytes(b"recording")
    (d / "scene.toml").write_text("# a scene\n")
    before = snapshot(workspace)
    cases = [
        (["process", "bag", "{in}", "-o", "{out}/"], d, "is the input"),
        (["process", "bag", "{in}", "-o", "{dir}/run.mcap", "--csv", "{out}"], source, "is the input"),
        (["ingest", "{in}", "-o", "{out}/"], d, "holds the input"),
        (["ingest", "{in}", "-o", "{out}"], d, "holds the input"),
        (["datasets", "synth", "{out}", "-o", "{out}"], d / "scene.toml", "unknown suffix '.toml'"),
        (["datasets", "synth", "{out}", "-o", "{out}", "--format", "mcap"], d / "scene.toml", "is the input"),
    ]
    for args, out, needle in cases:
        assert_refused(invoke(args, workspace, out, source), needle)
    monkeypatch.chdir(d)
    for out in (Path(), Path(".."), workspace):
        assert_refused(invoke(["ingest", "{in}", "-o", "{out}"], workspace, out, source), "current directory")
        assert_refused(invoke(["ingest", "{in}", "-o", "{out}/"], workspace, out, source), "current directory")
    assert snapshot(workspace) == before


def test_outputs_may_not_land_on_each_other(workspace: Path) -> None:
    before = snapshot(workspace)
    args = ["process", "bag", "{in}", "-o", "{out}", "--csv", "{out}"]
    assert_refused(invoke(args, workspace, workspace / "run.mcap"), "is also the")
    args = ["process", "bag", "{in}", "{dir}/in2.mcap", "-o", "{dir}/b/", "--csv", "{out}"]
    assert_refused(invoke(args, workspace, workspace / "b" / "in.mcap"), "is also the")
    assert snapshot(workspace) == before


# --- I/O failures: exit 1, the path and the cause ------------------------------------------------------


def test_an_output_under_a_file(workspace: Path) -> None:
    out = workspace / "in2.mcap" / "x.toml"
    assert_refused(invoke(["config", "init", "-o", "{out}"], workspace, out), "is a file, not a directory", "1")


def test_long_file_names(workspace: Path) -> None:
    legal = workspace / ("c" * 245 + ".toml")
    assert invoke(["config", "init", "-o", "{out}"], workspace, legal) == ["0"]
    assert legal.read_text().startswith("# tofnav configuration")
    assert not [p for p in workspace.iterdir() if ".partial-" in p.name]
    too_long = workspace / ("c" * 251 + ".toml")
    assert_refused(invoke(["config", "init", "-o", "{out}"], workspace, too_long), "too long", "1")


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write into any directory")
def test_permission_denied(workspace: Path) -> None:
    locked = workspace / "locked"
    locked.mkdir(mode=0o555)
    outcome = invoke(["config", "init", "-o", "{out}"], workspace, locked / "x.toml")
    assert_refused(outcome, "permission denied", "1")


@pytest.fixture
def tiny_fs(tmp_path: Path) -> Iterator[Path]:
    """A 64 KiB tmpfs (only where this process may mount one)."""
    point = tmp_path / "tiny"
    point.mkdir()
    if (
        shutil.which("mount") is None
        or subprocess.run(
            ["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(point)], check=False, capture_output=True
        ).returncode
    ):
        pytest.skip("cannot mount a tmpfs here")
    try:
        yield point
    finally:
        subprocess.run(["umount", "-l", str(point)], check=False)


def test_a_full_disk(tiny_fs: Path) -> None:
    out = tiny_fs / "c.mcap"
    result = runner.invoke(app, ["datasets", "synth", "courtyard", "-o", str(out), "--frames", "1"])
    lines = result.stderr.strip().splitlines()
    assert result.exit_code == 1 and len(lines) == 1, result.stderr
    assert lines[0] == f"tofnav: error: {out}: No space left on device", lines
    assert list(tiny_fs.iterdir()) == []


def test_a_read_only_directory(tiny_fs: Path) -> None:
    subprocess.run(["mount", "-o", "remount,ro", str(tiny_fs)], check=True)
    outcome = invoke(["config", "init", "-o", "{out}"], tiny_fs, tiny_fs / "x.toml")
    assert_refused(outcome, "read-only", "1")


def test_recording_output_suffixes(tmp_path: Path) -> None:
    """Several inputs need DIR/, an unknown suffix is refused, no suffix gets .mcap and says so."""
    from tests.planning.conftest import courtyard_costs
    from tofnav_cli.planning.grid import PlanningGrid
    from tofnav_cli.planning.map_files import write_costmap_pgm

    bag = Path(__file__).resolve().parents[1] / "data" / "embag_test.bag"
    result = runner.invoke(app, ["process", "bag", str(bag), str(bag), "-o", str(tmp_path / "x.mcap")])
    assert result.exit_code == 2
    assert f"several inputs write one recording each; give a directory ending in '/' (-o {tmp_path / 'x'}/)" in (
        result.stderr
    )
    assert not (tmp_path / "x.mcap").exists() and not (tmp_path / "x").exists()
    for args in (["ingest", str(bag)], ["datasets", "synth", "courtyard", "--frames", "2"]):
        result = runner.invoke(app, [*args, "-o", str(tmp_path / "out.txt")])
        assert result.exit_code == 2 and "unknown suffix '.txt'; expected .mcap (MCAP), .bag (ROS 1)" in result.stderr
        assert not (tmp_path / "out.txt").exists()
    costmap = tmp_path / "map.pgm"
    write_costmap_pgm(PlanningGrid(courtyard_costs(), 0.05, (-1.0, -2.0), "map"), costmap)
    plan = ["plan", "--costmap", str(costmap), "--start", "0,0,1.5708", "--goal", "5,-0.5,0", "--local", "none"]
    result = runner.invoke(app, [*plan, "-o", str(tmp_path / "plan")])
    assert result.exit_code == 0, result.output
    assert f"-o {tmp_path / 'plan'} has no suffix: writing {tmp_path / 'plan'}.mcap" in result.stderr
    from rosbags.highlevel import AnyReader

    with AnyReader([tmp_path / "plan.mcap"]) as reader:  # the suffix is what rosbags recognises
        assert any(c.topic == "/tofnav/plan" for c in reader.connections)
    assert not (tmp_path / "plan").exists()

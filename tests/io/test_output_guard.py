"""The output rule: what tofnav may replace, the temporaries' names, stale temporaries of dead processes."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from tofnav_cli.errors import InputError, WorkFailed
from tofnav_cli.io.output_guard import (
    NAME_MAX,
    check_outputs,
    final_of_temporary,
    is_tofnav_directory,
    is_tofnav_file,
    output,
    remove_stale_temporaries,
    temporary_path,
)
from tofnav_cli.io.writer import AtomicFile, RecordingWriter, commit_path


def _dead_pid() -> int:
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    return child.pid


def _write_recording(path: str) -> None:
    with RecordingWriter(path, None, {"tofnav_version": "test"}) as out:
        out.write("/chatter", "std_msgs/msg/String", out.msgs.store.types["std_msgs/msg/String"](data="x"), 1)


@pytest.mark.parametrize("name", ["out.mcap", "out.bag", "out/"])
def test_recordings_tofnav_wrote_are_recognised(tmp_path: Path, name: str) -> None:
    _write_recording(f"{tmp_path}/{name}")
    final = tmp_path / name
    assert (is_tofnav_directory if name.endswith("/") else is_tofnav_file)(final)


def test_text_outputs_are_recognised_by_their_mark(tmp_path: Path) -> None:
    from tofnav_cli.config import Config, dump_config
    from tofnav_cli.io.calibration_files import default_files
    from tofnav_cli.report.html import render_report

    marked = {
        "config.toml": dump_config(Config()),
        "page.html": render_report("t", {}, []),
        "frames.csv": "frame,stamp_ns,points_input,points_amplitude\n0,1,2,3\n",
        "scores.json": '{"tofnav_version": "1"}',
        **default_files(Config()),
    }
    for name, text in marked.items():
        (tmp_path / name).write_text(text)
        assert is_tofnav_file(tmp_path / name), name
    for name in ("notes.toml", "page.html", "frames.csv", "scores.json", "camera.yaml", "x.mcap", "x.bag"):
        (tmp_path / name).write_text("# my own notes\nframe,stamp_ns\n")
        assert not is_tofnav_file(tmp_path / name), name


def test_a_directory_is_replaced_only_when_tofnav_wrote_it(tmp_path: Path) -> None:
    mine = tmp_path / "mine"
    (mine / "sub").mkdir(parents=True)
    (mine / "notes.txt").write_text("keep")
    tmp = tmp_path / ".mine.partial-1"
    tmp.mkdir()
    with pytest.raises(InputError, match="tofnav did not write"):
        commit_path(tmp, mine)
    assert (mine / "notes.txt").read_text() == "keep"
    _write_recording(f"{tmp_path}/bag2/")
    first = sorted(p.name for p in (tmp_path / "bag2").iterdir())
    _write_recording(f"{tmp_path}/bag2/")
    assert sorted(p.name for p in (tmp_path / "bag2").iterdir()) == first
    assert sorted(p.name for p in tmp_path.iterdir()) == [".mine.partial-1", "bag2", "mine"]


def test_force_replaces_files_never_foreign_directories(tmp_path: Path) -> None:
    (tmp_path / "mine.mcap").write_text("mine")
    (tmp_path / "dir").mkdir()
    check_outputs([output(tmp_path / "mine.mcap", "-o")], force=True)
    for kind in ("file", "dir"):
        with pytest.raises(InputError, match="dir"):
            check_outputs([output(tmp_path / "dir", "-o", kind)], force=True)  # type: ignore[arg-type]


def test_inputs_and_other_outputs_are_refused(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    src = tmp_path / "d" / "in.mcap"
    src.parent.mkdir()
    src.write_text("input")
    (tmp_path / "link.mcap").symlink_to(src)
    cases = {
        "is the input": [output(tmp_path / "link.mcap", "-o")],
        "holds the input": [output(tmp_path / "d", "-o", "dir")],
        "is also the": [output(tmp_path / "a.mcap", "-o"), output(tmp_path / "a.mcap", "--csv")],
        "would land inside": [output(tmp_path / "r", "-o", "dir"), output(tmp_path / "r" / "x.csv", "--csv")],
    }
    for needle, outputs in cases.items():
        with pytest.raises(InputError, match=needle):
            check_outputs(outputs, [src], force=True)
    inside = tmp_path / "bag2"
    inside.mkdir()
    with pytest.raises(InputError, match="inside the input"):
        check_outputs([output(inside / "x.mcap", "-o")], [inside])
    monkeypatch.chdir(src.parent)
    for path in (".", "..", str(tmp_path)):
        with pytest.raises(InputError, match="current directory"):
            check_outputs([output(path, "-o", "dir")])
    check_outputs([output(".", "--report", "into")])
    assert src.read_text() == "input"


def test_parents_that_cannot_hold_the_output_fail_with_the_cause(tmp_path: Path) -> None:
    (tmp_path / "file").write_text("x")
    with pytest.raises(WorkFailed, match="is a file, not a directory"):
        check_outputs([output(tmp_path / "file" / "out.mcap", "-o")])
    with pytest.raises(WorkFailed, match="file name too long"):
        check_outputs([output(tmp_path / ("a" * 256), "-o")])


def test_temporary_names_fit_beside_a_long_final_name(tmp_path: Path) -> None:
    final = tmp_path / ("n" * 245 + ".mcap")
    assert len(final.name) == 250
    tmp = temporary_path(final)
    assert len(tmp.name.encode()) <= NAME_MAX and tmp.name.startswith(".n")
    assert temporary_path(final.with_name("x.csv")).name == f".x.csv.partial-{os.getpid()}"
    assert final_of_temporary(temporary_path(tmp_path / "x.csv")) == tmp_path / "x.csv"
    with AtomicFile(final) as handle:
        handle.write("done")
    assert final.read_text() == "done"


def test_stale_temporaries_of_dead_processes_are_removed(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    final = tmp_path / ("r" * 250)
    dead, alive = _dead_pid(), os.getppid()
    base = temporary_path(final).name.rsplit("-", 1)[0]
    stale_file, running = (final.with_name(f"{base}-{pid}") for pid in (dead, alive))
    stale_file.write_text("partial")
    running.write_text("partial")
    other = tmp_path / f".other.mcap.partial-{dead}"
    other.mkdir()
    assert remove_stale_temporaries(final) == [stale_file]
    assert not stale_file.exists() and running.exists() and other.exists()
    line = capsys.readouterr().err.strip()
    assert line.startswith("tofnav: removed ") and str(dead) in line and "\n" not in line


def test_an_io_error_without_a_file_names_the_outputs(tmp_path: Path) -> None:
    import errno

    from tofnav_cli.io.output_guard import describe_os_error

    check_outputs([output(tmp_path / "a.mcap", "-o"), output(tmp_path / "rep", "--report", "into")])
    full = OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    assert describe_os_error(full) == f"writing {tmp_path / 'a.mcap'}: No space left on device"
    named = OSError(errno.EACCES, os.strerror(errno.EACCES), str(temporary_path(tmp_path / "b.csv")))
    assert describe_os_error(named) == f"{tmp_path / 'b.csv'}: Permission denied"

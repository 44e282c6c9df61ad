"""Which paths a command may write: the rule every command applies before any work starts.

- An existing file is replaced only when tofnav wrote it (see :func:`is_tofnav_file`) or with ``--force``.
- An existing directory is never removed, except a directory output tofnav wrote (rosbag2 directory,
  CamCube capture, board image folder) with ``--force``; a ground-truth directory follows its recording.
- Directories written into (``--report DIR``, a batch ``-o DIR/``, the demo directory) may exist; each
  file tofnav puts there follows the file rule.
- No output may be ``.``, ``..``, an ancestor of the current directory, an input, hold an input, lie
  inside an input directory, or land on another output.

Refusals are :class:`InputError` (exit 2); a parent that cannot be written is :class:`WorkFailed` (exit 1).
The same module names the temporaries (``.NAME.partial-PID``) and removes those of dead processes.
"""

from __future__ import annotations

import glob
import hashlib
import json
import os
import shutil
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from tofnav_cli.errors import InputError, WorkFailed

NAME_MAX = 255
PARTIAL = ".partial-"
# pid_max is at most 2**22 on Linux: 7 digits; room for 10 keeps any platform's PID
_PID_ROOM = 10
MARKER = "tofnav"
HTML_GENERATOR = '<meta name="generator" content="tofnav'
ROS1_CALLERID = "/tofnav"

Kind = Literal["file", "dir", "truth", "into"]

# the outputs of the command running in this process: an I/O error that names no file names them
_checked: list[Path] = []


@dataclass(frozen=True)
class Output:
    """One path a command will write.

    kind: ``file`` replaced as a whole; ``dir`` a directory output replaced as a whole; ``truth`` a
    ground-truth directory that belongs to its recording; ``into`` a directory files are written into.
    """

    path: Path
    role: str
    kind: Kind = "file"


def output(path: Path | str, role: str, kind: Kind = "file") -> Output:
    text = str(path)
    return Output(Path(text.rstrip("/") or text), role, kind)


def report_outputs(directory: Path | str | None, name: str, role: str = "--report") -> list[Output]:
    """A report directory written into and the page tofnav puts there."""
    if directory is None:
        return []
    return [output(directory, role, "into"), output(Path(directory) / name, role)]


def recording_outputs(path: Path | str, fmt: str | None = None, role: str = "-o", truth: bool = False) -> list[Output]:
    """A recording (a file, or a directory for rosbag2 and CamCube captures), with its truth directory."""
    from tofnav_cli.io.writer import output_format_for

    is_dir = fmt == "camcube" or output_format_for(path, fmt) == "ros2"
    item = output(path, role, "dir" if is_dir else "file")
    items = [item]
    if truth:
        items.append(Output(item.path.with_name(item.path.name + ".truth"), f"ground truth of {role}", "truth"))
    return items


RECORDING_SUFFIXES = {".mcap": "MCAP", ".bag": "ROS 1 bag"}


@dataclass(frozen=True)
class RecordingPath:
    """A recording output as it will be written, with the line that says what tofnav chose (or None)."""

    path: str
    note: str | None = None


def recording_path(text: str, role: str = "-o", several: bool = False, fmt: str | None = None) -> RecordingPath:
    """The path a recording output is written to: ``.mcap`` (MCAP), ``.bag`` (ROS 1), a directory ending
    in '/' (rosbag2, or one recording per input of a batch). Without a suffix ``.mcap`` is appended, as
    rosbags and ``ros2 bag`` recognise an MCAP by its suffix; any other suffix is refused, and so are
    several inputs without a directory."""
    is_dir = text.endswith(("/", os.sep))
    if several and not is_dir:
        folder = Path(text).with_suffix("") if Path(text).suffix in RECORDING_SUFFIXES else Path(text)
        raise InputError(
            f"{role} {text}: several inputs write one recording each; give a directory ending in '/' ({role} {folder}/)"
        )
    if is_dir or fmt is not None or Path(text).is_dir():  # an existing directory: the rules below decide
        return RecordingPath(text)
    suffix = Path(text).suffix
    if suffix in RECORDING_SUFFIXES:
        return RecordingPath(text)
    if not suffix:
        return RecordingPath(
            f"{text}.mcap", f"{role} {text} has no suffix: writing {text}.mcap (end it in '/' for a rosbag2 directory)"
        )
    raise InputError(
        f"{role} {text}: unknown suffix {suffix!r}; expected .mcap (MCAP), .bag (ROS 1) "
        "or a directory ending in '/' (rosbag2)"
    )


# --- temporaries ------------------------------------------------------------------------------------


def temporary_base(final: Path) -> str:
    """``.NAME``, shortened (with a digest of the name) when ``.NAME.partial-PID`` would exceed NAME_MAX."""
    name = f".{final.name}"
    room = NAME_MAX - len(PARTIAL) - _PID_ROOM
    if len(name.encode()) <= room:
        return name
    digest = hashlib.sha256(final.name.encode()).hexdigest()[:12]
    keep = name.encode()[: room - len(digest) - 1].decode("utf-8", "ignore")
    return f"{keep}~{digest}"


def temporary_path(final: Path) -> Path:
    return final.with_name(f"{temporary_base(final)}{PARTIAL}{os.getpid()}")


def final_of_temporary(path: Path) -> Path:
    """The final path a temporary stands for (for messages); other paths are returned unchanged."""
    name = path.name
    head, sep, pid = name.rpartition(PARTIAL)
    if not sep or not pid.isdigit() or not head.startswith("."):
        return path
    return path.with_name(head[1:])


def _running(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_stale_temporaries(final: Path) -> list[Path]:
    """Remove ``.NAME.partial-PID`` files and directories of ``final`` whose process no longer runs."""
    parent = final.parent
    if not parent.is_dir():
        return []
    base = temporary_base(final) + PARTIAL
    removed = []
    for entry in parent.glob(glob.escape(base) + "*"):
        pid = entry.name[len(base) :]
        if not pid.isdigit() or _running(int(pid)):
            continue
        if entry.is_dir() and not entry.is_symlink():
            shutil.rmtree(entry, ignore_errors=True)
        else:
            entry.unlink(missing_ok=True)
        removed.append(entry)
        print(f"tofnav: removed {entry}, left behind by process {pid} that no longer runs", file=sys.stderr)
    return removed


# --- what tofnav wrote ------------------------------------------------------------------------------


def _head(path: Path, size: int = 4096) -> str:
    try:
        with path.open("rb") as handle:
            return handle.read(size).decode("utf-8", "replace")
    except OSError:
        return ""


def _leading_comment_marks(text: str) -> bool:
    for line in text.splitlines():
        if not line.startswith("#"):
            return False
        if line.lstrip("# ").startswith(MARKER):
            return True
    return False


def _mcap_is_tofnav(path: Path) -> bool:
    from tofnav_cli.io.run_metadata import tofnav_metadata

    head = _head(path, 256)
    # the header record names the writing library; files of other tools are refused without a full read
    if MARKER not in head:
        return False
    return tofnav_metadata(path) is not None


def _ros1_is_tofnav(path: Path) -> bool:
    try:
        from rosbags.rosbag1 import Reader

        with Reader(path) as reader:
            return any(getattr(c.ext, "callerid", None) == ROS1_CALLERID for c in reader.connections)
    except Exception:
        return False


def _csv_is_tofnav(path: Path) -> bool:
    from tofnav_cli.io.run_tables import EVALUATION_COLUMNS, SUMMARY_COLUMNS

    first = _head(path, 1024).split("\n", 1)[0].strip()
    headers = ("frame,stamp_ns,points_input,", ",".join(SUMMARY_COLUMNS[:4]), ",".join(EVALUATION_COLUMNS[:4]))
    return first.startswith(headers)


def _json_is_tofnav(path: Path) -> bool:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return isinstance(data, dict) and "tofnav_version" in data


def is_tofnav_file(path: Path) -> bool:
    """Whether a file carries tofnav's mark.

    MCAP: a metadata record ``tofnav``; ROS 1 bag: connections recorded by ``/tofnav``; CSV: tofnav's
    header row; HTML: ``<meta name="generator" content="tofnav ...">``; YAML, TOML, PGM: a leading
    comment line starting with ``tofnav``; JSON: a ``tofnav_version`` key.
    """
    suffix = path.suffix.lower()
    if suffix == ".mcap":
        return _mcap_is_tofnav(path)
    if suffix == ".bag":
        return _ros1_is_tofnav(path)
    if suffix == ".csv":
        return _csv_is_tofnav(path)
    if suffix in (".html", ".htm"):
        return HTML_GENERATOR in _head(path)
    if suffix == ".json":
        return _json_is_tofnav(path)
    if suffix in (".yaml", ".yml", ".toml"):
        return _leading_comment_marks(_head(path))
    return False


def _truth_dir(path: Path) -> bool:
    truth = path / "truth.json"
    try:
        data = json.loads(truth.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return isinstance(data, dict) and ("format_version" in data or "kind" in data)


def is_tofnav_directory(path: Path) -> bool:
    """A rosbag2 directory with tofnav's custom data, a CamCube capture, a truth or board image folder."""
    if not path.is_dir() or path.is_symlink():
        return False
    metadata = path / "metadata.yaml"
    if metadata.is_file():
        return "tofnav.tofnav_version" in _head(metadata, 1 << 20)
    capture = path / "capture.toml"
    if capture.is_file():
        return _leading_comment_marks(_head(capture))
    if (path / "truth.json").is_file():
        return _truth_dir(path)
    entries = [entry.name for entry in path.iterdir()]
    board_truth = path.with_name(path.name + ".truth")
    return (
        bool(entries)
        and all(name.startswith("view_") and name.endswith(".png") for name in entries)
        and _truth_dir(board_truth)
    )


# --- the check ----------------------------------------------------------------------------------------


def _refuse(item: Output, text: str) -> InputError:
    return InputError(f"{item.path}: {text} ({item.role})")


def _under(path: Path, root: Path) -> bool:
    return root in path.parents


def _check_parent(item: Output, resolved: Path) -> None:
    ancestor = resolved.parent
    while not ancestor.exists() and ancestor != ancestor.parent:
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise WorkFailed(f"{item.path}: cannot be written: {ancestor} is a file, not a directory")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise WorkFailed(f"{item.path}: cannot be written: permission denied in {ancestor} (or read-only)")
    if len(resolved.name.encode()) > NAME_MAX:
        raise WorkFailed(f"{item.path}: file name too long ({len(resolved.name.encode())} bytes; at most {NAME_MAX})")


def _same(a: Path, b: Path) -> bool:
    if a == b:
        return True
    try:
        return a.exists() and b.exists() and a.samefile(b)
    except OSError:
        return False


def _check_inputs(item: Output, resolved: Path, inputs: Sequence[tuple[Path, Path]]) -> None:
    for given, source in inputs:
        if _same(resolved, source):
            raise _refuse(item, f"is the input {given}; tofnav never writes over an input")
        if item.kind != "into" and _under(source, resolved):
            raise _refuse(item, f"holds the input {given}; tofnav never writes over an input")
        if source.is_dir() and _under(resolved, source):
            raise _refuse(item, f"is inside the input {given}; tofnav never modifies an input")


def _check_existing(item: Output, resolved: Path, force: bool) -> None:
    if not (resolved.exists() or resolved.is_symlink()):
        return
    is_dir = resolved.is_dir() and not resolved.is_symlink()
    if item.kind == "into":
        if not resolved.is_dir():
            raise _refuse(item, "exists and is not a directory; expected a directory to write into")
        return
    if item.kind == "file":
        if is_dir:
            raise _refuse(item, "is a directory; expected a file path (tofnav never replaces a directory)")
        if resolved.exists() and not resolved.is_file():
            raise _refuse(item, "is not a regular file (a device, pipe or socket); expected a file path")
        if not force and not is_tofnav_file(resolved):
            raise _refuse(item, "exists and was not written by tofnav; use --force to replace it")
        return
    if not is_dir:
        raise _refuse(item, "exists and is not a directory; expected a directory path")
    if not is_tofnav_directory(resolved):
        raise _refuse(item, "is a directory tofnav did not write; tofnav never removes it")
    if item.kind == "dir" and not force:
        raise _refuse(item, "exists (a directory tofnav wrote); use --force to replace it")


def check_outputs(outputs: Sequence[Output], inputs: Sequence[Path | str] = (), force: bool = False) -> None:
    """Refuse the whole command if any output may not be written; then remove stale temporaries.

    Called before any work, so that a refusal leaves nothing written.
    """
    cwd = Path.cwd().resolve()
    sources = [(Path(p), Path(p).resolve()) for p in inputs]
    resolved = [(item, item.path.resolve()) for item in outputs]
    for item, path in resolved:
        if item.kind != "into" and (path == cwd or _under(cwd, path)):
            raise _refuse(item, "is the current directory or one of its parents; expected a new path")
        if path == path.parent:
            raise _refuse(item, "is the root directory; expected a new path")
        _check_parent(item, path)
        _check_inputs(item, path, sources)
        _check_existing(item, path, force)
    for i, (item, path) in enumerate(resolved):
        for other, other_path in resolved[i + 1 :]:
            if path == other_path and not (item.kind == other.kind == "into"):
                raise _refuse(item, f"is also the {other.role} output; each output needs its own path")
            for a, a_path, b, b_path in ((item, path, other, other_path), (other, other_path, item, path)):
                if a.kind in ("dir", "truth") and _under(b_path, a_path):
                    raise _refuse(b, f"would land inside the {a.role} output {a.path}")
    _checked[:] = [item.path for item in outputs if item.kind != "into"]
    for item, path in resolved:
        if item.kind != "into":
            remove_stale_temporaries(path)


def naming(error: OSError, path: Path) -> OSError:
    """The error with the output's path when the system gave none (a failed write names no file)."""
    if error.filename is not None:
        return error
    return OSError(error.errno, error.strerror or str(error), str(path))


def describe_os_error(error: OSError) -> str:
    """One line for an I/O failure: the final path (not the temporary) and the cause."""
    cause = error.strerror or str(error)
    if error.filename is None:
        return f"writing {', '.join(map(str, _checked))}: {cause}" if _checked else cause
    path = final_of_temporary(Path(os.fsdecode(error.filename)))
    return f"{path}: {cause}"

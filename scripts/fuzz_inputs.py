"""Truncations and byte flips over every input format, each case run as a real ``tofnav`` process.

Usage: python scripts/fuzz_inputs.py [--seconds N] [--seed N] [--cases N] [--timeout S] [--frames N]
       [--formats NAME ...] [--commands info ingest process] [--cache DIR] [--json FILE]

The recordings are small synthetic ones (``tofnav datasets synth courtyard --frames N``), made once into
the cache directory in every format: MCAP (re-chunked in 256 KiB chunks, so that cuts fall between
frames), ROS 1 bag, rosbag2 with mcap and with sqlite3 storage, raw CamCube capture, raw-phase capture;
besides them the thesis calibration YAML and a configuration TOML (``tofnav config init``). Each case
copies one of them into a fresh directory beside a folder of sentinel files, cuts or flips bytes of
one of its files, and runs ``python -m tofnav_cli info --json | ingest | process bag`` on it (the YAML
through ``--calib``, the TOML through ``--config``), sometimes with ``--strict`` and sometimes with an
output that names a sentinel file. Found: a traceback (``Traceback`` on stderr, or an exit code other
than 0, 1, 2), a hang (the per-case timeout), a sentinel or the input changed or deleted, and for every
cut the complete frames read (from ``info --json``'s damage object or the warning line) against the
oracle, the frames of the uncut file whose messages lie before the cut, or the refusal under
``--strict``. The table goes to stdout, the JSON summary to ``--json`` (and stdout when not given).
Exit 1 when anything was found.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import random
import re
import shutil
import signal
import struct
import subprocess
import sys
import tempfile
import time
from collections import Counter
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # this tree's tofnav_cli

RECORDINGS = ("mcap", "ros1", "ros2-mcap", "ros2-sqlite3", "camcube", "raw-phase")
FORMATS = (*RECORDINGS, "calib-yaml", "config-toml")
COMMANDS = ("info", "ingest", "process")
PAIR_NS = 10_000_000  # depth and amplitude images within 10 ms make a frame (docs/formats.md)
SENTINELS = {"notes.txt": b"field notes\n", "keep.mcap": b"not tofnav's\n", "sub/data.csv": b"a,b\n1,2\n"}
FRAMES_READ = re.compile(r"read (\d+) complete frames")


@dataclass
class Case:
    number: int
    fmt: str
    mutation: str  # "cut" or "flip"
    target: str  # the file cut or flipped, relative to the input
    at: list[int]
    command: list[str]
    strict: bool
    oracle: int | None = None  # complete frames before the cut; None: no byte order (sqlite3, flips)
    exit_code: int | None = None
    seconds: float = 0.0
    frames_read: int | None = None
    verdict: str = ""  # ok, read, refused, traceback, hang, changed, mismatch
    detail: str = ""
    stderr: list[str] = field(default_factory=list)


def tofnav(*args: str, cwd: Path | None = None, timeout: float = 600) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "NO_COLOR": "1"}
    return subprocess.run(
        [sys.executable, "-m", "tofnav_cli", *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )


def build_cache(cache: Path, frames: int, formats: list[str]) -> dict[str, Path]:
    """The recordings to fuzz, made once; returns format -> input path."""
    cache.mkdir(parents=True, exist_ok=True)
    paths = {
        "mcap": cache / "rec.mcap",
        "ros1": cache / "rec.bag",
        "ros2-mcap": cache / "rec-ros2",
        "ros2-sqlite3": cache / "rec-sqlite3",
        "camcube": cache / "rec-camcube",
        "raw-phase": cache / "rec-phase",
        "calib-yaml": cache / "calib" / "camcube_thesis.yaml",
        "config-toml": cache / "config.toml",
    }
    synth = {
        "ros1": ["--format", "ros1"],
        "ros2-mcap": ["--format", "ros2"],
        "camcube": ["--format", "camcube"],
        "raw-phase": ["--format", "camcube", "--raw-phase"],
    }
    wanted = set(formats)
    if wanted & {"mcap", "calib-yaml", "config-toml"}:
        wanted.add("source-mcap")
    if "ros2-sqlite3" in wanted:
        wanted.add("ros2-mcap")
    source = cache / "synth.mcap"
    if "source-mcap" in wanted and not source.exists():
        _synth(source, ["--format", "mcap"], frames)
    for name, args in synth.items():
        if name in wanted and not paths[name].exists():
            _synth(paths[name], args, frames)
    if "mcap" in wanted and not paths["mcap"].exists():
        _rechunk(source, paths["mcap"])
    if "ros2-sqlite3" in wanted and not paths["ros2-sqlite3"].exists():
        _to_sqlite3(paths["ros2-mcap"], paths["ros2-sqlite3"])
    if "calib-yaml" in wanted and not paths["calib-yaml"].exists():
        paths["calib-yaml"].parent.mkdir(exist_ok=True)
        shutil.copyfile(ROOT / "calib" / "camcube_thesis.yaml", paths["calib-yaml"])
    if "config-toml" in wanted and not paths["config-toml"].exists():
        result = tofnav("config", "init", "-o", str(paths["config-toml"]))
        if result.returncode:
            raise SystemExit(f"config init failed: {result.stderr.strip()}")
    return {name: paths[name] for name in formats}


def _synth(out: Path, args: list[str], frames: int) -> None:
    tmp = out.with_name(out.name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.unlink(missing_ok=True)
    result = tofnav("datasets", "synth", "courtyard", "-o", str(tmp), *args, "--frames", str(frames), "--seed", "0")
    if result.returncode:
        raise SystemExit(f"datasets synth {out.name} failed: {result.stderr.strip()}")
    shutil.rmtree(tmp.with_name(tmp.name + ".truth"), ignore_errors=True)
    tmp.rename(out)
    if out.is_dir() and (out / f"{tmp.name}.mcap").exists():  # rosbag2 names its storage after the directory
        (out / f"{tmp.name}.mcap").rename(out / f"{out.name}.mcap")
        meta = out / "metadata.yaml"
        meta.write_text(meta.read_text().replace(tmp.name, out.name))


def _rechunk(src: Path, dst: Path) -> None:
    """The same records in 256 KiB chunks: tofnav's 4 MiB chunks hold all of a small recording."""
    from mcap.reader import make_reader
    from mcap.writer import CompressionType, Writer

    with src.open("rb") as handle, dst.open("wb") as out:
        reader = make_reader(handle)
        header = reader.get_header()
        writer = Writer(out, compression=CompressionType.ZSTD, chunk_size=256 * 1024)
        writer.start(profile=header.profile, library=header.library)
        for item in reader.iter_metadata():
            writer.add_metadata(item.name, item.metadata)
        schemas: dict[int, int] = {}
        channels: dict[int, int] = {}
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            if schema is not None and schema.id not in schemas:
                schemas[schema.id] = writer.register_schema(schema.name, schema.encoding, schema.data)
            if channel.id not in channels:
                channels[channel.id] = writer.register_channel(
                    channel.topic, channel.message_encoding, schemas.get(channel.schema_id, 0), channel.metadata
                )
            writer.add_message(channels[channel.id], message.log_time, message.data, message.publish_time)
        writer.finish()


def _to_sqlite3(src: Path, dst: Path) -> None:
    from rosbags.rosbag2 import Reader, StoragePlugin, Writer

    with Reader(src) as reader, Writer(dst, version=9, storage_plugin=StoragePlugin.SQLITE3) as writer:
        conns = {
            c.id: writer.add_connection(c.topic, c.msgtype, msgdef=c.msgdef.data, rihs01=c.digest)
            for c in reader.connections
        }
        for conn, stamp, data in reader.messages():
            writer.write(conns[conn.id], stamp, data)


# -- the oracle: complete messages before a cut ------------------------------------------------------


def frame_topics(path: Path) -> tuple[str, str | None]:
    """The frame topic of the uncut recording and the amplitude topic its frames pair with."""
    result = tofnav("info", str(path), "--json")
    info = json.loads(result.stdout)
    amplitude = info.get("roles", {}).get("amplitude") if info.get("frame_source") == "depth" else None
    return info["frame_topic"], amplitude if isinstance(amplitude, str) else None


def mcap_chunks(path: Path) -> list[tuple[int, list[tuple[str, int]]]]:
    """(end offset, [(topic, log time)]) for every top-level record of an MCAP."""
    from mcap.records import Channel, Chunk, Message
    from mcap.stream_reader import StreamReader, breakup_chunk

    topics: dict[int, str] = {}
    out = []
    with path.open("rb") as handle:
        for record in StreamReader(handle, emit_chunks=True).records:
            items = breakup_chunk(record) if isinstance(record, Chunk) else [record]
            messages = []
            for item in items:
                if isinstance(item, Channel):
                    topics[item.id] = item.topic
                elif isinstance(item, Message):
                    messages.append((topics[item.channel_id], item.log_time))
            out.append((handle.tell(), messages))
    return out


def _ros1_fields(header: bytes) -> dict[str, bytes]:
    fields = {}
    at = 0
    while at < len(header):
        (size,) = struct.unpack_from("<I", header, at)
        name, _, value = header[at + 4 : at + 4 + size].partition(b"=")
        fields[name.decode()] = value
        at += 4 + size
    return fields


def ros1_chunks(path: Path) -> list[tuple[int, list[tuple[str, int]]]]:
    """(end offset, [(topic, time)]) for every top-level record of a ROS 1 bag."""
    from tofnav_cli.io.damage import decompress_bounded

    data = path.read_bytes()
    at = data.index(b"\n") + 1
    topics: dict[int, str] = {}
    out = []
    while at < len(data):
        (header_len,) = struct.unpack_from("<I", data, at)
        fields = _ros1_fields(data[at + 4 : at + 4 + header_len])
        (data_len,) = struct.unpack_from("<I", data, at + 4 + header_len)
        body = data[at + 8 + header_len : at + 8 + header_len + data_len]
        at += 8 + header_len + data_len
        messages = []
        if fields["op"] == b"\x05":
            size = struct.unpack("<I", fields["size"])[0]
            inner = decompress_bounded(body, fields["compression"].decode(), size, str(path))
            pos = 0
            while pos < len(inner):
                (hlen,) = struct.unpack_from("<I", inner, pos)
                record = _ros1_fields(inner[pos + 4 : pos + 4 + hlen])
                (dlen,) = struct.unpack_from("<I", inner, pos + 4 + hlen)
                conn = struct.unpack("<I", record["conn"])[0] if "conn" in record else -1
                if record["op"] == b"\x07":
                    topics[conn] = record["topic"].decode()
                elif record["op"] == b"\x02":
                    sec, nsec = struct.unpack("<II", record["time"])
                    messages.append((topics[conn], sec * 1_000_000_000 + nsec))
                pos += 8 + hlen + dlen
        out.append((at, messages))
    return out


def complete_frames(records: list[tuple[int, list[tuple[str, int]]]], cut: int, frame: str, amp: str | None) -> int:
    """Frame messages in the records that end before ``cut`` (depth images with their amplitude)."""
    done = [m for end, messages in records if end <= cut for m in messages]
    frames = [t for topic, t in done if topic == frame]
    if amp is None:
        return len(frames)
    partners = [t for topic, t in done if topic == amp]
    return sum(any(abs(t - p) <= PAIR_NS for p in partners) for t in frames)


class Oracle:
    """The frames a cut leaves, from the uncut input's record offsets."""

    def __init__(self, inputs: dict[str, Path]) -> None:
        self.inputs = inputs
        self._records: dict[str, tuple[list[tuple[int, list[tuple[str, int]]]], str, str | None]] = {}

    def frames(self, fmt: str, target: str, cut: int) -> int | None:
        path = self.inputs[fmt]
        if fmt in ("camcube", "raw-phase"):
            return self._capture(path, target, cut)
        if fmt in ("ros2-sqlite3", "calib-yaml", "config-toml"):
            return None
        if fmt not in self._records:
            frame, amp = frame_topics(path)
            storage = path if path.is_file() else path / target
            if fmt == "ros2-mcap" and not target.endswith(".mcap"):
                return None
            records = ros1_chunks(storage) if fmt == "ros1" else mcap_chunks(storage)
            self._records[fmt] = (records, frame, amp)
        if fmt == "ros2-mcap" and not target.endswith(".mcap"):
            return None
        records, frame, amp = self._records[fmt]
        return complete_frames(records, cut, frame, amp)

    @staticmethod
    def _capture(path: Path, target: str, cut: int) -> int | None:
        declared = len(list((path / "frames").glob("*.npz")))
        if target == "capture.toml":
            return 0
        if target == "stamps.csv":
            complete = (path / "stamps.csv").read_bytes()[:cut].count(b"\n")
            return max(0, min(declared, complete - 1))
        return declared - 1


# -- one case ------------------------------------------------------------------------------------------


def digest(path: Path) -> dict[str, str]:
    files = [path] if path.is_file() else sorted(p for p in path.rglob("*") if p.is_file())
    return {str(p.relative_to(path.parent)): hashlib.sha256(p.read_bytes()).hexdigest() for p in files}


def plan_case(number: int, rng: random.Random, inputs: dict[str, Path], commands: list[str]) -> Case:
    fmt = rng.choice(list(inputs))
    source = inputs[fmt]
    files = [source] if source.is_file() else sorted(p for p in source.rglob("*") if p.is_file())
    target = rng.choice(files)
    size = target.stat().st_size
    mutation = rng.choice(("cut", "flip"))
    at = [rng.randrange(size)] if mutation == "cut" else sorted(rng.randrange(size) for _ in range(rng.randint(1, 4)))
    strict = mutation == "cut" and rng.random() < 0.3
    name = str(target.relative_to(source)) if source.is_dir() else source.name
    weights = {"info": 5, "ingest": 3, "process": 2}  # by what a case costs: process runs the chain
    command = rng.choices(commands, [weights[c] for c in commands])
    if fmt in ("calib-yaml", "config-toml"):
        command = ["process"]
    elif fmt in ("camcube", "raw-phase") and name.startswith("frames/") and "info" in command:
        command = [c for c in commands if c != "info"][:1] or command  # a damaged archive is found when read
    return Case(number, fmt, mutation, name, at, command, strict)


def mutate(case: Case, target: Path) -> None:
    data = bytearray(target.read_bytes())
    if case.mutation == "cut":
        del data[case.at[0] :]
    else:
        for at in case.at:
            data[at] ^= 1 << (at % 8) if at % 3 else 0xFF
    target.write_bytes(bytes(data))


def arguments(case: Case, recording: Path, work: Path, inputs: dict[str, Path], rng: random.Random) -> list[str]:
    out = work / "out" / "run.mcap"
    if rng.random() < 0.15:
        out = work / "notes" / "keep.mcap"  # a user's file: must be refused, left as it was
    strict = ["--strict"] if case.strict else []
    if case.fmt == "calib-yaml":
        return [
            "process",
            "bag",
            str(inputs["mcap"]),
            "-o",
            str(out),
            "--calib",
            str(recording.parent),
            "--max-frames",
            "1",
            *strict,
        ]
    if case.fmt == "config-toml":
        return [
            "process",
            "bag",
            str(inputs["mcap"]),
            "-o",
            str(out),
            "--config",
            str(recording),
            "--max-frames",
            "1",
            *strict,
        ]
    if case.command == ["info"]:
        return ["info", str(recording), "--json", *strict]
    if case.command == ["ingest"]:
        return ["ingest", str(recording), "-o", str(out), *strict]
    return ["process", "bag", str(recording), "-o", str(out), *strict]


def run_case(
    case: Case, inputs: dict[str, Path], oracle: Oracle, scratch: Path, timeout: float, rng: random.Random
) -> None:
    work = scratch / f"case{case.number}"
    (work / "out").mkdir(parents=True)
    for name, content in SENTINELS.items():
        (work / "notes" / name).parent.mkdir(parents=True, exist_ok=True)
        (work / "notes" / name).write_bytes(content)
    source = inputs[case.fmt]
    recording = work / ("in" + "".join(source.suffixes) if source.is_file() else source.name)
    if case.fmt == "calib-yaml":
        recording = work / "calib" / source.name
        recording.parent.mkdir()
    if source.is_dir():
        shutil.copytree(source, recording)
    else:
        shutil.copyfile(source, recording)
    target = recording if recording.is_file() else recording / case.target
    mutate(case, target)
    if case.mutation == "cut":
        case.oracle = oracle.frames(case.fmt, case.target, case.at[0])
    before = {**digest(recording), **digest(work / "notes")}
    case.command = arguments(case, recording, work, inputs, rng)
    started = time.monotonic()
    proc = subprocess.Popen(
        [sys.executable, "-m", "tofnav_cli", *case.command],
        cwd=work,
        env={**os.environ, "PYTHONPATH": str(ROOT), "NO_COLOR": "1"},
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        stdout, stderr = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        case.seconds = time.monotonic() - started
        case.verdict, case.detail = "hang", f"no exit within {timeout:.0f} s"
        return
    case.seconds = time.monotonic() - started
    case.exit_code = proc.returncode
    case.stderr = stderr.strip().splitlines()[-12:]
    after = {**digest(recording), **digest(work / "notes")} if recording.exists() else digest(work / "notes")
    judge(case, recording, stdout, stderr, before, after)


def judge(case: Case, recording: Path, stdout: str, stderr: str, before: dict[str, str], after: dict[str, str]) -> None:
    if "Traceback" in stderr or case.exit_code not in (0, 1, 2):
        case.verdict, case.detail = "traceback", (case.stderr[-1] if case.stderr else f"exit {case.exit_code}")
        return
    changed = sorted(k for k in before if after.get(k) != before[k])
    if changed:
        case.verdict, case.detail = "changed", "changed or deleted: " + ", ".join(changed)
        return
    if "keep.mcap" in " ".join(case.command) and case.exit_code != 2:
        case.verdict, case.detail = "changed", f"a user's file as output: exit {case.exit_code}, expected a refusal"
        return
    case.frames_read = frames_read(case, stdout, stderr)
    if case.exit_code == 2:
        case.verdict, case.detail = "refused", case.stderr[-1] if case.stderr else ""
    else:
        case.verdict = "read" if case.frames_read is not None else "ok"
    if case.mutation != "cut" or "keep.mcap" in " ".join(case.command) or case.fmt in ("calib-yaml", "config-toml"):
        return
    if case.command[0] == "info" and case.target.startswith("frames/"):
        return  # info does not read a capture's frame archives: their damage is found when read
    named = (
        case.exit_code == 2
        and len(case.stderr) == 1
        and case.stderr[0].startswith("tofnav: error: ")
        and str(recording) in case.stderr[0]
    )
    if case.strict:
        if not named:  # the damage itself, or the cut with "--strict"
            case.verdict, case.detail = "mismatch", f"--strict: exit {case.exit_code}, expected a named refusal"
    elif case.exit_code == 2:
        if not named or (case.oracle or 0) > 0:
            case.verdict = "mismatch"
            case.detail = f"refused with {case.oracle} complete frames before the cut: " + " | ".join(case.stderr)
    elif case.oracle is not None and case.frames_read != case.oracle and case.exit_code == 0:
        case.verdict, case.detail = "mismatch", f"read {case.frames_read} frames, oracle {case.oracle}"


def frames_read(case: Case, stdout: str, stderr: str) -> int | None:
    if case.command[0] == "info" and case.exit_code == 0:
        try:
            info = json.loads(stdout)
        except json.JSONDecodeError:
            return None
        return int(info["frame_count"]) if info.get("damage") else None
    found = FRAMES_READ.findall(stderr)
    return int(found[-1]) if found else None


# -- the run ---------------------------------------------------------------------------------------------


FINDINGS = ("traceback", "hang", "changed", "mismatch")


def summarize(cases: list[Case], args: argparse.Namespace, elapsed: float) -> dict[str, Any]:
    verdicts = Counter(c.verdict for c in cases)
    cuts = [c for c in cases if c.mutation == "cut" and c.fmt in RECORDINGS]
    return {
        "command": "python scripts/fuzz_inputs.py " + " ".join(sys.argv[1:]),
        "seed": args.seed,
        "seconds": round(elapsed, 1),
        "cases": len(cases),
        "tracebacks": verdicts["traceback"],
        "hangs": verdicts["hang"],
        "changed_user_files": verdicts["changed"],
        "cut_mismatches": verdicts["mismatch"],
        "cuts": len(cuts),
        "cuts_matching_oracle": sum(c.verdict == "read" and c.frames_read == c.oracle for c in cuts),
        "cuts_refused_by_name": sum(c.verdict == "refused" for c in cuts),
        "by_format": {
            fmt: dict(Counter(f"{c.mutation} {c.verdict}" for c in cases if c.fmt == fmt))
            for fmt in sorted({c.fmt for c in cases})
        },
        "findings": [asdict(c) for c in cases if c.verdict in FINDINGS],
    }


def table(cases: list[Case]) -> str:
    rows = [
        "| format | mutation | cases | read | refused | ok | tracebacks | hangs | changed | mismatches |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for fmt in FORMATS:
        for mutation in ("cut", "flip"):
            group = Counter(c.verdict for c in cases if c.fmt == fmt and c.mutation == mutation)
            if group:
                cells = [group[v] for v in ("read", "refused", "ok", "traceback", "hang", "changed", "mismatch")]
                rows.append(f"| {fmt} | {mutation} | {sum(group.values())} | " + " | ".join(map(str, cells)) + " |")
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seconds", type=float, default=180.0, help="total budget (cases stop starting after it)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--cases", type=int, default=0, help="at most N cases (0: as many as the budget allows)")
    parser.add_argument("--timeout", type=float, default=180.0, help="seconds before a case counts as a hang")
    parser.add_argument("--frames", type=int, default=8)
    parser.add_argument("--formats", nargs="+", choices=FORMATS, default=list(FORMATS))
    parser.add_argument("--commands", nargs="+", choices=COMMANDS, default=list(COMMANDS))
    parser.add_argument("--cache", type=Path, default=Path(tempfile.gettempdir()) / "tofnav-fuzz-cache")
    parser.add_argument("--json", type=Path, default=None, help="write the JSON summary here")
    args = parser.parse_args(argv)
    started = time.monotonic()
    formats = list(dict.fromkeys(args.formats))
    cache = args.cache / f"frames{args.frames}"
    needs_mcap = ["mcap"] if {"calib-yaml", "config-toml"} & set(formats) else []  # they run on the MCAP
    built = build_cache(cache, args.frames, list(dict.fromkeys([*formats, *needs_mcap])))
    inputs = {fmt: built[fmt] for fmt in formats}
    helpers = {**inputs, "mcap": built.get("mcap", cache / "rec.mcap")}
    oracle = Oracle(inputs)
    rng = random.Random(args.seed)
    cases: list[Case] = []
    with tempfile.TemporaryDirectory(prefix="tofnav-fuzz-") as scratch:
        while time.monotonic() - started < args.seconds and (not args.cases or len(cases) < args.cases):
            case = plan_case(len(cases), rng, inputs, args.commands)
            run_case(case, helpers, oracle, Path(scratch), args.timeout, rng)
            shutil.rmtree(Path(scratch) / f"case{case.number}", ignore_errors=True)
            cases.append(case)
            print(
                f"{case.number:4d} {case.fmt:13s} {case.mutation} {case.target}@{case.at} "
                f"{' '.join(case.command[:2])}{' --strict' if case.strict else ''}: {case.verdict} "
                f"(exit {case.exit_code}, {case.seconds:.1f} s) {case.detail[:160]}",
                file=sys.stderr,
            )
    summary = summarize(cases, args, time.monotonic() - started)
    print(table(cases))
    text = json.dumps(summary, indent=2)
    if args.json:
        args.json.write_text(text + "\n")
    else:
        print(text)
    return 1 if any(summary[k] for k in ("tracebacks", "hangs", "changed_user_files", "cut_mismatches")) else 0


if __name__ == "__main__":
    sys.exit(main())

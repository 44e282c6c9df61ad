"""Digests of the chain's outputs on small synthetic recordings, pinned in tests/data/chain_digests.json.

The stored digests were computed from the chain as it was before its stages were re-sliced, so the test
shows that the outputs are still byte-identical. Since then they were regenerated only for intended
changes, each naming what changed: the run stopped copying the input frames by default and
``/tofnav/filtered`` kept only x y z and a uint8 label; the hole detector learnt saturated pixels and
far runs (the hole scene's costmap, holes and CSV); the far test's rays learnt to mark the cells they
passed over below the ground (the hole scene's costmap, holes and CSV again); the jump-edge filter
learnt to keep surfaces at grazing incidence (``jump_edge.smooth_tolerance``: more pixels reach the
classification, so the filtered cloud, traversable points, costmaps, hole markers and CSV of both
scenes changed, and the hole scene's obstacles with knn and open3d); the far rays learnt to stop at the far
wall by the share of rays that reached a cell, with 2 rays a cell and half a std before the return (the
hole scene's costmap, holes and CSV with every method). Every other digest is still that
of before the re-slicing.

The bytes of a float computation depend on the machine and the numeric libraries (the vector width
numpy's and LLVM's math take, the version of numpy and numba): the same tree renders other bytes on
another CPU. The file therefore holds one reference set per numeric environment, each the digests of
the two synthetic inputs and of every run on them; the input digests say which set a machine's runs
are held to; on a machine whose inputs match no set the tests are skipped, saying so. A set is added
only from a tree whose outputs match an existing set on that set's machine, so that every set pins the
same chain. On a machine whose inputs match no set, from such a tree (or for an intended change of the
outputs, after which the sets of other machines are dropped):

    PYTHONPATH=$PWD python -m tests.chain.output_digests tests/data/chain_digests.json [--replace]
"""

from __future__ import annotations

import csv
import hashlib
import json
import sys
import tempfile
from pathlib import Path
from typing import Any

from mcap.reader import make_reader

from tofnav_cli.app.process import process_recording
from tofnav_cli.config import Config
from tofnav_cli.io.reader import open_recording
from tofnav_cli.synth.generate import synthesize

DIGESTS = Path(__file__).resolve().parents[1] / "data" / "chain_digests.json"
SCENES = ("courtyard", "hole")
METHODS = ("grid", "knn", "open3d")
FRAMES, SEED = 12, 1


def message_digests(path: Path) -> dict[str, Any]:
    """Per topic: the message count and a SHA-256 over each message's log time and bytes, in log order."""
    hashes: dict[str, Any] = {}
    counts: dict[str, int] = {}
    with path.open("rb") as handle:
        for _, channel, message in make_reader(handle).iter_messages(log_time_order=True):
            h = hashes.setdefault(channel.topic, hashlib.sha256())
            h.update(message.log_time.to_bytes(8, "little"))
            h.update(hashlib.sha256(message.data).digest())
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    return {topic: {"messages": counts[topic], "sha256": hashes[topic].hexdigest()} for topic in sorted(hashes)}


def csv_digest(path: Path) -> str:
    """SHA-256 of the per-frame CSV without its timing columns (ms_*)."""
    with path.open(newline="") as handle:
        rows = list(csv.reader(handle))
    keep = [i for i, name in enumerate(rows[0]) if not name.startswith("ms_")]
    text = "\n".join(",".join(row[i] for i in keep) for row in rows)
    return hashlib.sha256(text.encode()).hexdigest()


def synthesize_scene(scene: str, directory: Path) -> Path:
    path = directory / f"{scene}.mcap"
    synthesize(scene, path, frames=FRAMES, seed=SEED, config=Config())
    return path


def run_digests(recording: Path, method: str, directory: Path) -> dict[str, Any]:
    config = Config()
    config.normals.method = method
    output, rows = directory / f"{recording.stem}-{method}.mcap", directory / f"{recording.stem}-{method}.csv"
    with open_recording(recording) as opened:
        process_recording(opened, output, config, csv_path=rows)
    return {"topics": message_digests(output), "csv": csv_digest(rows)}


def all_digests() -> dict[str, Any]:
    """This machine's reference set: the digests of the two inputs and of every run on them."""
    out: dict[str, Any] = {"inputs": {}, "runs": {}}
    with tempfile.TemporaryDirectory() as tmp:
        directory = Path(tmp)
        for scene in SCENES:
            recording = synthesize_scene(scene, directory)
            out["inputs"][scene] = message_digests(recording)
            for method in METHODS:
                out["runs"][f"{scene}-{method}"] = run_digests(recording, method, directory)
    return out


def reference_for(stored: dict[str, Any], inputs: dict[str, Any]) -> dict[str, Any] | None:
    """The stored set whose input digests are these, or None."""
    return next((ref for ref in stored["references"] if ref["inputs"] == inputs), None)


def updated(stored: dict[str, Any] | None, ours: dict[str, Any], replace: bool) -> dict[str, Any]:
    """The file with this machine's set in place of any set for the same inputs (alone with ``replace``)."""
    kept = [] if stored is None or replace else [r for r in stored["references"] if r["inputs"] != ours["inputs"]]
    return {"frames": FRAMES, "seed": SEED, "references": [*kept, ours]}


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if a != "--replace"]
    target = Path(args[0]) if args else DIGESTS
    previous = json.loads(target.read_text()) if target.exists() else None
    result = updated(previous, all_digests(), "--replace" in sys.argv)
    target.write_text(json.dumps(result, indent=1, sort_keys=True) + "\n")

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
of before the re-slicing. Regenerate them only for an intended change of the outputs, from the tree
whose outputs are the reference:

    PYTHONPATH=$PWD python -m tests.chain.output_digests tests/data/chain_digests.json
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
    out: dict[str, Any] = {"frames": FRAMES, "seed": SEED, "inputs": {}, "runs": {}}
    with tempfile.TemporaryDirectory() as tmp:
        directory = Path(tmp)
        for scene in SCENES:
            recording = synthesize_scene(scene, directory)
            out["inputs"][scene] = message_digests(recording)
            for method in METHODS:
                out["runs"][f"{scene}-{method}"] = run_digests(recording, method, directory)
    return out


if __name__ == "__main__":
    target = Path(sys.argv[1]) if len(sys.argv) > 1 else DIGESTS
    target.write_text(json.dumps(all_digests(), indent=1, sort_keys=True) + "\n")

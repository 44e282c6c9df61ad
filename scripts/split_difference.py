"""How a run in time windows (``--split``) differs from the serial run of the same recording.

Synthesizes the courtyard (or takes a recording), runs it serially and split into windows of
``--split`` seconds for each warm-up of ``--warmups``, and reports per topic the messages whose bytes
differ, and for the differing messages the size of the difference: costmap cells of another value
(and cells lethal in one run only) against all cells of all costmaps, obstacle points and labels of /tofnav/filtered.

    python scripts/split_difference.py [--frames 300] [--split 5] [--warmups 0,2,5,10] [--recording R]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tofnav_cli.app.batch import Task, run_batch  # noqa: E402 (the repository root first)
from tofnav_cli.config import Config, load_config  # noqa: E402


def decoded(path: Path) -> dict[tuple[str, int], Any]:
    """(topic, log time) -> (bytes, decoded message) of an MCAP."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    out = {}
    with path.open("rb") as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        for _, channel, message, ros in reader.iter_decoded_messages():
            out[(channel.topic, message.log_time)] = (bytes(message.data), ros)
    return out


def difference(serial: Path, split: Path) -> dict[str, Any]:
    """Per topic: messages in each, messages that differ, and the sizes of the differences."""
    a, b = decoded(serial), decoded(split)
    missing = sorted(set(a) ^ set(b))
    per_topic: Counter[str] = Counter(topic for topic, _ in a)
    differing: Counter[str] = Counter()
    costmap_cells = lethal_cells = total_cells = lethal_serial = 0
    label_pixels = points = 0
    for key in sorted(set(a) & set(b)):
        (raw_a, msg_a), (raw_b, msg_b) = a[key], b[key]
        if key[0] == "/tofnav/costmap":
            total_cells += len(msg_a.data)
            lethal_serial += int((np.asarray(msg_a.data, np.int8) == 100).sum())
        if raw_a == raw_b:
            continue
        topic = key[0]
        differing[topic] += 1
        if topic == "/tofnav/costmap":
            da, db = np.asarray(msg_a.data, np.int8), np.asarray(msg_b.data, np.int8)
            if da.shape == db.shape:
                costmap_cells += int((da != db).sum())
                lethal_cells += int(((da == 100) != (db == 100)).sum())
        elif topic == "/tofnav/obstacles":
            points += abs(int(msg_a.width) * int(msg_a.height) - int(msg_b.width) * int(msg_b.height))
        elif topic == "/tofnav/filtered":
            label_pixels += _label_difference(msg_a, msg_b)
    return {
        "missing_or_extra": missing,
        "messages": dict(per_topic),
        "differing": dict(differing),
        "costmap_cells_differing": costmap_cells,
        "costmap_lethal_cells_differing": lethal_cells,
        "costmap_cells_in_all_costmaps": total_cells,
        "costmap_lethal_cells_serial": lethal_serial,
        "obstacle_points_differing": points,
        "filtered_label_pixels_differing": label_pixels,
    }


def _label_difference(a: Any, b: Any) -> int:
    from tofnav_cli.evaluation.run_file import cloud_labels

    la, lb = cloud_labels(a), cloud_labels(b)
    if la is None or lb is None or la.shape != lb.shape:
        return 0
    return int((la != lb).sum())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=300)
    parser.add_argument("--split", type=float, default=5.0)
    parser.add_argument("--warmups", default="0,2,5,10")
    parser.add_argument("--recording", type=Path)
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="tofnav-split-") as tmp:
        folder = Path(tmp)
        recording = args.recording
        if recording is None:
            from tofnav_cli.synth.generate import synthesize

            recording = folder / "courtyard.mcap"
            synthesize("courtyard", recording, frames=args.frames, config=Config())
        config = load_config(None)

        def task(name: str, **extra: Any) -> Task:
            out = folder / name
            return Task(recording, out / "run.mcap", "bag", None, out / "run.csv", None, config, None, None, **extra)

        serial = task("serial")
        print(f"load average {' '.join(f'{v:.2f}' for v in os.getloadavg())}; {recording}")
        assert "error" not in run_batch([serial], jobs=1)[0]
        for warmup in (float(w) for w in args.warmups.split(",")):
            split = task(f"split-{warmup:g}", split_s=args.split, split_warmup_s=warmup)
            summary = run_batch([split], jobs=args.jobs)[0]
            assert "error" not in summary, summary
            found = difference(serial.output, split.output)
            print(f"--split {args.split:g}, warm-up {warmup:g} s, windows {summary['split']['frames']}")
            for key, value in found.items():
                print(f"  {key}: {value}")


if __name__ == "__main__":
    main()

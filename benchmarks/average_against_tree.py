"""The temporal average filter of this tree against the same file of another tree (an older commit, via
``git archive``), in one process, frame by frame alternately, on the same courtyard frames; the outputs
are compared bit for bit.

Per frame (after the amplitude filter, as the chain gives them to the filter), both filters get the
same points, validity, pose and amplitude; the first ``--warm`` frames fill the buffers and are not
timed. Wall and CPU milliseconds (all threads) per frame; set ``NUMBA_NUM_THREADS=1`` for one thread.

    python benchmarks/average_against_tree.py --before-tree /tmp/avg-before --recording court300.mcap
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import sys
import time
from pathlib import Path
from types import ModuleType

import numpy as np

import tofnav_cli.chain.average as this_tree
from tofnav_cli.chain import filters
from tofnav_cli.chain.pipeline import frame_transforms
from tofnav_cli.chain.stages import temporal_average
from tofnav_cli.config import Config
from tofnav_cli.io.reader import open_recording


def load_other(tree: Path) -> ModuleType:
    """``tofnav_cli/chain/average.py`` of ``tree`` as a module of its own (its kernels cached beside it)."""
    path = tree / "tofnav_cli" / "chain" / "average.py"
    spec = importlib.util.spec_from_file_location("average_before", path)
    if spec is None or spec.loader is None:
        raise SystemExit(f"{path}: not a Python file")
    module = importlib.util.module_from_spec(spec)
    sys.modules["average_before"] = module
    spec.loader.exec_module(module)
    return module


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--before-tree", type=Path, required=True)
    parser.add_argument("--recording", type=Path, required=True)
    parser.add_argument("--frames", type=int, default=60)
    parser.add_argument("--warm", type=int, default=10)
    args = parser.parse_args()
    cfg = Config()
    before = load_other(args.before_tree)
    a = cfg.average_filter
    other = before.TemporalAverage(
        a.buffer_frames,
        a.max_disagreement_m,
        a.min_frames,
        noise_scale=a.noise_scale,
        noise_floor_m=a.noise_floor_m,
        noise_sigmas=a.noise_sigmas,
        systematic_m=a.systematic_m,
    )
    ours: this_tree.TemporalAverage = temporal_average(a)
    filters_by_tree = {"before": other, "this tree": ours}
    wall: dict[str, list[float]] = {name: [] for name in filters_by_tree}
    cpu: dict[str, list[float]] = {name: [] for name in filters_by_tree}
    with open_recording(args.recording) as rec:
        tf = rec.transforms()
        camera = rec.camera
        assert camera is not None
        for i, frame in enumerate(rec.frames(max_frames=args.frames + args.warm)):
            base_from_cam, odom_from_base = frame_transforms(tf, frame, cfg)
            valid = frame.valid & np.isfinite(frame.points).all(axis=-1)
            valid = filters.amplitude_filter(valid, frame.amplitude, cfg.amplitude_filter.threshold)
            points = frame.points.astype(np.float32)
            order = list(filters_by_tree.items())
            outputs = {}
            for name, average in order if i % 2 == 0 else order[::-1]:
                started_cpu, started = time.process_time(), time.perf_counter()
                outputs[name] = average.apply(points, valid, odom_from_base @ base_from_cam, camera, frame.amplitude)
                if i >= args.warm:
                    wall[name].append((time.perf_counter() - started) * 1e3)
                    cpu[name].append((time.process_time() - started_cpu) * 1e3)
            (p0, k0), (p1, k1) = outputs.values()
            if not (np.array_equal(k0, k1) and p0.tobytes() == p1.tobytes()):
                raise SystemExit(f"frame {i}: the two trees' outputs differ")
    threads = os.environ.get("NUMBA_NUM_THREADS", "all")
    print(f"{len(wall['before'])} frames after {args.warm}, threads: {threads}, outputs bit-identical")
    print("| tree | wall ms per frame (median) | CPU ms per frame (mean) |")
    print("|---|---|---|")
    for name in filters_by_tree:
        print(f"| {name} | {np.median(wall[name]):.2f} | {np.mean(cpu[name]):.2f} |")
    print(f"load average: {' '.join(Path('/proc/loadavg').read_text().split()[:3])}")


if __name__ == "__main__":
    main()

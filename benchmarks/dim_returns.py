"""CPU time of the dim-return rule (the ``dim_obstacles`` stage), whole-image numpy against compiled.

The rule as first written ran whole-image operations (the pass-through kernel over every pixel, the
noise image, the vertical shares, a range image for the jump test, a box filter); it now runs one
compiled pass over the removed returns. Both on the recording's frames, in one process, alternating,
best of 3, each result asserted equal:

    python benchmarks/dim_returns.py RECORDING.mcap [--frames 100]
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from tofnav_cli.chain import filters
from tofnav_cli.chain.dim_returns import DimRule, dim_obstacle_evidence, dim_rule
from tofnav_cli.chain.dim_returns_reference import whole_image_rule as whole_image
from tofnav_cli.chain.pipeline import frame_transforms
from tofnav_cli.config import Config
from tofnav_cli.io.reader import open_recording

Inputs = tuple[Any, Any, Any, Any, Any]


def compiled(valid: Any, returned: Any, points: Any, amplitude: Any, b2c: Any, rule: DimRule) -> Any:
    return dim_obstacle_evidence(valid, returned, points, amplitude, b2c, rule).mask


def best_of(run: Callable[[], None], repeat: int = 3) -> float:
    best = np.inf
    for _ in range(repeat):
        c0 = time.process_time()
        run()
        best = min(best, time.process_time() - c0)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("recording", type=Path)
    parser.add_argument("--frames", type=int, default=100)
    args = parser.parse_args()
    config = Config()
    rule = dim_rule(config.traversability, config.average_filter, config.pass_through, config.jump_edge.min_jump_m)
    rec = open_recording(args.recording)
    tf = rec.transforms()
    inputs: list[Inputs] = []
    removed = 0
    for frame in rec.frames(max_frames=args.frames):
        b2c, _ = frame_transforms(tf, frame, config)
        returned = filters.amplitude_filter(frame.valid, frame.amplitude, config.amplitude_filter.threshold)
        inputs.append((frame.valid, returned, np.asarray(frame.points, np.float32), frame.amplitude, b2c))
        removed += int((frame.valid & ~returned).sum())
    found = 0
    for x in inputs:
        want, got = whole_image(*x, rule), compiled(*x, rule)
        assert np.array_equal(want, got)
        found += int(got.sum())
    pixels = sum(x[0].size for x in inputs)
    print(f"{len(inputs)} frames: {removed / pixels:.1%} of the pixels removed by the amplitude filter, {found} found")
    for label, rule_of in (("whole-image numpy (before)", whole_image), ("compiled, removed returns only", compiled)):
        seconds = best_of(lambda f=rule_of: [f(*x, rule) for x in inputs] and None)
        print(f"{label}: {seconds / len(inputs) * 1e3:.2f} ms CPU per frame")


if __name__ == "__main__":
    main()

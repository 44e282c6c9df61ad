"""Speed and memory of synthesizing the courtyard: frames/s and the peak resident memory.

Every case runs in a fresh process (the peak resident set size of a process only grows). Cases:
rendering only with sub-pixel rays at depth edges (what tofnav does) against the baseline of sub-pixel
rays for every pixel; rendering + writing an MCAP for 200 and for 1,000 frames (the memory must not
grow with the frame count).

    python benchmarks/synth.py [--frames 1000]
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def child(case: str, frames: int) -> dict[str, float]:
    sys.path.insert(0, str(ROOT))
    from tofnav_cli.config import Config
    from tofnav_cli.synth.generate import Synthesizer, synthesize
    from tofnav_cli.synth.scenes import load_scene

    scene = load_scene("courtyard", Config())
    if case.startswith("render"):
        synth = Synthesizer(scene, Config(), frames, scene.rate_hz, 0, supersample_all=case == "render-all")
        next(synth.frames_iter())  # compile and warm up outside the clock
        start = time.perf_counter()
        for _ in synth.frames_iter():
            pass
        seconds = time.perf_counter() - start
    else:
        with tempfile.TemporaryDirectory() as tmp:
            start = time.perf_counter()
            synthesize(scene, str(Path(tmp) / "courtyard.mcap"), frames=frames, config=Config())
            seconds = time.perf_counter() - start
            size = (Path(tmp) / "courtyard.mcap").stat().st_size
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    out = {"seconds": seconds, "fps": frames / seconds, "peak_mb": peak_mb}
    if not case.startswith("render"):
        out["mcap_mb"] = size / 1e6
    return out


def run(case: str, frames: int) -> dict[str, float]:
    done = subprocess.run(
        [sys.executable, __file__, "--child", case, "--frames", str(frames)],
        check=True,
        capture_output=True,
        text=True,
    )
    result: dict[str, float] = json.loads(done.stdout.strip().splitlines()[-1])
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=1000)
    parser.add_argument("--child", default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        print(json.dumps(child(args.child, args.frames)))
        return
    cases = [
        ("render-all", 200, "render, sub-pixel rays at every pixel (baseline)"),
        ("render-edges", 200, "render, sub-pixel rays at depth edges"),
        ("write", 200, "render + write MCAP + truth"),
        ("write", args.frames, "render + write MCAP + truth"),
    ]
    print(f"{'case':<50} {'frames':>6} {'seconds':>8} {'frames/s':>9} {'peak MB':>8} {'MCAP MB':>8}")
    for case, frames, label in cases:
        r = run(case, frames)
        mcap = f"{r['mcap_mb']:8.0f}" if "mcap_mb" in r else f"{'-':>8}"
        print(f"{label:<50} {frames:>6} {r['seconds']:8.1f} {r['fps']:9.1f} {r['peak_mb']:8.0f} {mcap}")


if __name__ == "__main__":
    main()

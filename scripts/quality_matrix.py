"""The quality matrix: detection quality over artifact x level x mounting x input kind (docs/quality.md).

Usage: python scripts/quality_matrix.py OUT_DIR [--seeds report|tune|N ...] [--quick] [--full]
       [--artifacts NAME ...] [--mountings thesis high low] [--kinds depth cloud raw]
       [--methods grid grid-noise knn open3d] [--frames N] [--flat-frames N] [--markdown FILE]

Every cell synthesizes, for each seed, the random layout of the seed (``tofnav datasets synth random``)
and the same drive over flat ground with the cell's artifacts, mounting and input kind; runs
``tofnav process`` with each chain (``normals.method``: grid, the default; grid-noise, the same with
the threshold derived from the range noise, ``amplitude_filter.mode = "noise"``; knn, the thesis order;
open3d, the naive Open3D chain) and scores it with ``tofnav evaluate``, through the same functions
as the commands. Counts are pooled over the seeds: obstacle-cell precision and recall, hole-cell
recall, and the frames with a hole on flat ground. The table goes to stdout (and ``--markdown``); the
per-run scores are kept in OUT_DIR/scores/ and the recordings in OUT_DIR/recordings/, both reused when
the script runs again.

Seeds: the detectors are tuned on seeds 0-9 (``--seeds tune``) only; the figures are reported on seeds
100-119 (``--seeds report``, the default), which nobody tunes on. Cells: by default one axis at a time
(every artifact level with the thesis mounting and depth images; every mounting x input kind without
artifacts); ``--full`` takes the whole product. ``--quick``: one report seed, 30 frames (10 on flat ground), each
artifact at its highest level only.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # this tree's tofnav_cli

from tofnav_cli.app.process import process_recording
from tofnav_cli.config import Config, TransformConfig, load_config
from tofnav_cli.evaluation.run_file import evaluate_run
from tofnav_cli.io.reader import open_recording
from tofnav_cli.io.truth_layout import truth_dir_for
from tofnav_cli.synth.generate import synthesize, vary_scene
from tofnav_cli.synth.layouts import random_scene

TUNE_SEEDS = list(range(0, 10))
REPORT_SEEDS = list(range(100, 120))
METHODS = ("grid", "grid-noise", "knn", "open3d")  # grid-noise: the grid chain, amplitude_filter.mode "noise"
MOUNTINGS = ("thesis", "high", "low")
KINDS = ("depth", "cloud", "raw")  # depth images (MCAP), organized cloud (MCAP), raw phase capture
TARGETS = {"f1": 0.95, "hole_recall": 0.9, "false_hole_rate": 0.01}


@dataclass(frozen=True)
class Level:
    name: str
    artifacts: dict[str, Any] = field(default_factory=dict)
    speed_mps: float | None = None
    rate_hz: float | None = None


# artifact -> its levels, lowest first (the last is its highest level)
ARTIFACTS: dict[str, list[Level]] = {
    "none": [Level("CamCube model")],
    "noise": [
        Level("inverse, 1 cm at A 1000", {"noise_law": "inverse", "noise_m": 0.01}),
        Level("inverse_sqrt, 2 cm at A 1000", {"noise_law": "inverse_sqrt", "noise_m": 0.02}),
        Level("constant 2 cm", {"noise_law": "constant", "noise_m": 0.02}),
        Level("inverse, 3 cm at A 1000", {"noise_law": "inverse", "noise_m": 0.03}),
    ],
    "wiggle": [
        Level("1.2 cm, period 1.87 m", {"wiggle_amplitude_m": 0.012, "wiggle_period_m": 1.87}),
        Level("3 cm, period 1 m", {"wiggle_amplitude_m": 0.03, "wiggle_period_m": 1.0}),
        Level("3 cm, period 0.5 m", {"wiggle_amplitude_m": 0.03, "wiggle_period_m": 0.5}),
    ],
    "flying": [
        Level("rows, 50 %", {"flying_fraction": 0.5, "flying_axis": "rows"}),
        Level("columns, 50 %", {"flying_fraction": 0.5, "flying_axis": "columns"}),
        Level("rows and columns, 100 %", {"flying_fraction": 1.0, "flying_axis": "both"}),
    ],
    "outliers": [
        Level("0.2 %, 0.3 .. 1.5 r", {"outlier_fraction": 0.002}),
        Level("1 %, 0.3 .. 1.5 r", {"outlier_fraction": 0.01}),
    ],
    "multipath": [
        Level("2 cm, reach 0.5 m", {"multipath_m": 0.02}),
        Level("6 cm, reach 0.8 m", {"multipath_m": 0.06, "multipath_reach_m": 0.8}),
    ],
    "saturation": [
        Level("below 0.5 m", {"saturation_range_m": 0.5}),
        Level("below 1.0 m", {"saturation_range_m": 1.0}),
    ],
    "amplitude": [
        Level("3x", {"amplitude_scale": 3.0}),
        Level("10x", {"amplitude_scale": 10.0}),
        Level("0.3x", {"amplitude_scale": 0.3}),
        Level("0.1x", {"amplitude_scale": 0.1}),
    ],
    "speed": [
        Level("0.1 m/s, 10 Hz", speed_mps=0.1, rate_hz=10.0),
        Level("1 m/s, 10 Hz", speed_mps=1.0, rate_hz=10.0),
        Level("1 m/s, 40 Hz", speed_mps=1.0, rate_hz=40.0),
    ],
    "other ToF": [
        Level(
            "inverse noise, 1.2 cm wiggle, flying rows 0.15 m, 0.2 % outliers",
            {
                "noise_law": "inverse",
                "noise_m": 0.01,
                "wiggle_amplitude_m": 0.012,
                "wiggle_period_m": 1.87,
                "flying_fraction": 1.0,
                "flying_axis": "rows",
                "outlier_fraction": 0.002,
            },
        )
    ],
}


def _highest() -> Level:
    """Every sensor artifact at its highest level together (the flat-ground target's condition)."""
    merged: dict[str, Any] = {}
    for name in ("noise", "wiggle", "flying", "outliers", "multipath", "saturation"):
        merged.update(ARTIFACTS[name][-1].artifacts)
    return Level("every artifact at its highest level", merged)


ARTIFACTS["all"] = [_highest()]


@dataclass(frozen=True)
class Cell:
    artifact: str
    level: Level
    mounting: str
    kind: str

    @property
    def key(self) -> str:
        text = f"{self.artifact}-{self.level.name}-{self.mounting}-{self.kind}"
        return "".join(c if c.isalnum() or c in "-." else "_" for c in text)


def cells(artifacts: list[str], mountings: list[str], kinds: list[str], full: bool, top_only: bool) -> list[Cell]:
    """The cells of the matrix: one axis at a time, or (``full``) the whole product."""
    out: list[Cell] = []
    for name in artifacts:
        levels = ARTIFACTS[name][-1:] if top_only else ARTIFACTS[name]
        for level in levels:
            for mounting in mountings if full else mountings[:1]:
                for kind in kinds if full else kinds[:1]:
                    if not (kind == "raw" and level.speed_mps is not None):
                        out.append(Cell(name, level, mounting, kind))
    if not full:
        base = ARTIFACTS["none"][0]
        out += [Cell("none", base, m, k) for m in mountings for k in kinds if (m, k) != (mountings[0], kinds[0])]
    return out


def _config(method: str, tf_chain: list[TransformConfig] | None = None) -> Config:
    """The default chain with ``normals.method``; a raw capture's mounting (no /tf_static) from the cell."""
    config = load_config(None)
    chain, _, mode = method.partition("-")
    config.normals.method = chain
    if mode:
        config.amplitude_filter.mode = mode
    if tf_chain is not None:
        config.frames.tf_chain = tf_chain
    return config


def synth_cell(
    cell: Cell, seed: int, directory: Path, frames: int, flat: bool
) -> tuple[Path, Path, list[TransformConfig]]:
    """The recording of one cell and seed (the flat-ground twin when ``flat``), its truth, its TF chain."""
    scene = random_scene(seed, Config())
    if flat:
        scene = dataclasses.replace(scene, objects=[], name=f"{scene.name}-flat")
    if cell.kind == "raw":
        # a raw capture carries no odometry: the robot stands at the start of the path
        scene = dataclasses.replace(scene, waypoints=[])
    scene = vary_scene(scene, cell.level.artifacts, cell.mounting, cell.level.speed_mps)
    name = f"{cell.key}-{seed}-{frames}f{'-flat' if flat else ''}"
    out = directory / (name if cell.kind == "raw" else f"{name}.mcap")
    if out.exists() and truth_dir_for(out).is_dir():  # rendered by an earlier run of the script: same bytes
        return out, truth_dir_for(out), scene.tf_chain
    result = synthesize(
        scene,
        out,
        fmt="camcube" if cell.kind == "raw" else "mcap",
        raw_phase=cell.kind == "raw",
        kind="cloud" if cell.kind == "cloud" else "depth",
        frames=frames,
        rate_hz=cell.level.rate_hz,
        seed=seed,
        config=Config(),
    )
    return result.path, result.truth_dir, scene.tf_chain


def score(
    recording: Path, truth: Path, method: str, directory: Path, tf_chain: list[TransformConfig] | None
) -> dict[str, Any]:
    run = directory / f"{recording.name}.{method}.{os.getpid()}.mcap"  # runs of the script side by side
    with open_recording(recording) as rec:
        process_recording(rec, run, _config(method, tf_chain))
    scores = evaluate_run(run, truth)
    run.unlink()
    keep = ("obstacle_cells", "hole_cells", "false_hole_frames", "frames_without_hole", "frames")
    return {k: scores[k] for k in keep}


def run_cell(cell: Cell, seed: int, work: Path, frames: int, flat_frames: int, methods: list[str]) -> dict[str, Any]:
    """Scores of every method on one cell and seed; cached in work/scores/."""
    cache = work / "scores" / f"{cell.key}-{seed}-{frames}-{flat_frames}.json"
    cached: dict[str, Any] = json.loads(cache.read_text()) if cache.exists() else {}
    if all(m in cached for m in methods):
        return cached
    recordings = work / "recordings"
    recordings.mkdir(parents=True, exist_ok=True)
    scene, scene_truth, chain = synth_cell(cell, seed, recordings, frames, flat=False)
    ground, ground_truth, _ = synth_cell(cell, seed, recordings, flat_frames, flat=True)
    # a raw capture holds no TF: the chain is told the mounting, as a user of a static camera would
    mounting = chain if cell.kind == "raw" else None
    for method in methods:
        if method in cached:
            continue
        started = time.perf_counter()
        cached[method] = {
            "scene": score(scene, scene_truth, method, recordings, mounting),
            "flat": score(ground, ground_truth, method, recordings, mounting),
        }
        print(f"  {cell.key} seed {seed} {method}: {time.perf_counter() - started:.0f} s", file=sys.stderr)
    cache.parent.mkdir(parents=True, exist_ok=True)
    cache.write_text(json.dumps(cached, indent=1, sort_keys=True))
    return cached


def pooled(runs: Iterable[dict[str, Any]], method: str) -> dict[str, float | None]:
    """Precision, recall, F1, hole-cell recall and flat-ground false-hole rate over the seeds."""
    det = tp = found = truth = holes_found = holes_truth = false_frames = clear_frames = 0
    for run in runs:
        scene, flat = run[method]["scene"], run[method]["flat"]
        ob = scene["obstacle_cells"]
        det, tp = det + ob["detected"], tp + ob["true_positive_detections"]
        found, truth = found + ob["found_truth"], truth + ob["truth"]
        holes_found += scene["hole_cells"]["found_truth"]
        holes_truth += scene["hole_cells"]["truth"]
        false_frames += flat["false_hole_frames"]
        clear_frames += flat["frames_without_hole"]
    precision = tp / det if det else (1.0 if truth == 0 else 0.0)
    recall = found / truth if truth else None
    f1 = None
    if recall is not None:
        f1 = 2 * precision * recall / (precision + recall) if precision + recall else 0.0
    return {
        "precision": precision,
        "recall": recall,
        "f1": f1,
        "hole_recall": holes_found / holes_truth if holes_truth else None,
        "false_hole_rate": false_frames / clear_frames if clear_frames else None,
        "false_hole_frames": false_frames,
        "clear_frames": clear_frames,
        "true_cells": truth,
        "true_hole_cells": holes_truth,
    }


def _num(value: float | None) -> str:
    return "-" if value is None else f"{value:.3f}"


def failures(s: dict[str, float | None]) -> list[str]:
    out = []
    if s["f1"] is not None and s["f1"] < TARGETS["f1"]:
        out.append("F1")
    if s["hole_recall"] is not None and s["hole_recall"] < TARGETS["hole_recall"]:
        out.append("holes")
    if s["false_hole_rate"] is not None and s["false_hole_rate"] > TARGETS["false_hole_rate"]:
        out.append("flat")
    return out


def markdown(rows: list[tuple[Cell, dict[str, dict[str, float | None]]]], methods: list[str]) -> str:
    head = "| artifact | level | mounting | input | obstacle P / R / F1 | hole-cell recall | false-hole frames, flat |"
    rule = "|---|---|---|---|---|---|---|"
    extra = [m for m in methods if m != "grid"]
    for method in extra:
        head += f" {method}: F1 / hole R / flat |"
        rule += "---|"
    head += " fails (grid) |"
    rule += "---|"
    lines = [head, rule]
    for cell, by_method in rows:
        g = by_method.get("grid")
        if g is not None:
            flat = f"{g['false_hole_frames']} / {g['clear_frames']}"
            prf = f"{_num(g['precision'])} / {_num(g['recall'])} / {_num(g['f1'])}"
            line = f"| {cell.artifact} | {cell.level.name} | {cell.mounting} | {cell.kind} | {prf} | "
            line += f"{_num(g['hole_recall'])} | {flat} |"
        else:
            line = f"| {cell.artifact} | {cell.level.name} | {cell.mounting} | {cell.kind} | | | |"
        for method in extra:
            s = by_method[method]
            line += f" {_num(s['f1'])} / {_num(s['hole_recall'])} / {s['false_hole_frames']} |"
        line += f" {', '.join(failures(g)) or 'none'} |" if g is not None else " |"
        lines.append(line)
    return "\n".join(lines)


def _seeds(values: list[str]) -> list[int]:
    out: list[int] = []
    for value in values:
        out += TUNE_SEEDS if value == "tune" else REPORT_SEEDS if value == "report" else [int(value)]
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("out", type=Path, help="work directory (recordings, cached scores)")
    parser.add_argument("--seeds", nargs="+", default=None, help="seeds, or 'tune' (0-9) / 'report' (100-119)")
    parser.add_argument("--artifacts", nargs="+", choices=list(ARTIFACTS), default=None)
    parser.add_argument("--mountings", nargs="+", choices=MOUNTINGS, default=list(MOUNTINGS))
    parser.add_argument("--kinds", nargs="+", choices=KINDS, default=list(KINDS))
    parser.add_argument("--methods", nargs="+", choices=METHODS, default=list(METHODS))
    parser.add_argument("--frames", type=int, default=None, help="frames of each layout recording (default 60)")
    parser.add_argument("--flat-frames", type=int, default=None, help="frames on flat ground (default 30)")
    parser.add_argument("--full", action="store_true", help="the whole product, not one axis at a time")
    parser.add_argument("--quick", action="store_true", help="one report seed, 30 frames, highest levels only")
    parser.add_argument("--markdown", type=Path, default=None, help="also write the table here")
    args = parser.parse_args(argv)
    seeds = _seeds(args.seeds) if args.seeds else (REPORT_SEEDS[:1] if args.quick else REPORT_SEEDS)
    frames = args.frames or (30 if args.quick else 60)
    flat_frames = args.flat_frames or (10 if args.quick else 30)
    names = args.artifacts or list(ARTIFACTS)
    matrix = cells(names, args.mountings, args.kinds, args.full, top_only=args.quick)
    print(f"{len(matrix)} cells x {len(seeds)} seeds x {len(args.methods)} methods", file=sys.stderr)
    rows = []
    for cell in matrix:
        runs = [run_cell(cell, seed, args.out, frames, flat_frames, args.methods) for seed in seeds]
        rows.append((cell, {m: pooled(runs, m) for m in args.methods}))
    seed_text = ", ".join(str(s) for s in seeds)
    table = markdown(rows, args.methods)
    text = f"seeds {seed_text}; {frames} frames per layout, {flat_frames} on flat ground\n\n{table}\n"
    print(text)
    if args.markdown:
        args.markdown.write_text(text, encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""The quality matrix: detection quality over artifact x level x mounting x input kind (docs/quality.md).

Usage: python scripts/quality_matrix.py OUT_DIR [--seeds report|tune|N ...] [--quick] [--full]
       [--artifacts NAME ...] [--mountings thesis high low] [--kinds depth cloud raw]
       [--methods grid grid-noise knn open3d] [--frames N] [--flat-frames N] [--jobs N]
       [--convergence] [--convergence-steps N ...] [--bootstrap N] [--markdown FILE] [--json FILE]
       [--config FILE]

Every cell synthesizes, for each seed, the random layout of the seed (``tofnav datasets synth random``)
and the same drive over flat ground with the cell's artifacts, mounting and input kind; runs
``tofnav process`` with each chain (``normals.method``: grid, the default; grid-noise, the same with
the threshold derived from the range noise, ``amplitude_filter.mode = "noise"``; knn, the thesis order;
open3d, the naive Open3D chain) and scores it with ``tofnav evaluate``, through the same functions
as the commands. Counts are pooled over the seeds: obstacle-cell precision and recall, recall over
the well-seen obstacle cells, hole-cell recall, and the frames with a hole on flat ground. For the
main chain, each cell also gives the spread of obstacle F1 and hole-cell recall over the seeds and a
95 % bootstrap interval (seeds drawn with replacement, counts pooled); ``--convergence`` adds the
pooled figures over the first 5, 10, 15, 20 seeds. The tables go to stdout (and ``--markdown``); the
per-run scores are kept in OUT_DIR/scores/ and the recordings in OUT_DIR/recordings/, both reused when
the script runs again. ``--config FILE`` runs every chain on that TOML over the defaults; its scores are
kept under the digest of the file, beside the defaults' ones.

The (cell, seed) runs go to ``--jobs`` workers (default: the cores) of the batch layer's dask cluster
(``tofnav_cli.app.batch.local_client``); ``--jobs 1`` runs them one after the other in this process.
Both give the same scores.

Seeds: the detectors are tuned on seeds 0-9 (``--seeds tune``) only; the figures are reported on seeds
100-119 (``--seeds report``, the default), which nobody tunes on. Cells: by default one axis at a time
(every artifact level with the thesis mounting and depth images; every mounting x input kind without
artifacts); ``--full`` takes the whole product. ``--quick``: one report seed, 30 frames (10 on flat ground), each
artifact at its highest level only.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import math
import os
import sys
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # this tree's tofnav_cli

from tofnav_cli.app.process import process_recording
from tofnav_cli.config import Config, TransformConfig, load_config
from tofnav_cli.evaluation.run_file import evaluate_run
from tofnav_cli.io.reader import open_recording
from tofnav_cli.io.truth_layout import truth_dir_for
from tofnav_cli.synth.generate import synthesize, vary_scene
from tofnav_cli.synth.layouts import random_scene

TREE = str(Path(__file__).resolve().parents[1])
TUNE_SEEDS = list(range(0, 10))
REPORT_SEEDS = list(range(100, 120))
METHODS = ("grid", "grid-noise", "knn", "open3d")  # grid-noise: the grid chain, amplitude_filter.mode "noise"
MOUNTINGS = ("thesis", "high", "low")
KINDS = ("depth", "cloud", "raw")  # depth images (MCAP), organized cloud (MCAP), raw phase capture
TARGETS = {"f1": 0.95, "hole_recall": 0.9, "false_hole_rate": 0.01}
BOOTSTRAP_DRAWS = 2000  # resamples of the seeds for the 95 % interval
BOOTSTRAP_SEED = 0  # the draws are the same on every run: the interval moves only with the scores
CONVERGENCE_STEPS = (5, 10, 15, 20)  # pooled over the first N seeds
# what a run's scores keep (the cache's format; a file without a key reads as "not measured")
KEPT = (
    "obstacle_cells",
    "obstacle_cells_well_seen",
    "hole_cells",
    "false_hole_frames",
    "frames_without_hole",
    "frames",
)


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


def _config(method: str, tf_chain: list[TransformConfig] | None = None, base: Path | None = None) -> Config:
    """The chain of ``base`` (a TOML over the defaults; the defaults when None) with ``normals.method``;
    a raw capture's mounting (no /tf_static) from the cell."""
    config = load_config(base)
    chain, _, mode = method.partition("-")
    config.normals.method = chain
    if mode:
        config.amplitude_filter.mode = mode
    if tf_chain is not None:
        config.frames.tf_chain = tf_chain
    return config


def synth_cell(
    cell: Cell, seed: int, directory: Path, frames: int, flat: bool, render: Config | None = None
) -> tuple[Path, Path, list[TransformConfig]]:
    """The recording of one cell and seed (the flat-ground twin when ``flat``), its truth, its TF chain.

    ``render``: the configuration the recording is rendered with (default the thesis camera).
    """
    render = render or Config()
    scene = random_scene(seed, render)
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
        config=render,
    )
    return result.path, result.truth_dir, scene.tf_chain


def score(
    recording: Path,
    truth: Path,
    method: str,
    directory: Path,
    tf_chain: list[TransformConfig] | None,
    base: Path | None = None,
) -> dict[str, Any]:
    run = directory / f"{recording.name}.{method}.{os.getpid()}.mcap"  # runs of the script side by side
    with open_recording(recording) as rec:
        process_recording(rec, run, _config(method, tf_chain, base))
    scores = evaluate_run(run, truth)
    run.unlink()
    return {k: scores[k] for k in KEPT}


def cache_path(work: Path, cell: Cell, seed: int, frames: int, flat_frames: int, base: Path | None = None) -> Path:
    """Scores of a configuration file are kept apart, under the digest of its bytes."""
    tag = "" if base is None else "-" + hashlib.sha256(base.read_bytes()).hexdigest()[:12]
    return work / "scores" / f"{cell.key}-{seed}-{frames}-{flat_frames}{tag}.json"


def read_cache(path: Path) -> dict[str, Any]:
    """The scores kept for a cell and seed ({} when none, or while another run is writing the file)."""
    try:
        cached: dict[str, Any] = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    return cached


def write_cache(path: Path, scores: dict[str, Any]) -> None:
    """Into place at once: a run of the script beside this one never reads half a file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(scores, indent=1, sort_keys=True), encoding="utf-8")
    tmp.replace(path)


def run_cell(
    cell: Cell,
    seed: int,
    work: Path,
    frames: int,
    flat_frames: int,
    methods: list[str],
    render: Config | None = None,
    base: Path | None = None,
) -> dict[str, Any]:
    """Scores of every method on one cell and seed (the chain of ``base``); cached in work/scores/."""
    cache = cache_path(work, cell, seed, frames, flat_frames, base)
    cached = read_cache(cache)
    if all(m in cached for m in methods):
        return cached
    recordings = work / "recordings"
    recordings.mkdir(parents=True, exist_ok=True)
    scene, scene_truth, chain = synth_cell(cell, seed, recordings, frames, flat=False, render=render)
    ground, ground_truth, _ = synth_cell(cell, seed, recordings, flat_frames, flat=True, render=render)
    # a raw capture holds no TF: the chain is told the mounting, as a user of a static camera would
    mounting = chain if cell.kind == "raw" else None
    for method in methods:
        if method in cached:
            continue
        started = time.perf_counter()
        cached[method] = {
            "scene": score(scene, scene_truth, method, recordings, mounting, base),
            "flat": score(ground, ground_truth, method, recordings, mounting, base),
        }
        print(f"  {cell.key} seed {seed} {method}: {time.perf_counter() - started:.0f} s", file=sys.stderr)
    write_cache(cache, cached)
    return cached


Unit = tuple[Cell, int]  # a cell and a seed: what one worker runs


def run_units(
    units: list[Unit],
    work: Path,
    frames: int,
    flat_frames: int,
    methods: list[str],
    jobs: int,
    base: Path | None = None,
) -> dict[tuple[str, int], dict[str, Any]]:
    """Scores of every (cell, seed), by ``(cell.key, seed)``: cached ones read here, the others run one
    after the other (``jobs`` 1) or on the batch layer's local dask cluster."""
    out: dict[tuple[str, int], dict[str, Any]] = {}
    todo: list[Unit] = []
    for cell, seed in units:
        cached = read_cache(cache_path(work, cell, seed, frames, flat_frames, base))
        if all(m in cached for m in methods):
            out[(cell.key, seed)] = cached
        else:
            todo.append((cell, seed))
    workers = min(jobs, len(todo))
    print(f"{len(units) - len(todo)} runs cached, {len(todo)} to run on {max(workers, 1)} worker(s)", file=sys.stderr)
    if workers <= 1:
        for cell, seed in todo:
            out[(cell.key, seed)] = run_cell(cell, seed, work, frames, flat_frames, methods, base=base)
        return out
    import distributed

    from tofnav_cli.app.batch import local_client

    as_completed: Any = distributed.as_completed  # untyped

    # the workers import this tree's tofnav_cli, not an installed one
    os.environ["PYTHONPATH"] = os.pathsep.join(p for p in (TREE, os.environ.get("PYTHONPATH")) if p)
    with local_client(workers) as client:
        futures = {
            client.submit(run_cell, cell, seed, work, frames, flat_frames, methods, None, base, pure=False): unit
            for unit in todo
            for cell, seed in [unit]
        }
        for done, future in enumerate(as_completed(futures), start=1):
            cell, seed = futures[future]
            out[(cell.key, seed)] = future.result()
            print(f"[{done}/{len(todo)}] {cell.key} seed {seed}", file=sys.stderr)
    return out


# --- pooling, spread over the seeds, bootstrap, convergence ---------------------------------------------

# the counts of one run that every figure is made of, in this order
COUNTS = (
    "detected",
    "true_positive_detections",
    "found_truth",
    "truth",
    "well_found",
    "well_truth",
    "holes_found",
    "holes_truth",
    "false_frames",
    "clear_frames",
    "holes_detected",
    "holes_true_detections",
)


def run_counts(run: dict[str, Any], method: str) -> npt.NDArray[np.float64]:
    """One (cell, seed) run's counts (COUNTS); the well-seen ones NaN in scores kept before they existed."""
    scene, flat = run[method]["scene"], run[method]["flat"]
    ob, well, hole = scene["obstacle_cells"], scene.get("obstacle_cells_well_seen"), scene["hole_cells"]
    return np.array(
        [
            ob["detected"],
            ob["true_positive_detections"],
            ob["found_truth"],
            ob["truth"],
            math.nan if well is None else well["found_truth"],
            math.nan if well is None else well["truth"],
            hole["found_truth"],
            hole["truth"],
            flat["false_hole_frames"],
            flat["frames_without_hole"],
            hole.get("detected", math.nan),
            hole.get("true_positive_detections", math.nan),
        ],
        np.float64,
    )


def _ratio(num: npt.NDArray[np.float64], den: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    with np.errstate(invalid="ignore", divide="ignore"):
        out: npt.NDArray[np.float64] = np.where(den > 0, num / np.where(den > 0, den, 1.0), np.nan)
    return out


def _f1(p: npt.NDArray[np.float64], r: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    with np.errstate(invalid="ignore", divide="ignore"):
        out: npt.NDArray[np.float64] = np.where(p + r > 0, 2 * p * r / np.where(p + r > 0, p + r, 1.0), 0.0)
    return np.where(np.isnan(r), np.nan, out)


def figures(counts: npt.NDArray[np.float64]) -> dict[str, npt.NDArray[np.float64]]:
    """The figures of pooled counts (... x COUNTS); NaN where there is nothing to find.

    Precision without a detection is 1 when nothing was to be found, else 0 (as ``tofnav evaluate``).
    """
    c = {name: counts[..., i] for i, name in enumerate(COUNTS)}
    precision = np.where(c["detected"] > 0, _ratio(c["true_positive_detections"], c["detected"]), 0.0)
    precision = np.where((c["detected"] == 0) & (c["truth"] == 0), 1.0, precision)
    recall, well_recall = _ratio(c["found_truth"], c["truth"]), _ratio(c["well_found"], c["well_truth"])
    hole_precision = np.where(c["holes_detected"] > 0, _ratio(c["holes_true_detections"], c["holes_detected"]), 0.0)
    hole_precision = np.where(c["holes_detected"] == 0, np.where(c["holes_truth"] == 0, 1.0, 0.0), hole_precision)
    hole_precision = np.where(np.isnan(c["holes_detected"]), np.nan, hole_precision)
    return {
        "precision": precision,
        "recall": recall,
        "f1": _f1(precision, recall),
        "well_recall": well_recall,
        "well_f1": _f1(precision, well_recall),
        "hole_recall": _ratio(c["holes_found"], c["holes_truth"]),
        "hole_precision": hole_precision,
        "false_hole_rate": _ratio(c["false_frames"], c["clear_frames"]),
    }


def _value(x: float) -> float | None:
    return None if math.isnan(x) else float(x)


def pooled(runs: Iterable[dict[str, Any]], method: str) -> dict[str, Any]:
    """Precision, recall, F1 (also over well-seen cells), hole-cell recall and flat-ground false-hole rate
    over the seeds."""
    rows = [run_counts(run, method) for run in runs]
    total = np.sum(rows, axis=0) if rows else np.zeros(len(COUNTS))
    out: dict[str, Any] = {k: _value(float(v)) for k, v in figures(total).items()}
    c = dict(zip(COUNTS, total, strict=True))
    out.update(
        false_hole_frames=int(c["false_frames"]),
        clear_frames=int(c["clear_frames"]),
        true_cells=int(c["truth"]),
        true_hole_cells=int(c["holes_truth"]),
        well_seen_cells=_value(float(c["well_truth"])),
    )
    return out


@dataclass(frozen=True)
class Spread:
    """A figure over the seeds: pooled, the lowest and highest single seed, and the 95 % bootstrap interval."""

    pooled: float | None
    seed_min: float | None
    seed_max: float | None
    low: float | None
    high: float | None


def spreads(
    runs: Sequence[dict[str, Any]], method: str, draws: int = BOOTSTRAP_DRAWS, seed: int = BOOTSTRAP_SEED
) -> dict[str, Spread]:
    """Obstacle F1 and hole-cell recall: per-seed spread and 95 % interval of the pooled figure when the
    seeds are drawn with replacement (each draw pools the counts of the seeds it drew)."""
    counts = np.array([run_counts(run, method) for run in runs], np.float64).reshape(len(runs), len(COUNTS))
    per_seed = figures(counts)
    whole = figures(counts.sum(axis=0))
    picks = np.random.default_rng(seed).integers(0, len(runs), size=(draws, len(runs)))
    drawn = figures(counts[picks].sum(axis=1))
    out = {}
    for name in ("f1", "hole_recall", "well_recall"):
        values, boot = per_seed[name], drawn[name]
        finite, boot_finite = values[~np.isnan(values)], boot[~np.isnan(boot)]
        low, high = np.percentile(boot_finite, [2.5, 97.5]) if boot_finite.size else (math.nan, math.nan)
        out[name] = Spread(
            _value(float(whole[name])),
            _value(float(finite.min())) if finite.size else None,
            _value(float(finite.max())) if finite.size else None,
            _value(float(low)),
            _value(float(high)),
        )
    return out


def convergence(
    runs: Sequence[dict[str, Any]], method: str, steps: Sequence[int] = CONVERGENCE_STEPS
) -> list[tuple[int, dict[str, Any]]]:
    """The pooled figures over the first N seeds, for each step N that the seeds reach."""
    return [(n, pooled(runs[:n], method)) for n in steps if n <= len(runs)]


def last_change(steps: list[tuple[int, dict[str, Any]]], name: str) -> float | None:
    """How far a figure moved between the last two steps (None with fewer than two)."""
    if len(steps) < 2 or steps[-1][1][name] is None or steps[-2][1][name] is None:
        return None
    return abs(float(steps[-1][1][name]) - float(steps[-2][1][name]))


def _num(value: float | None) -> str:
    return "-" if value is None else f"{value:.3f}"


def failures(s: dict[str, Any]) -> list[str]:
    out = []
    if s["f1"] is not None and s["f1"] < TARGETS["f1"]:
        out.append("F1")
    if s["hole_recall"] is not None and s["hole_recall"] < TARGETS["hole_recall"]:
        out.append("holes")
    if s["false_hole_rate"] is not None and s["false_hole_rate"] > TARGETS["false_hole_rate"]:
        out.append("flat")
    return out


@dataclass
class Row:
    """One cell of the matrix: its pooled figures per method, and for the main method the spread over the
    seeds and the convergence steps."""

    cell: Cell
    by_method: dict[str, dict[str, Any]]
    spread: dict[str, Spread]
    steps: list[tuple[int, dict[str, Any]]]

    def to_json(self) -> dict[str, Any]:
        c = self.cell
        return {
            "cell": c.key,
            "artifact": c.artifact,
            "level": c.level.name,
            "mounting": c.mounting,
            "input": c.kind,
            "pooled": self.by_method,
            "spread": {k: dataclasses.asdict(v) for k, v in self.spread.items()},
            "convergence": [{"seeds": n, **figs} for n, figs in self.steps],
        }


def main_method(methods: list[str]) -> str:
    """The chain whose spread, interval and convergence the tables give: grid when it runs."""
    return "grid" if "grid" in methods else methods[0]


def _spread(s: Spread) -> str:
    if s.pooled is None:
        return "-"
    return f"{_num(s.seed_min)} .. {_num(s.seed_max)} [{_num(s.low)}, {_num(s.high)}]"


def _cell_columns(cell: Cell) -> str:
    return f"| {cell.artifact} | {cell.level.name} | {cell.mounting} | {cell.kind} |"


def markdown(rows: list[Row], methods: list[str]) -> str:
    """The matrix: the main chain's pooled figures with their spread over the seeds, then the others'."""
    main = main_method(methods)
    head = (
        "| artifact | level | mounting | input | obstacle P / R / F1 | F1 seeds min .. max [95 % CI] "
        "| well-seen R / F1 | hole-cell recall | hole R seeds min .. max [95 % CI] | hole-cell precision "
        "| false-hole frames, flat |"
    )
    rule = "|---|---|---|---|---|---|---|---|---|---|---|"
    extra = [m for m in methods if m != main]
    for method in extra:
        head += f" {method}: F1 / hole R / flat |"
        rule += "---|"
    head += f" fails ({main}) |"
    rule += "---|"
    lines = [head, rule]
    for row in rows:
        g = row.by_method[main]
        flat = f"{g['false_hole_frames']} / {g['clear_frames']}"
        prf = f"{_num(g['precision'])} / {_num(g['recall'])} / {_num(g['f1'])}"
        line = f"{_cell_columns(row.cell)} {prf} | {_spread(row.spread['f1'])} |"
        line += f" {_num(g['well_recall'])} / {_num(g['well_f1'])} |"
        line += f" {_num(g['hole_recall'])} | {_spread(row.spread['hole_recall'])} | {_num(g['hole_precision'])} |"
        line += f" {flat} |"
        for method in extra:
            s = row.by_method[method]
            line += f" {_num(s['f1'])} / {_num(s['hole_recall'])} / {s['false_hole_frames']} |"
        line += f" {', '.join(failures(g)) or 'none'} |"
        lines.append(line)
    return "\n".join(lines)


def convergence_markdown(rows: list[Row], method: str) -> str:
    """The pooled F1 and hole-cell recall over the first N seeds, and how far each moved at the last step."""
    steps = [n for n, _ in rows[0].steps] if rows else []
    over = " / ".join(str(n) for n in steps)
    head = (
        f"| artifact | level | mounting | input | F1 over {over} seeds | F1 change, last step "
        f"| hole R over {over} seeds | hole R change, last step |"
    )
    lines = [head, "|---|---|---|---|---|---|---|---|"]
    largest: dict[str, tuple[float, str]] = {}
    for row in rows:
        line = _cell_columns(row.cell)
        for name in ("f1", "hole_recall"):
            change = last_change(row.steps, name)
            line += f" {' / '.join(_num(figs[name]) for _, figs in row.steps)} | {_num(change)} |"
            if change is not None and change >= largest.get(name, (-1.0, ""))[0]:
                largest[name] = (
                    change,
                    f"{row.cell.artifact}, {row.cell.level.name}, {row.cell.mounting}, {row.cell.kind}",
                )
        lines.append(line)
    if len(steps) < 2:
        return (
            "\n".join(lines)
            + f"\n\nfewer than two steps of {', '.join(map(str, CONVERGENCE_STEPS))} seeds: no change to give"
        )
    said = [
        f"{label} {value:.3f} ({where})"
        for name, label in (("f1", "F1"), ("hole_recall", "hole-cell recall"))
        if name in largest
        for value, where in [largest[name]]
    ]
    text = f"largest change between the last two steps ({steps[-2]} -> {steps[-1]} seeds, {method}): " + "; ".join(said)
    return "\n".join(lines) + "\n\n" + text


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
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="workers (default: the cores)")
    parser.add_argument("--convergence", action="store_true", help="also the pooled figures over the first N seeds")
    parser.add_argument(
        "--convergence-steps",
        nargs="+",
        type=int,
        default=list(CONVERGENCE_STEPS),
        metavar="N",
        help="the seed counts of --convergence (default 5 10 15 20)",
    )
    parser.add_argument("--bootstrap", type=int, default=BOOTSTRAP_DRAWS, metavar="N", help="draws of the interval")
    parser.add_argument("--markdown", type=Path, default=None, help="also write the tables here")
    parser.add_argument("--json", type=Path, default=None, help="also write every figure here")
    parser.add_argument(
        "--config", type=Path, default=None, help="a TOML over the defaults for every chain (scores kept apart)"
    )
    args = parser.parse_args(argv)
    if args.config is not None:
        args.config = args.config.resolve()
        load_config(args.config)  # a bad file stops here, not in every worker
    if args.jobs < 1 or args.bootstrap < 1:
        parser.error("--jobs and --bootstrap take a whole number >= 1")
    seeds = _seeds(args.seeds) if args.seeds else (REPORT_SEEDS[:1] if args.quick else REPORT_SEEDS)
    frames = args.frames or (30 if args.quick else 60)
    flat_frames = args.flat_frames or (10 if args.quick else 30)
    names = args.artifacts or list(ARTIFACTS)
    matrix = cells(names, args.mountings, args.kinds, args.full, top_only=args.quick)
    print(f"{len(matrix)} cells x {len(seeds)} seeds x {len(args.methods)} methods", file=sys.stderr)
    units = [(c, s) for c in matrix for s in seeds]
    scores = run_units(units, args.out, frames, flat_frames, args.methods, args.jobs, args.config)
    main = main_method(args.methods)
    rows = []
    for cell in matrix:
        runs = [scores[(cell.key, seed)] for seed in seeds]
        rows.append(
            Row(
                cell,
                {m: pooled(runs, m) for m in args.methods},
                spreads(runs, main, args.bootstrap),
                convergence(runs, main, args.convergence_steps),
            )
        )
    seed_text = ", ".join(str(s) for s in seeds)
    text = f"seeds {seed_text}; {frames} frames per layout, {flat_frames} on flat ground\n\n"
    text += f"{markdown(rows, args.methods)}\n"
    if args.convergence:
        text += f"\n{convergence_markdown(rows, main)}\n"
    print(text)
    if args.markdown:
        args.markdown.write_text(text, encoding="utf-8")
    if args.json:
        doc = {
            "seeds": seeds,
            "frames": frames,
            "flat_frames": flat_frames,
            "main_method": main,
            "bootstrap_draws": args.bootstrap,
            "cells": [row.to_json() for row in rows],
        }
        args.json.write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

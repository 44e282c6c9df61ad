"""Coverage of the extrinsic calibrations' reported standard deviations, over repeated synthetic trials.

Usage: python scripts/calibration_coverage.py OUT_DIR [--trials 40] [--parts board target-free]
       [--poses 20] [--frames 12] [--scene wall] [--depth-correction FILE] [--first-seed 1000]

Every trial is a new synthetic recording with known truth (new noise, new board poses and a new true
transform for the board; new noise, a new camera fixed pattern and a new start for the target-free
refinement), calibrated through the same workflow as ``tofnav calibrate extrinsic``, with the depth
correction that the README's walk fits (``calibrate synth wall``, camera seed 0; or FILE). For each
axis the error against the truth is divided by the reported standard deviation and by the model's
(before the inflation factor); the table gives the share of trials within 2 standard deviations (about
95 % is honest), the 95th percentile of |error| / std, and the inflation that would bring the model
to 95 %. Trials are appended to OUT_DIR/PART.jsonl, so a run can be stopped and continued.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # this tree's tofnav_cli

from scipy.spatial.transform import Rotation

from tofnav_cli.app.calibrate import ExtrinsicOptions, calibrate_extrinsic
from tofnav_cli.calibration.recording import CalibrationTopics
from tofnav_cli.config import Config
from tofnav_cli.core.transforms import matrix_from_quaternion, matrix_from_rpy
from tofnav_cli.io.calibration_files import Extrinsics, extrinsics_yaml, load_extrinsics_yaml

AXES = ("roll", "pitch", "yaw", "x", "y", "z")


def laser_errors(m: np.ndarray, true: np.ndarray) -> np.ndarray:
    """Rotation about the laser's axes (deg) and translation along them (m) of ``m`` against ``true``."""
    step = m @ np.linalg.inv(true)
    return np.concatenate([np.degrees(Rotation.from_matrix(step[:3, :3]).as_rotvec()), step[:3, 3]])


def depth_correction(out: Path, given: Path | None) -> Path:
    if given is not None:
        return given
    path = out / "depth.yaml"
    if not path.exists():
        from tofnav_cli.calibration.depth import fit_depth_correction, read_wall_capture
        from tofnav_cli.io.calibration_files import depth_correction_yaml
        from tofnav_cli.synth.calibration_captures import write_wall_capture

        wall = write_wall_capture(out / "wall", Config(), seed=0)
        data, unambiguous = read_wall_capture(wall)
        path.write_text(depth_correction_yaml(fit_depth_correction(data, unambiguous)))
    return path


def _record(summary: dict[str, Any], error: np.ndarray, axes: list[str], seconds: float) -> dict[str, Any]:
    unc = summary["uncertainty"]
    model = unc["terms"]["model"]
    return {
        "axes": axes,
        "error": [float(v) for v in error],
        "std": [*unc["rotation_std_deg"], *unc["translation_std_m"]],
        "model_std": [*model["rotation_std_deg"], *model["translation_std_m"]],
        "inflation": unc["terms"]["inflation"],
        "terms": unc["terms"],
        "seconds": seconds,
    }


def board_trial(out: Path, seed: int, poses: int, depth: Path) -> dict[str, Any]:
    from tofnav_cli.synth.calibration_captures import write_board_laser_recording

    config = Config()
    rec = write_board_laser_recording(out / f"board_{seed}.mcap", config, seed=seed, poses=poses)
    t = json.loads((out / f"board_{seed}.mcap.truth" / "truth.json").read_text())["extrinsic_true"]
    true = matrix_from_quaternion(t["translation"], t["quaternion"])
    began = time.monotonic()
    target = out / f"board_{seed}.yaml"
    options = ExtrinsicOptions(rec, CalibrationTopics(), depth_correction=depth, output=target, force=True)
    run = calibrate_extrinsic(options, config)
    error = laser_errors(load_extrinsics_yaml(target).matrix, true)
    return _record(run.summary, error, list(AXES), time.monotonic() - began)


def target_free_trial(out: Path, seed: int, frames: int, scene: str, depth: Path | None) -> dict[str, Any]:
    """Start 1 deg of yaw and 2 cm off in a random horizontal direction; the refined, determined axes count."""
    from tofnav_cli.synth.generate import synthesize

    config = Config()
    rec = out / f"{scene}_{seed}.mcap"
    synthesize(scene, rec, frames=frames, seed=seed, config=config)
    truth = json.loads((out / f"{scene}_{seed}.mcap.truth" / "truth.json").read_text())
    (tf,) = [t for t in truth["static_transforms"] if (t["parent"], t["child"]) == ("front_laser", "camera")]
    true = matrix_from_rpy(tf["translation"], tf["rpy"])
    rng = np.random.default_rng([seed, 77])
    heading = rng.uniform(0.0, 2.0 * np.pi)
    offset = np.eye(4)
    offset[:3, :3] = Rotation.from_euler("z", rng.choice([-1.0, 1.0]), degrees=True).as_matrix()
    offset[:3, 3] = [0.02 * np.cos(heading), 0.02 * np.sin(heading), 0.0]
    start = out / f"{scene}_{seed}_start.yaml"
    start.write_text(extrinsics_yaml(Extrinsics("front_laser", "camera", offset @ true, {})))
    began = time.monotonic()
    target = out / f"{scene}_{seed}.yaml"
    options = ExtrinsicOptions(
        rec, CalibrationTopics(), initial=start, depth_correction=depth, target_free=True, output=target, force=True
    )
    run = calibrate_extrinsic(options, config)
    error = laser_errors(load_extrinsics_yaml(target).matrix, true)
    determined = run.summary["uncertainty"]["determined_by_the_data"]
    refined = run.summary["uncertainty"]["refined"]
    return _record(run.summary, error, [a for a in refined if determined[a]], time.monotonic() - began)


def _white(trial: dict[str, Any], k: int) -> float:
    """The textbook standard deviation (independent residuals) of axis ``k``, as reported before."""
    white = trial["terms"]["independent_residuals"]
    return float([*white["rotation_std_deg"], *white["translation_std_m"]][k])


def table(name: str, trials: list[dict[str, Any]]) -> None:
    print(f"\n{name}: {len(trials)} trials; |error| / std per axis")
    print(
        "axis  | trials | within 2 std | p95 |e|/std | model: within 2 std | p95 |e|/model std | "
        "inflation for 95 % | textbook std: within 2 std"
    )
    pooled, pooled_model, pooled_white = [], [], []
    for k, axis in enumerate(AXES):
        z = np.array([abs(t["error"][k]) / t["std"][k] for t in trials if axis in t["axes"] and t["std"][k] > 0])
        zm = np.array(
            [abs(t["error"][k]) / t["model_std"][k] for t in trials if axis in t["axes"] and t["model_std"][k] > 0]
        )
        zw = np.array([abs(t["error"][k]) / _white(t, k) for t in trials if axis in t["axes"] and _white(t, k) > 0])
        if not len(z):
            continue
        pooled += z.tolist()
        pooled_model += zm.tolist()
        pooled_white += zw.tolist()
        print(
            f"{axis:5s} | {len(z):6d} | {np.mean(z <= 2):11.0%} | {np.quantile(z, 0.95):12.2f} | "
            f"{np.mean(zm <= 2):18.0%} | {np.quantile(zm, 0.95):17.2f} | {np.quantile(zm, 0.95) / 2:18.2f} | "
            f"{np.mean(zw <= 2):.0%}"
        )
    z, zm, zw = np.array(pooled), np.array(pooled_model), np.array(pooled_white)
    every = [all(abs(t["error"][AXES.index(a)]) <= 2 * t["std"][AXES.index(a)] for a in t["axes"]) for t in trials]
    print(
        f"all   | {len(z):6d} | {np.mean(z <= 2):11.0%} | {np.quantile(z, 0.95):12.2f} | "
        f"{np.mean(zm <= 2):18.0%} | {np.quantile(zm, 0.95):17.2f} | {np.quantile(zm, 0.95) / 2:18.2f} | "
        f"{np.mean(zw <= 2):.0%}"
    )
    print(f"trials with every axis within 2 std: {np.mean(every):.0%}; inflation used {trials[-1]['inflation']:g}")


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("out", type=Path)
    parser.add_argument("--trials", type=int, default=40)
    parser.add_argument("--first-seed", type=int, default=1000)
    parser.add_argument("--parts", nargs="+", choices=("board", "target-free"), default=["board", "target-free"])
    parser.add_argument("--poses", type=int, default=20)
    parser.add_argument("--frames", type=int, default=12)
    parser.add_argument("--scene", default="wall")
    parser.add_argument("--depth-correction", type=Path)
    parser.add_argument("--no-depth-correction", action="store_true", help="target-free: without the correction")
    parser.add_argument("--report-only", action="store_true", help="print the tables of the trials in OUT_DIR")
    args = parser.parse_args()
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    for part in args.parts:
        label = part if part == "board" else f"target-free-{args.scene}" + ("-raw" if args.no_depth_correction else "")
        log = out / f"{label}.jsonl"
        done = [json.loads(line) for line in log.read_text().splitlines()] if log.exists() else []
        if not args.report_only:
            raw = part == "target-free" and args.no_depth_correction
            depth = None if raw else depth_correction(out, args.depth_correction)
            (out / "runs").mkdir(exist_ok=True)
            for i in range(len(done), args.trials):
                seed = args.first_seed + i
                if part == "board" and depth is not None:
                    trial = board_trial(out / "runs", seed, args.poses, depth)
                else:
                    trial = target_free_trial(out / "runs", seed, args.frames, args.scene, depth)
                trial["seed"] = seed
                for written in (out / "runs").iterdir():  # the recordings of the trial, written above
                    shutil.rmtree(written) if written.is_dir() else written.unlink()
                done.append(trial)
                with log.open("a") as handle:
                    handle.write(json.dumps(trial) + "\n")
                print(f"{label} trial {i + 1}/{args.trials} seed {seed}: {trial['seconds']:.1f} s", flush=True)
        if done:
            table(label, done)


if __name__ == "__main__":
    main()

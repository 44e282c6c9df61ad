"""Accuracy of the three calibrations on synthetic captures, against their truth (docs/calibration.md).

Usage: python scripts/calibration_accuracy.py OUT_DIR [--seeds 0 1 2] [--board-views 40 120]
       [--poses 30 [20 40 ...]] [--laser-noise M] [--reuse-depth] [--corrected-only] [--pose-design random]
       [--parts intrinsics depth extrinsic target-free]
Runs the ``tofnav calibrate`` commands and prints one table per calibration. ``--reuse-depth`` takes
the depth corrections already in OUT_DIR (``depth_SEED.yaml``) instead of fitting them again;
``--corrected-only`` leaves out the extrinsic rows without the depth correction; ``--pose-design random``
writes the board-laser recordings with the independent random poses instead of the stratified design.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # this tree's tofnav_cli, as the CLI calls use

from tofnav_cli.calibration.extrinsic import rotation_angle_deg
from tofnav_cli.config import Config
from tofnav_cli.core.transforms import matrix_from_quaternion, matrix_from_rpy
from tofnav_cli.io.calibration_files import Extrinsics, extrinsics_yaml, load_camera_info_yaml, load_extrinsics_yaml

PARTS = ("intrinsics", "depth", "extrinsic", "target-free")
CORNER = Path(__file__).resolve().parents[1] / "tests" / "calibration" / "data" / "corner.toml"


def tofnav(*args: str) -> str:
    done = subprocess.run([sys.executable, "-m", "tofnav_cli", *args], check=True, capture_output=True, text=True)
    return done.stdout


def truth(path: Path) -> dict[str, Any]:
    return json.loads((path.with_name(path.name + ".truth") / "truth.json").read_text())


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("out", type=Path)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--board-views", type=int, nargs="+", default=[40, 120])
    parser.add_argument("--poses", type=int, nargs="+", default=[30])
    parser.add_argument("--reuse-depth", action="store_true", help="reuse OUT/depth_SEED.yaml when present")
    parser.add_argument("--pose-design", choices=("spread", "random"), default="spread")
    parser.add_argument("--corrected-only", action="store_true", help="extrinsic: only with the depth correction")
    parser.add_argument("--laser-noise", type=float, help="board-laser: the laser's range noise (m)")
    parser.add_argument("--parts", nargs="+", choices=PARTS, default=list(PARTS))
    args = parser.parse_args()
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    if "intrinsics" in args.parts:
        intrinsics(out, args.seeds, args.board_views)
    if "depth" in args.parts or "extrinsic" in args.parts:
        depth_files = depth(out, args.seeds, show="depth" in args.parts, reuse=args.reuse_depth)
    if "extrinsic" in args.parts:
        for poses in args.poses:
            extrinsic(out, args.seeds, poses, depth_files, args.laser_noise, args.corrected_only, args.pose_design)
    if "target-free" in args.parts:
        target_free(out, args.seeds)


def intrinsics(out: Path, seeds: list[int], board_views: list[int]) -> None:

    print("intrinsics (ToF board captures, 204 x 204)")
    print("views seed | used |   RMS px | fx err % | fy err % | cx err px | cy err px")
    for views in board_views:
        for seed in seeds:
            folder = out / f"board_{views}_{seed}"
            tofnav("calibrate", "synth", "board", "-o", str(folder), "--seed", str(seed), "--poses", str(views))
            summary = json.loads(
                tofnav(
                    "calibrate",
                    "intrinsics",
                    str(folder),
                    "--board",
                    "8x6",
                    "--square",
                    "0.05",
                    "-o",
                    str(folder) + ".yaml",
                    "--json",
                )
            )
            cam = load_camera_info_yaml(Path(str(folder) + ".yaml"))
            t = truth(folder)["camera"]
            print(
                f"{views:5d} {seed:4d} | {summary['views_used']:4d} | "
                f"{summary['rms_reprojection_px']:8.4f} | "
                f"{100 * (cam.fx / t['fx'] - 1):8.3f} | {100 * (cam.fy / t['fy'] - 1):8.3f} | "
                f"{cam.cx - t['cx']:9.3f} | {cam.cy - t['cy']:9.3f}"
            )


def depth(out: Path, seeds: list[int], show: bool, reuse: bool = False) -> dict[int, Path]:
    if show:
        print("\ndepth (wall 0.5 .. 7 m; systematic error = noise-free check capture of the same camera)")
        print("seed | before mm | after mm")
    depth_files = {}
    for seed in seeds:
        wall, clean = out / f"wall_{seed}", out / f"wall_clean_{seed}"
        if reuse and (out / f"depth_{seed}.yaml").exists():
            depth_files[seed] = out / f"depth_{seed}.yaml"
            if show:
                print(f"{seed:4d} | (reused {depth_files[seed]})")
            continue
        tofnav("calibrate", "synth", "wall", "-o", str(wall), "--seed", str(seed))
        tofnav("calibrate", "synth", "wall", "-o", str(clean), "--seed", str(seed + 100), "--noise-free")
        depth_files[seed] = out / f"depth_{seed}.yaml"
        summary = json.loads(
            tofnav("calibrate", "depth", str(wall), "--check", str(clean), "-o", str(depth_files[seed]), "--json")
        )
        if show:
            print(
                f"{seed:4d} | {1000 * summary['check_rms_before_m']:9.2f} | {1000 * summary['check_rms_after_m']:8.2f}"
            )
    return depth_files


def extrinsic(
    out: Path,
    seeds: list[int],
    poses: int,
    depth_files: dict[int, Path],
    laser_noise: float | None = None,
    corrected_only: bool = False,
    design: str = "spread",
) -> None:
    noise = "" if laser_noise is None else f", laser noise {laser_noise:g} m"
    print(f"\nextrinsic (board cut by the laser, {poses} {design} poses{noise}; error against the true transform)")
    print(
        "seed | depth corr. | used | RMS mm | rot err deg | trans err mm | err about x y z deg  "
        "| std xyz mm       | std about x y z deg | weak"
    )
    for seed in seeds:
        rec = out / f"board_laser_{design}_{poses}_{seed}.mcap"
        if design == "spread":
            tofnav(
                "calibrate",
                "synth",
                "board-laser",
                "-o",
                str(rec),
                "--seed",
                str(seed),
                "--poses",
                str(poses),
                *([] if laser_noise is None else ["--laser-noise", str(laser_noise)]),
            )
        else:  # the CLI writes the spread design only
            from tofnav_cli.synth.calibration_captures import write_board_laser_recording

            write_board_laser_recording(rec, Config(), seed, poses, laser_noise_m=laser_noise, design=design)
        t = truth(rec)["extrinsic_true"]
        true = matrix_from_quaternion(t["translation"], t["quaternion"])
        for corrected in (True,) if corrected_only else (False, True):
            extra = ["--depth-correction", str(depth_files[seed])] if corrected else []
            target = out / f"extrinsics_{design}_{poses}_{seed}_{int(corrected)}.yaml"
            summary = json.loads(tofnav("calibrate", "extrinsic", str(rec), *extra, "-o", str(target), "--json"))
            m = load_extrinsics_yaml(target).matrix
            unc = summary["uncertainty"]
            about, _ = _laser_errors(m, true)
            weak = ", ".join(summary["conditioning"]["weak_axes"]) or "-"
            print(
                f"{seed:4d} | {'yes' if corrected else 'no':11s} | {summary['poses_used']:4d} | "
                f"{1000 * summary['rms_m']:6.2f} | {rotation_angle_deg(m, true):11.3f} | "
                f"{1000 * np.linalg.norm(m[:3, 3] - true[:3, 3]):12.2f} | "
                f"{' '.join(f'{v:6.3f}' for v in about):20s} | "
                f"{' '.join(f'{1000 * v:4.1f}' for v in unc['translation_std_m']):16s} | "
                f"{' '.join(f'{v:.3f}' for v in unc['rotation_std_deg']):19s} | {weak}",
                flush=True,
            )


def _laser_errors(m: np.ndarray, true: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation (deg, about the laser's axes) and translation (mm) of ``m`` relative to ``true``."""
    from scipy.spatial.transform import Rotation

    step = m @ np.linalg.inv(true)
    return np.degrees(Rotation.from_matrix(step[:3, :3]).as_rotvec()), 1000 * step[:3, 3]


def target_free(out: Path, seeds: list[int]) -> None:
    """Start 1 deg of yaw and 2 cm in x and y off; upright surfaces cannot fix z, roll and pitch (held)."""
    from scipy.spatial.transform import Rotation

    print("\ntarget-free (scene, 12 frames; start 1 deg yaw, 20 mm x and y off the truth; error after)")
    print("scene  seed | corr. | RMS mm | yaw err deg | x err mm | y err mm | std yaw deg | std x, y mm")
    offset = np.eye(4)  # in the laser frame: laser -> camera becomes offset @ true
    offset[:3, :3] = Rotation.from_euler("z", 1.0, degrees=True).as_matrix()
    offset[:3, 3] = [0.02, 0.02, 0.0]
    for scene, name in ((str(CORNER), "corner"), ("wall", "wall")):
        for seed in seeds:
            rec = out / f"{name}_{seed}.mcap"
            tofnav("datasets", "synth", scene, "-o", str(rec), "--frames", "12", "--seed", str(seed))
            (tf,) = [
                t for t in truth(rec)["static_transforms"] if (t["parent"], t["child"]) == ("front_laser", "camera")
            ]
            true = matrix_from_rpy(tf["translation"], tf["rpy"])
            start = out / f"{name}_{seed}_start.yaml"
            start.write_text(extrinsics_yaml(Extrinsics("front_laser", "camera", offset @ true, {})))
            target = out / f"{name}_{seed}_target_free.yaml"
            summary = json.loads(
                tofnav(
                    "calibrate",
                    "extrinsic",
                    str(rec),
                    "--target-free",
                    "--initial",
                    str(start),
                    "-o",
                    str(target),
                    "--json",
                )
            )
            rot, trans = _laser_errors(load_extrinsics_yaml(target).matrix, true)
            unc = summary["uncertainty"]
            det = unc["determined_by_the_data"]
            held = [a for a in ("yaw", "x", "y") if not det[a]]
            print(
                f"{name:6s} {seed:4d} | {summary['correspondences']:5d} | {1000 * summary['rms_m']:6.2f} | "
                f"{rot[2]:11.3f} | {trans[0]:8.2f} | {trans[1]:8.2f} | {unc['rotation_std_deg'][2]:11.3f} | "
                f"{1000 * unc['translation_std_m'][0]:.1f}, {1000 * unc['translation_std_m'][1]:.1f}"
                + (f"  (not determined: {', '.join(held)})" if held else "")
            )


if __name__ == "__main__":
    main()

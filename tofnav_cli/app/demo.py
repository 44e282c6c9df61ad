"""The whole job on the built-in synthetic courtyard: synthesize, process, evaluate, plan, report.

Every step calls the same core functions as its command (``datasets synth``, ``process bag``,
``evaluate``, ``plan --from``), so the demo shows what a user's pipeline of those commands does.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tofnav_cli import __version__
from tofnav_cli.config import Config

Say = Callable[[str], None]


@dataclass
class DemoPaths:
    root: Path

    @property
    def recording(self) -> Path:
        return self.root / "courtyard.mcap"

    @property
    def run(self) -> Path:
        return self.root / "run.mcap"

    @property
    def csv(self) -> Path:
        return self.root / "run.csv"

    @property
    def run_report(self) -> Path:
        return self.root / "report"

    @property
    def evaluation(self) -> Path:
        return self.root / "evaluation.json"

    @property
    def plan(self) -> Path:
        return self.root / "plan.mcap"

    @property
    def plan_report(self) -> Path:
        return self.root / "plan-report"

    @property
    def index(self) -> Path:
        return self.root / "index.html"


def demo_outputs(out_dir: Path) -> list[Any]:
    """Every path the demo writes (io/output_guard.py checks them before any work)."""
    from tofnav_cli.app.process import run_output_paths
    from tofnav_cli.io.output_guard import output, recording_outputs, report_outputs

    paths = DemoPaths(Path(out_dir))
    _, _, summary_csv, page = run_output_paths(paths.run, paths.csv, paths.run_report)
    assert summary_csv is not None and page is not None
    return [
        output(paths.root, "-o", "into"),
        *recording_outputs(paths.recording, truth=True),
        output(paths.run, "the processed run"),
        output(paths.csv, "the per-frame CSV"),
        output(summary_csv, "the run summary CSV"),
        *report_outputs(paths.run_report, page.name, "the run report"),
        output(paths.evaluation, "the evaluation"),
        output(paths.plan, "the plan"),
        *report_outputs(paths.plan_report, "plan.html", "the plan report"),
        output(paths.index, "the overview page"),
    ]


def _pose_at(odometry: list[tuple[int, float, float, float]], stamp_ns: int) -> tuple[float, float, float]:
    stamps = np.array([o[0] for o in odometry])
    i = int(np.clip(np.searchsorted(stamps, stamp_ns), 0, len(odometry) - 1))
    return odometry[i][1], odometry[i][2], odometry[i][3]


def choose_plan_poses(
    odometry: list[tuple[int, float, float, float]], stamp_ns: int, distance_m: float
) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """Start: the robot's odometry pose at ``stamp_ns``; goal: where it was ``distance_m`` of travel later."""
    start = _pose_at(odometry, stamp_ns)
    xy = np.array([[o[1], o[2]] for o in odometry])
    first = int(np.searchsorted(np.array([o[0] for o in odometry]), stamp_ns))
    travelled = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy[first:], axis=0).T))])
    j = first + int(np.clip(np.searchsorted(travelled, distance_m), 0, len(travelled) - 1))
    goal = odometry[j][1], odometry[j][2], odometry[j][3]
    return start, goal


def run_demo(out_dir: Path, config: Config, frames: int | None = None, say: Say | None = None) -> dict[str, Any]:
    """Run every step into ``out_dir``; return a summary with the paths and the headline figures."""
    from tofnav_cli.app.plan import plan_on_grid, write_plan_recording
    from tofnav_cli.app.process import process_recording
    from tofnav_cli.core.transforms import yaw_from_quaternion
    from tofnav_cli.evaluation.run_file import evaluate_run
    from tofnav_cli.io.reader import open_recording
    from tofnav_cli.io.writer import AtomicFile, provenance
    from tofnav_cli.planning.maps import read_costmaps
    from tofnav_cli.planning.outcome import PlanOptions
    from tofnav_cli.report.dataset_preview import preview_figures
    from tofnav_cli.report.plan_report import write_plan_report
    from tofnav_cli.synth.generate import synthesize_courtyard

    tell = say or (lambda _text: None)
    paths = DemoPaths(Path(out_dir))
    paths.root.mkdir(parents=True, exist_ok=True)

    tell("synthesizing the courtyard (CamCube model, laser, odometry, ground truth)")
    truth_dir = synthesize_courtyard(paths.recording, frames=frames, config=config)

    tell("processing: filter chain, obstacles, holes, rolling costmap")
    with open_recording(paths.recording) as recording:
        run_summary = process_recording(recording, paths.run, config, report_dir=paths.run_report, csv_path=paths.csv)
        odometry = [
            (o.stamp_ns, float(o.position[0]), float(o.position[1]), yaw_from_quaternion(o.orientation))
            for o in recording.odometry()
        ]

    tell("evaluating against the ground truth")
    scores = evaluate_run(paths.run, truth_dir)
    with AtomicFile(paths.evaluation) as handle:
        # tofnav_version marks the file as tofnav's, so that the next demo may replace it
        json.dump({"tofnav_version": __version__, **scores}, handle, indent=2, sort_keys=True, default=float)

    tell("planning through the run's costmap")
    grids = read_costmaps(paths.run)
    middle = grids[len(grids) // 2].stamp_ns
    grid = [g for g in grids if g.stamp_ns <= middle][-1]  # the robot's rolling costmap halfway
    start, goal = choose_plan_poses(odometry, grid.stamp_ns, 0.4 * config.costmap.width_m)
    options = PlanOptions(allow_unknown=True)
    outcome = plan_on_grid(grid, start, goal, config, options, inflated=False)
    metadata = provenance(config.to_dict(), paths.run)
    write_plan_recording(paths.plan, [(grid.stamp_ns, outcome.plan)], [grid], outcome, config, metadata=metadata)
    plan_html = write_plan_report(paths.plan_report, outcome, metadata)
    plan_summary = outcome.summary().to_json()

    summary: dict[str, Any] = {
        "recording": str(paths.recording),
        "truth": str(truth_dir),
        "run": str(paths.run),
        "csv": str(paths.csv),
        "run_report": run_summary.report or str(paths.run_report),
        "evaluation": str(paths.evaluation),
        "plan": str(paths.plan),
        "plan_report": str(plan_html),
        "frames": run_summary.frames,
        "scores": scores,
        "plan_summary": plan_summary,
        "index": str(paths.index),
    }
    _write_index(paths, summary, outcome, preview_figures(paths.recording, count=4))
    return summary


def _write_index(paths: DemoPaths, summary: dict[str, Any], outcome: Any, figures: list[Any]) -> None:
    from tofnav_cli.io.writer import AtomicFile
    from tofnav_cli.report.demo_index import render_demo_index
    from tofnav_cli.report.plan_report import paths_figure

    run_report = Path(summary["run_report"])
    files = [
        ("recording (MCAP)", Path(summary["recording"])),
        ("processed run (MCAP)", Path(summary["run"])),
        ("per-frame CSV", Path(summary["csv"])),
        ("run report", run_report / "index.html" if run_report.is_dir() else run_report),
        ("evaluation (JSON)", Path(summary["evaluation"])),
        ("plan (MCAP)", Path(summary["plan"])),
        ("plan report", Path(summary["plan_report"])),
    ]
    page = render_demo_index(
        paths.root,
        files,
        summary["frames"],
        summary["scores"],
        outcome.plan.summary(outcome.start, outcome.goal),
        paths_figure(outcome, "Costmap, global plan and the simulated drive"),
        figures,
    )
    with AtomicFile(paths.index) as handle:
        handle.write(page)

"""``tofnav compile``: every compiled kernel the commands use into numba's on-disk cache, at set-up.

It runs the demo on its smallest recording in a temporary directory and then every planner with every
local planner on a small grid; later runs load the kernels from the cache instead of compiling them.
"""

from __future__ import annotations

import tempfile
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

from tofnav_cli.config import Config

COMPILE_FRAMES = 20  # the demo's smallest recording


def compile_kernels(config: Config, say: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Synthesize, process, evaluate and plan a short demo in a temporary directory; the kernels are cached."""
    from tofnav_cli.app.demo import run_demo

    started = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="tofnav-compile-") as tmp:
        demo = Path(tmp) / "demo"
        run_demo(demo, config, frames=COMPILE_FRAMES, say=say or (lambda text: None))
        _other_normals(config, demo / "courtyard.mcap", Path(tmp))
        _plan_every_way(config)
    return {"seconds": round(time.perf_counter() - started, 1)}


def _other_normals(config: Config, recording_path: Path, tmp: Path) -> None:
    """The chain's other normals methods on the demo's first frames."""
    from tofnav_cli.app.process import process_recording
    from tofnav_cli.chain.pipeline import VARIANTS
    from tofnav_cli.io.reader import open_recording

    for method in VARIANTS:
        if method == config.normals.method:
            continue
        variant = replace(config, normals=replace(config.normals, method=method))
        with open_recording(recording_path) as recording:
            process_recording(recording, tmp / f"{method}.mcap", variant, max_frames=3)


def _plan_every_way(config: Config) -> None:
    """The planners and local planners the demo's configuration does not choose."""
    from tofnav_cli.app.plan import warm_planners
    from tofnav_cli.planning.global_planner import PLANNERS
    from tofnav_cli.planning.local_planner import LOCAL_PLANNERS
    from tofnav_cli.planning.outcome import PlanOptions

    for planner in PLANNERS:
        for local in LOCAL_PLANNERS:
            warm_planners(config, PlanOptions(planner=planner, local=local), config.costmap.resolution_m)

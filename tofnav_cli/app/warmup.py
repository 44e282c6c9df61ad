"""Compiled kernels loaded (or compiled) before any clock starts, and ``tofnav compile`` at set-up.

numba compiles a kernel at its first call and caches it on disk; even a cache hit costs a load at the
first call of each process. The runs therefore call their kernels once on work of the same types
before they time anything: the chain on copies of the recording's first frame through a chain of its
own (its state is thrown away), the planners on a small free grid. Frames/s, ms per stage and planning
ms never include a compilation or a cache load. ``tofnav compile`` runs the demo on a few frames in a
temporary directory (app/compile.py), so that every kernel the commands use is in the cache before
the first real run.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from tofnav_cli.config import Config
from tofnav_cli.core.frames import ToFFrame

if TYPE_CHECKING:
    from tofnav_cli.chain.pipeline import Chain

WARM_FRAMES = 3  # the average filter compares a frame with the buffered ones from the second frame on
WARM_GRID_CELLS = 40


def warm_chain(
    run: Chain,
    frame: ToFFrame,
    base_from_camera: npt.NDArray[np.float64],
    odom_from_base: npt.NDArray[np.float64],
) -> float:
    """Run a chain of its own (the run's configuration and camera) over copies of ``frame``; the seconds
    it took. The run's geometry caches are shared: the slope limit and ground models are computed once."""
    from tofnav_cli.chain.pipeline import Chain

    started = time.perf_counter()
    chain = Chain(run.config, run.camera, shares_geometry=run)
    for i in range(WARM_FRAMES):
        chain.process(dataclasses.replace(frame, index=i), base_from_camera, odom_from_base)
    return time.perf_counter() - started


def warm_planning(config: Config, plan: Callable[[Any], object], resolution: float) -> None:
    """Call ``plan(grid)`` on a small free grid of the given resolution (the caller's planners and options)."""
    from tofnav_cli.planning.grid import PlanningGrid

    costs = np.zeros((WARM_GRID_CELLS, WARM_GRID_CELLS), np.uint8)
    plan(PlanningGrid(costs, resolution, (0.0, 0.0)))


def warm_pose_pair(resolution: float) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """A start and a goal inside the small grid of :func:`warm_planning`, a few cells apart."""
    far = (WARM_GRID_CELLS - 8) * resolution
    near = 8 * resolution
    return (near, near, 0.0), (far, far, 0.0)

"""Returns below the amplitude threshold as obstacle evidence (traversability.dim_obstacle_sigmas).

A sensor darker than the CamCube's units returns ranges that the thesis threshold removes: a box seen
only through them is missed. With the noise-aware rule the box is found, and dim ground, dim noise
and isolated dim outliers stay clear.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from tests.chain.scenes import Box, Scene, drive
from tofnav_cli.chain.pipeline import run_chain
from tofnav_cli.config import Config
from tofnav_cli.core.frames import ToFFrame
from tofnav_cli.io.labels import Label

DARKER = 0.05  # every return this much darker: the box (amplitude ~2,500 here) falls below 200
BOX = Box((1.4, -0.25, 0.0), (1.7, 0.25, 0.3))


def _darken(frame: ToFFrame) -> ToFFrame:
    return dataclasses.replace(frame, amplitude=(frame.amplitude * DARKER).astype(np.float32))


def _run(scene: Scene, config: Config, frames: int = 6, outliers: int = 0) -> tuple[np.ndarray, int]:
    """The lethal cells of the last frame's costmap, and the obstacle pixels of every frame."""
    raw, tf, _ = drive(scene, frames, 0.03)
    dark = [_darken(f) for f in raw]
    if outliers:
        rng = np.random.default_rng(7)
        for f in dark:
            rows, cols = rng.integers(20, 200, outliers), rng.integers(0, 204, outliers)
            f.points[rows, cols] *= 0.4  # a return at 0.4 of its range: in the air above the ground
    results = list(run_chain(dark, tf, config))
    last = results[-1].costmap
    return last.cell_centres(last.lethal), sum(int((r.labels == Label.OBSTACLE).sum()) for r in results)


def _inside(cells: np.ndarray, box: Box, margin: float = 0.1) -> np.ndarray:
    lo, hi = np.asarray(box.lo[:2]) - margin, np.asarray(box.hi[:2]) + margin
    return np.all((cells >= lo) & (cells <= hi), axis=1)


def _config(sigmas: float) -> Config:
    config = Config()
    config.traversability.dim_obstacle_sigmas = sigmas
    return config


def test_a_box_seen_only_through_dim_returns_is_found() -> None:
    scene = Scene(boxes=[BOX])
    assert _run(scene, _config(0.0))[0].shape[0] == 0  # the thesis threshold removes every return of it
    cells, _ = _run(scene, _config(3.0))
    assert _inside(cells, BOX).sum() >= 10
    assert not (~_inside(cells, BOX)).any(), cells[~_inside(cells, BOX)]


def _added_by_dim_returns(config: Config) -> int:
    """Obstacle pixels that the dim-return rule adds on flat ground with isolated outliers."""
    without = dataclasses.replace(config, traversability=dataclasses.replace(config.traversability))
    without.traversability.dim_obstacle_sigmas = 0.0
    return _run(Scene(), config, outliers=150)[1] - _run(Scene(), without, outliers=150)[1]


def test_dim_ground_and_isolated_outliers_stay_clear() -> None:
    cells, _ = _run(Scene(), _config(3.0), outliers=150)
    assert cells.shape[0] == 0 and _added_by_dim_returns(_config(3.0)) == 0
    # the support of the 3 x 3 pixels around is what keeps them out
    support_only = _config(3.0)
    support_only.jump_edge.enabled = False
    assert _added_by_dim_returns(support_only) == 0
    lone = _config(3.0)
    lone.jump_edge.enabled = False
    lone.traversability.dim_obstacle_support = 1
    assert _added_by_dim_returns(lone) > 0


def test_a_dim_return_beside_a_kept_one_across_a_range_jump_is_left_out() -> None:
    from tofnav_cli.chain.stages import _beside_a_jump

    points = np.zeros((3, 4, 3), np.float32)
    points[..., 2] = [[2.0, 2.0, 2.0, 2.0], [2.0, 2.6, 2.0, 2.02], [2.0, 2.0, 2.0, 2.0]]
    dim = np.zeros((3, 4), bool)
    dim[1, 1] = dim[1, 3] = True
    kept = ~dim
    beside = _beside_a_jump(dim, kept, points, 0.05)
    assert beside[1, 1] and not beside[1, 3] and beside.sum() == 1  # 0.6 m jump; 2 cm is noise

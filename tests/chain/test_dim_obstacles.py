"""Returns below the amplitude threshold as obstacle evidence (traversability.dim_obstacle_sigmas).

A sensor darker than the CamCube's units returns ranges that the thesis threshold removes: a box seen
only through them is missed. With the noise-aware rule the box is found, and dim ground, dim noise
and isolated dim outliers stay clear.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from tests.chain.scenes import Box, Scene, base_from_camera, drive
from tofnav_cli.chain import filters
from tofnav_cli.chain.dim_returns import DimRule, dim_obstacle_evidence, dim_rule
from tofnav_cli.chain.dim_returns_reference import whole_image_rule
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


def _rule(config: Config, min_jump_m: float) -> DimRule:
    return dim_rule(config.traversability, config.average_filter, config.pass_through, min_jump_m)


def test_a_dim_return_beside_a_kept_one_across_a_range_jump_is_left_out() -> None:
    points = np.zeros((3, 4, 3), np.float32)
    points[..., 2] = [[2.0, 2.0, 2.0, 2.0], [2.0, 2.6, 2.0, 2.02], [2.0, 2.0, 2.0, 2.0]]
    points[..., 1] = -0.5  # 0.5 m above the camera's axis: y points down, the camera looks along +x
    dim = np.zeros((3, 4), bool)
    dim[1, 1] = dim[1, 3] = True
    camera_in_base = np.array([[0, 0, 1, 0], [-1, 0, 0, 0], [0, -1, 0, 0], [0, 0, 0, 1]], float)
    config = Config()
    config.traversability.dim_obstacle_support = 1
    amplitude = np.where(dim, 50.0, 500.0).astype(np.float32)
    valid = np.ones((3, 4), bool)
    with_jump = dim_obstacle_evidence(valid, ~dim, points, amplitude, camera_in_base, _rule(config, 0.05))
    without = dim_obstacle_evidence(valid, ~dim, points, amplitude, camera_in_base, _rule(config, -1.0))
    assert without.mask[1, 1] and without.mask[1, 3] and without.mask.sum() == 2  # both stand 0.5 m high
    assert with_jump.mask[1, 3] and with_jump.mask.sum() == 1  # 0.6 m jump left out; 2 cm is noise
    np.testing.assert_allclose(with_jump.base[1, 3], [2.02, 0.0, 0.5], atol=1e-6)


def test_the_compiled_rule_marks_the_pixels_of_the_whole_image_rule() -> None:
    """Random frames of dim and bright returns over steps, jumps, NaN and out-of-reach points."""
    raw, _, _ = drive(Scene(boxes=[BOX, Box((2.5, 0.3, 0.0), (2.7, 0.6, 0.04))]), 2, 0.03)
    rng = np.random.default_rng(3)
    b2c = base_from_camera()
    for seed, frame in enumerate(raw):
        points = frame.points.astype(np.float32) * rng.normal(1.0, 0.01, (*frame.points.shape[:2], 1))
        points = points.astype(np.float32)
        points[rng.random(points.shape[:2]) < 0.01] = np.nan
        points[rng.random(points.shape[:2]) < 0.01] *= 3.0  # beyond the pass-through
        amplitude = (frame.amplitude * DARKER * rng.uniform(0.3, 1.5, frame.amplitude.shape)).astype(np.float32)
        returned = amplitude >= 200.0
        valid = frame.valid & (rng.random(points.shape[:2]) > 0.02)
        for sigmas, support, jump, scale in ((1.0, 3, 0.15, 20.0), (3.0, 1, -1.0, 20.0), (0.5, 5, 0.05, 0.0)):
            config = _config(sigmas)
            config.traversability.dim_obstacle_support = support
            config.average_filter.noise_scale = scale
            rule = _rule(config, jump)
            got = dim_obstacle_evidence(valid, returned, points, amplitude, b2c, rule)
            want = whole_image_rule(valid, returned, points, amplitude, b2c, rule)
            assert want.sum() > 0, (seed, sigmas)
            np.testing.assert_array_equal(got.mask, want)
            _, _, base = filters.pass_through_to_base(got.mask, points, 0.0, np.inf, b2c)
            np.testing.assert_array_equal(got.base[got.mask], base[got.mask])
            np.testing.assert_array_equal(got.points[got.mask], points[got.mask])

import numpy as np
import pytest

from tests.chain.scenes import Box, Pit, Scene, drive, make_frame, pose, truth_cells
from tofnav_cli.chain import stages
from tofnav_cli.chain.pipeline import Chain, RunState, chain_stages, grid_stages, knn_stages, open3d_stages, run_chain
from tofnav_cli.config import Config
from tofnav_cli.core.frames import ToFFrame
from tofnav_cli.core.transforms import TransformBuffer
from tofnav_cli.errors import InputError
from tofnav_cli.evaluation.score import RunAccumulator
from tofnav_cli.evaluation.truth_files import TruthGrid

SCENE = Scene(
    boxes=[
        Box((1.2, -0.5, 0.0), (1.5, -0.2, 0.3)),
        Box((2.6, -1.5, 0.0), (2.8, 1.5, 1.0)),
        Box((1.6, 0.4, 0.0), (1.7, 0.5, 0.8)),
    ],
    pits=[Pit((0.9, 0.1), (1.3, 0.5), 0.3)],
)


def _drive(scene: Scene, n: int, config: Config):
    frames, tf, hits = drive(scene, n, 0.03)
    return list(run_chain(frames, tf, config)), hits


def test_chain_end_to_end_scores_obstacles_and_finds_the_hole() -> None:
    results, hits = _drive(SCENE, 14, Config())
    origin, shape = (-2.0, -3.0), (120, 140)
    obstacles, holes_, seen = truth_cells(SCENE, hits, 0.05, origin, shape)
    acc = RunAccumulator(TruthGrid(0.05, origin, obstacles, holes_, seen))
    for r, (labels, _) in zip(results, hits, strict=True):
        acc.add_frame(r.costmap.cell_centres(r.costmap.lethal), r.costmap.cell_centres(r.costmap.holes), True)
        acc.add_labels(r.labels, labels)
    score = acc.result()
    assert score["obstacle_cells"]["precision"] >= 0.95
    assert score["obstacle_cells"]["f1"] >= 0.7
    assert score["holes"]["detected"] == score["holes"]["in_view"] == 1
    assert score["pixel_obstacle"]["precision"] >= 0.95
    last = results[-1]
    assert set(last.ms) == set(Chain(Config()).stage_names)
    assert last.costmap.costs.dtype == np.uint8 and last.costmap.costs.shape == (200, 200)


def test_flat_ground_gives_no_holes_and_no_obstacles() -> None:
    results, _ = _drive(Scene(), 12, Config())
    assert all(r.holes.cells_xy.shape[0] == 0 for r in results)
    assert all(not any(z.hole for z in r.holes.zones) for r in results)
    assert sum(int(r.costmap.lethal.sum()) for r in results) == 0


def test_knn_variant_runs_the_thesis_order() -> None:
    cfg = Config()
    cfg.normals.method = "knn"
    names = Chain(cfg).stage_names
    assert names.index("voxel") < names.index("outliers") < names.index("normals") < names.index("classify")
    results, _ = _drive(SCENE, 2, cfg)
    assert results[-1].counts["obstacle_points"] > 0


def test_degenerate_frames_pass_through_counted() -> None:
    cfg = Config()
    chain = Chain(cfg)
    f, _, _ = make_frame(Scene(), pose(0, 0, 0))
    nan = ToFFrame.from_points(1, "camera", np.full((204, 204, 3), np.nan), camera=f.camera)
    zero_amp = ToFFrame.from_points(2, "camera", f.points, np.zeros((204, 204)), camera=f.camera)
    empty = ToFFrame.from_points(3, "camera", np.zeros((0, 3)))
    for frame in (nan, zero_amp, empty):
        r = chain.process(frame, pose(0, 0, 0) @ np.eye(4) if False else _bfc(), np.eye(4))
        assert r.counts["pass_through"] == 0
        assert r.counts["obstacle_points"] == 0


def _bfc():
    from tests.chain.scenes import base_from_camera

    return base_from_camera()


def test_unorganized_cloud_skips_grid_stages() -> None:
    f, _, _ = make_frame(Scene(boxes=[Box((1.0, -0.3, 0), (1.3, 0.3, 0.4))]), pose(0, 0, 0))
    flat = ToFFrame.from_points(0, "camera", f.points[f.valid], f.amplitude[f.valid])
    r = Chain(Config()).process(flat, _bfc(), np.eye(4))
    assert {"average", "jump_edge", "normals(grid)", "missing_ground"} <= set(r.skipped)
    assert r.counts["obstacle_points"] > 0


def test_missing_transform_is_one_input_error() -> None:
    f, _, _ = make_frame(Scene(), pose(0, 0, 0))
    with pytest.raises(InputError, match=r"frame 0 .*odom <- base_footprint <- camera"):
        list(run_chain([f], TransformBuffer(), Config()))


@pytest.mark.parametrize("method", ["grid", "knn", "open3d"])
def test_the_chain_leaves_its_input_frames_as_they_were(method: str) -> None:
    cfg = Config()
    cfg.normals.method = method
    f, _, _ = make_frame(SCENE, pose(0, 0, 0))
    frame = ToFFrame.from_points(0, "camera", f.points, f.amplitude)
    before = (frame.points.copy(), frame.amplitude.copy(), frame.valid.copy())
    chain = Chain(cfg, f.camera)
    for _ in range(3):
        r = chain.process(frame, _bfc(), np.eye(4))
    assert frame.camera is None
    for was, now in zip(before, (frame.points, frame.amplitude, frame.valid), strict=True):
        np.testing.assert_array_equal(was, now)
    assert r.counts["pass_through"] > 0 and not r.skipped  # the run's camera made the frame organized


def test_each_variant_is_one_typed_stage_list() -> None:
    cfg = Config()
    cfg.average_filter.enabled = False
    cfg.outliers.enabled = False
    state = RunState.from_config(cfg)
    expected = {
        grid_stages: ("amplitude", "jump_edge", "pass_through", "normals", "classify", "voxel", "dim_obstacles"),
        knn_stages: ("amplitude", "jump_edge", "pass_through", "voxel", "normals", "classify"),
        open3d_stages: ("amplitude", "jump_edge", "pass_through", "voxel", "normals", "classify"),
    }
    for factory, names in expected.items():
        assert factory(cfg, state).names == names
    assert chain_stages(cfg, state).names[-2:] == ("holes", "costmap")
    assert set(chain_stages(cfg, state).unorganized_skips) == {
        "jump_edge",
        "normals(grid)",
        "dim_obstacles",
        "missing_ground",
    }


def test_a_stage_returns_new_values_and_leaves_its_input() -> None:
    f, _, _ = make_frame(SCENE, pose(0, 0, 0))
    view = stages.FrameView(f, f.camera, _bfc(), _bfc())
    pixels = stages.initial_pixels(f)
    valid = pixels.valid.copy()
    kept = stages.amplitude(view, pixels, Config().amplitude_filter)
    in_base = stages.pass_through(view, kept, Config().pass_through)
    np.testing.assert_array_equal(pixels.valid, valid)
    assert kept.valid is not pixels.valid and kept.count() <= pixels.count()
    assert in_base.base.shape == (*f.points.shape[:2], 3)
    assert in_base.returned is kept.returned

"""scripts/quality_matrix.py on real runs: pooling, the spread over the seeds, the bootstrap interval,
convergence and the score cache.

Two tuning seeds of the random layout, 6 frames on a 48 x 48 camera (seed 0 sees holes and no obstacle,
seed 1 both), through the script's own synthesis, ``tofnav process`` and ``tofnav evaluate``.
"""

from __future__ import annotations

import json
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest

from tests.scripts.quality_matrix_module import load_quality_matrix
from tests.synth.small_camera import tiny_config
from tofnav_cli.evaluation.score import cell_score, pooled

SEEDS, FRAMES, FLAT_FRAMES = (0, 1), 6, 2


@pytest.fixture(scope="module")
def qm() -> ModuleType:
    return load_quality_matrix()


@pytest.fixture(scope="module")
def work(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("qm")


@pytest.fixture(scope="module")
def runs(qm: ModuleType, work: Path) -> list[dict[str, Any]]:
    cell = qm.Cell("none", qm.ARTIFACTS["none"][0], "thesis", "depth")
    return [qm.run_cell(cell, seed, work, FRAMES, FLAT_FRAMES, ["grid"], render=tiny_config()) for seed in SEEDS]


def _scene(run: dict[str, Any], key: str) -> Any:
    return cell_score(run["grid"]["scene"][key])


def test_the_runs_see_something_to_pool(runs: list[dict[str, Any]]) -> None:
    obstacles = [_scene(r, "obstacle_cells").truth for r in runs]
    holes = [_scene(r, "hole_cells").truth for r in runs]
    assert obstacles[0] == 0 and obstacles[1] > 0 and holes[0] > 0  # one seed without obstacles: its F1 is none


def test_pooled_is_tofnav_evaluates_pooling(qm: ModuleType, runs: list[dict[str, Any]]) -> None:
    s = qm.pooled(runs, "grid")
    obstacles = pooled([_scene(r, "obstacle_cells") for r in runs])
    holes = pooled([_scene(r, "hole_cells") for r in runs])
    well = pooled([_scene(r, "obstacle_cells_well_seen") for r in runs])
    assert (s["precision"], s["recall"], s["f1"]) == pytest.approx(
        (obstacles.precision, obstacles.recall, obstacles.f1)
    )
    assert s["hole_recall"] == pytest.approx(holes.recall) and s["true_hole_cells"] == holes.truth
    assert s["well_seen_cells"] == well.truth  # a 48-pixel camera sees no cell 20 times: none asked
    assert s["well_recall"] is None if well.truth == 0 else s["well_recall"] == pytest.approx(well.recall)
    flat = sum(r["grid"]["flat"]["frames_without_hole"] for r in runs)
    assert s["clear_frames"] == flat == len(SEEDS) * FLAT_FRAMES


def test_spread_over_the_seeds_and_bootstrap_interval(qm: ModuleType, runs: list[dict[str, Any]]) -> None:
    spread = qm.spreads(runs, "grid")
    f1 = [_scene(r, "obstacle_cells") for r in runs]
    f1_seeds = [s.f1 for s in f1 if s.truth]
    assert (spread["f1"].seed_min, spread["f1"].seed_max) == pytest.approx((min(f1_seeds), max(f1_seeds)))
    recalls = [_scene(r, "hole_cells").recall for r in runs if _scene(r, "hole_cells").truth]
    h = spread["hole_recall"]
    assert (h.seed_min, h.seed_max) == pytest.approx((min(recalls), max(recalls)))
    # a pooled recall lies between its seeds' recalls, whatever seeds a draw pools
    assert h.seed_min <= h.low <= h.pooled <= h.high <= h.seed_max
    assert spread["f1"].low <= spread["f1"].pooled <= spread["f1"].high
    assert qm.spreads(runs, "grid") == spread  # the draws are fixed
    one = qm.spreads(runs[1:], "grid")["hole_recall"]
    assert one.low == one.high == one.pooled == one.seed_min == one.seed_max


def test_convergence_steps_pool_the_first_seeds(qm: ModuleType, runs: list[dict[str, Any]]) -> None:
    steps = qm.convergence(runs, "grid", [1, 2, 5])
    assert [n for n, _ in steps] == [1, 2]  # 5 seeds are not there
    assert steps[0][1] == qm.pooled(runs[:1], "grid") and steps[1][1] == qm.pooled(runs, "grid")
    change = abs(steps[1][1]["hole_recall"] - steps[0][1]["hole_recall"])
    assert qm.last_change(steps, "hole_recall") == pytest.approx(change)
    assert qm.last_change(steps, "f1") is None  # seed 0 alone has no obstacle to find
    cell = qm.Cell("none", qm.ARTIFACTS["none"][0], "thesis", "depth")
    row = qm.Row(cell, {"grid": qm.pooled(runs, "grid")}, qm.spreads(runs, "grid"), steps)
    text = qm.convergence_markdown([row], "grid")
    assert f"hole-cell recall {change:.3f} (none, CamCube model, thesis, depth)" in text
    assert "(1 -> 2 seeds, grid)" in text and "F1 over 1 / 2 seeds" in text
    assert json.loads(json.dumps(row.to_json()))["convergence"][1]["seeds"] == 2


def test_cached_scores_are_read_back_and_older_ones_too(qm: ModuleType, runs: list[dict[str, Any]], work: Path) -> None:
    cell = qm.Cell("none", qm.ARTIFACTS["none"][0], "thesis", "depth")
    caches = [qm.cache_path(work, cell, seed, FRAMES, FLAT_FRAMES) for seed in SEEDS]
    assert [qm.read_cache(c) for c in caches] == runs
    before = [c.stat().st_mtime_ns for c in caches]
    got = qm.run_units([(cell, s) for s in SEEDS], work, FRAMES, FLAT_FRAMES, ["grid"], jobs=2)
    assert [got[(cell.key, s)] for s in SEEDS] == runs and [c.stat().st_mtime_ns for c in caches] == before
    # scores kept before the well-seen figure existed: the other figures as they were, that one not measured
    older = json.loads(json.dumps(runs))
    for run in older:
        del run["grid"]["scene"]["obstacle_cells_well_seen"]
    new, old = qm.pooled(runs, "grid"), qm.pooled(older, "grid")
    assert old["well_recall"] is None and old["well_seen_cells"] is None
    assert {k: v for k, v in old.items() if "well" not in k} == {k: v for k, v in new.items() if "well" not in k}
    caches[0].write_text('{"grid": {"scene"', encoding="utf-8")  # another run writing it: not cached
    assert qm.read_cache(caches[0]) == {}

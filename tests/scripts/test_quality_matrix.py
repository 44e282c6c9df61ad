"""scripts/quality_matrix.py: its cells, the held-out seeds, pooled scores and the table."""

from __future__ import annotations

from pathlib import Path
from types import ModuleType
from typing import Any

import pytest

from tests.scripts.quality_matrix_module import load_quality_matrix


@pytest.fixture(scope="module")
def qm() -> ModuleType:
    return load_quality_matrix()


def _run(det: int, tp: int, found: int, truth: int, holes: tuple[int, int], flat: tuple[int, int]) -> dict[str, Any]:
    scene = {
        "obstacle_cells": {"detected": det, "true_positive_detections": tp, "found_truth": found, "truth": truth},
        "hole_cells": {"found_truth": holes[0], "truth": holes[1]},
        "false_hole_frames": 0,
        "frames_without_hole": 0,
    }
    ground = {"false_hole_frames": flat[0], "frames_without_hole": flat[1]}
    return {"grid": {"scene": scene, "flat": ground}}


def test_seeds_tune_and_report_are_apart(qm: ModuleType) -> None:
    assert qm._seeds(["tune"]) == list(range(10)) and qm._seeds(["report"]) == list(range(100, 120))
    assert not set(qm.TUNE_SEEDS) & set(qm.REPORT_SEEDS)
    assert qm._seeds(["3", "report"])[:2] == [3, 100]


def test_cells_one_axis_at_a_time_and_full(qm: ModuleType) -> None:
    axes = qm.cells(["none", "wiggle"], ["thesis", "high"], ["depth", "raw"], full=False, top_only=False)
    assert len(axes) == 1 + 3 + 3  # every level at thesis / depth, then every other mounting x kind
    assert {(c.mounting, c.kind) for c in axes if c.artifact == "wiggle"} == {("thesis", "depth")}
    full = qm.cells(["wiggle", "speed"], ["thesis", "high"], ["depth", "raw"], full=True, top_only=True)
    # speeds are not raw captures (no odometry in a capture)
    assert len(full) == 4 + 2 and all(not (c.kind == "raw" and c.artifact == "speed") for c in full)
    assert all(c.level == qm.ARTIFACTS[c.artifact][-1] for c in full)


def test_highest_levels_merge_every_sensor_artifact(qm: ModuleType) -> None:
    merged = qm.ARTIFACTS["all"][0].artifacts
    assert merged["noise_m"] == 0.03 and merged["flying_fraction"] == 1.0 and merged["multipath_m"] == 0.06


def test_pooled_counts_over_seeds_and_failures(qm: ModuleType) -> None:
    runs = [_run(10, 9, 9, 10, (5, 10), (0, 10)), _run(10, 10, 10, 10, (4, 10), (1, 10))]
    s = qm.pooled(runs, "grid")
    assert s["precision"] == pytest.approx(0.95) and s["recall"] == pytest.approx(0.95)
    assert s["f1"] == pytest.approx(0.95) and s["hole_recall"] == pytest.approx(0.45)
    assert s["false_hole_rate"] == pytest.approx(0.05)
    assert qm.failures(s) == ["holes", "flat"]
    nothing = qm.pooled([_run(0, 0, 0, 0, (0, 0), (0, 0))], "grid")
    assert nothing["f1"] is None and nothing["hole_recall"] is None and qm.failures(nothing) == []


def test_hole_cell_precision_is_pooled_from_the_detections(qm: ModuleType) -> None:
    runs = [_run(10, 10, 10, 10, (9, 10), (0, 10)), _run(10, 10, 10, 10, (9, 10), (0, 10))]
    runs[0]["grid"]["scene"]["hole_cells"].update(detected=10, true_positive_detections=9)
    runs[1]["grid"]["scene"]["hole_cells"].update(detected=30, true_positive_detections=15)
    assert qm.pooled(runs, "grid")["hole_precision"] == pytest.approx(24 / 40)
    # scores kept without the detections: no figure rather than a wrong one
    assert qm.pooled([_run(10, 10, 10, 10, (9, 10), (0, 10))], "grid")["hole_precision"] is None


def test_markdown_table_has_the_extra_chains(qm: ModuleType) -> None:
    cell = qm.Cell("wiggle", qm.ARTIFACTS["wiggle"][0], "thesis", "depth")
    runs = [_run(10, 10, 10, 10, (9, 10), (0, 10))]
    s = qm.pooled(runs, "grid")
    row = qm.Row(cell, {"grid": s, "knn": s, "open3d": s}, qm.spreads(runs, "grid"), qm.convergence(runs, "grid"))
    text = qm.markdown([row], ["grid", "knn", "open3d"])
    head, rule, line = text.splitlines()
    assert "knn: F1" in head and "open3d: F1" in head and head.count("|") == rule.count("|") == line.count("|")
    assert "| 1.000 / 1.000 / 1.000 | 1.000 .. 1.000 [1.000, 1.000] | - / - | 0.900 |" in line
    assert line.endswith("| 0 / 10 | 1.000 / 0.900 / 0 | 1.000 / 0.900 / 0 | none |")


def test_grid_noise_is_the_grid_chain_with_the_derived_threshold(qm: ModuleType) -> None:
    noise, grid = qm._config("grid-noise"), qm._config("grid")
    assert (noise.normals.method, noise.amplitude_filter.mode) == ("grid", "noise")
    assert (grid.normals.method, grid.amplitude_filter.mode) == ("grid", "threshold")
    assert qm._config("knn").normals.method == "knn"


def test_config_file_sets_every_chain_and_keeps_its_scores_apart(qm: ModuleType, tmp_path: Path) -> None:
    toml = tmp_path / "far.toml"
    toml.write_text("[holes]\nfar_ray_end_sigmas = 2.5\n", encoding="utf-8")
    assert qm._config("grid-noise", base=toml).holes.far_ray_end_sigmas == 2.5
    assert qm._config("grid").holes.far_ray_end_sigmas != 2.5
    cell = qm.cells(["none"], ["thesis"], ["depth"], False, top_only=True)[0]
    default, tagged = qm.cache_path(tmp_path, cell, 100, 60, 30), qm.cache_path(tmp_path, cell, 100, 60, 30, toml)
    assert default != tagged and default.parent == tagged.parent
    toml.write_text("[holes]\nfar_ray_end_sigmas = 3.0\n", encoding="utf-8")
    assert qm.cache_path(tmp_path, cell, 100, 60, 30, toml) != tagged

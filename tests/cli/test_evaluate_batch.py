"""tofnav evaluate over a batch directory, truths matched by digest or name; runs against the wrong truth."""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import pytest
from typer.testing import CliRunner

from tests.chain.recordings import write_recording
from tests.chain.scenes import Scene
from tests.cli.test_process_evaluate import SCENE
from tofnav_cli.cli.app import app

runner = CliRunner()


@pytest.fixture(scope="module")
def batch(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, Path]:
    """Two recordings processed as a batch into runs/, their truths gathered in truths/."""
    base = tmp_path_factory.mktemp("batch")
    inputs, truths, runs = base / "inputs", base / "truths", base / "runs"
    inputs.mkdir()
    truths.mkdir()
    write_recording(inputs / "a.mcap", SCENE, 4)
    write_recording(inputs / "b.mcap", SCENE, 4, step_m=0.1)  # a longer drive: another F1 than a
    for name in ("a", "b"):
        shutil.copytree(inputs / f"{name}.mcap.truth", truths / f"{name}.mcap.truth")
    args = ["process", "bag", str(inputs / "a.mcap"), str(inputs / "b.mcap"), "-o", f"{runs}/", "--jobs", "1"]
    done = runner.invoke(app, args)
    assert done.exit_code == 0, done.output
    return runs, truths, inputs


def _json(args: list[str]) -> dict[str, object]:
    result = runner.invoke(app, [*args, "--json"])
    assert result.exit_code == 0, result.output
    out: dict[str, object] = json.loads(result.stdout)
    return out


def test_a_batch_scores_into_one_table_with_a_pooled_total(batch: tuple[Path, Path, Path], tmp_path: Path) -> None:
    runs, truths, _ = batch
    table = tmp_path / "scores.csv"
    out = _json(["evaluate", f"{runs}/", "--truth-dir", str(truths), "-o", str(table)])
    rows = out["runs"]
    assert isinstance(rows, list) and [Path(r["run"]).name for r in rows] == ["a.mcap", "b.mcap"]
    assert [r["matched_by"] for r in rows] == ["digest", "digest"]
    assert [Path(r["truth"]).name for r in rows] == ["a.mcap.truth", "b.mcap.truth"]
    single = _json(["evaluate", str(runs / "b.mcap"), "--truth", str(truths / "b.mcap.truth")])
    assert rows[1]["scores"]["obstacle_cells"] == single["obstacle_cells"]
    total = out["total"]
    assert isinstance(total, dict)
    for key in ("obstacle_detected", "obstacle_true", "obstacle_found", "hole_cell_true", "holes_in_view"):
        assert total[key] == sum(r[key] for r in rows), key
    assert total["obstacle_true"] > 0
    found = sum(r["obstacle_found"] for r in rows)
    assert total["obstacle_recall"] == pytest.approx(found / total["obstacle_true"])
    with table.open() as handle:
        written = list(csv.DictReader(handle))
    assert [row["run"] for row in written] == [str(runs / "a.mcap"), str(runs / "b.mcap"), "total"]
    assert written[2]["obstacle_true"] == str(total["obstacle_true"])
    printed = runner.invoke(app, ["evaluate", f"{runs}/", "--truth-dir", str(truths)])
    assert printed.exit_code == 0 and "a.mcap" in printed.stdout and "total" in printed.stdout


def test_the_batch_pools_the_well_seen_cells_of_its_runs(batch: tuple[Path, Path, Path], tmp_path: Path) -> None:
    runs, truths, _ = batch
    table = tmp_path / "scores.csv"
    out = _json(["evaluate", f"{runs}/", "--truth-dir", str(truths), "-o", str(table)])
    rows, total = out["runs"], out["total"]
    assert isinstance(rows, list) and isinstance(total, dict)
    each = [r["scores"]["obstacle_cells_well_seen"] for r in rows]
    for key, field in (("true", "truth"), ("found", "found_truth"), ("detected", "detected")):
        assert [r[f"obstacle_well_seen_{key}"] for r in rows] == [w[field] for w in each]
        assert total[f"obstacle_well_seen_{key}"] == sum(w[field] for w in each)
    assert 0 < total["obstacle_well_seen_true"] <= total["obstacle_true"]
    found, true = total["obstacle_well_seen_found"], total["obstacle_well_seen_true"]
    assert total["obstacle_well_seen_recall"] == pytest.approx(found / true)
    with table.open() as handle:
        written = list(csv.DictReader(handle))
    assert written[2]["obstacle_well_seen_true"] == str(true)
    printed = runner.invoke(app, ["evaluate", f"{runs}/", "--truth-dir", str(truths)])
    assert printed.exit_code == 0 and f"R {total['obstacle_well_seen_recall']:.3f}" in printed.stdout


def test_min_f1_gates_the_batch_naming_the_runs_below(batch: tuple[Path, Path, Path]) -> None:
    runs, truths, _ = batch
    out = _json(["evaluate", f"{runs}/", "--truth-dir", str(truths)])
    f1 = sorted((r["obstacle_f1"], r["run"]) for r in out["runs"])  # type: ignore[union-attr]
    between = (f1[0][0] + f1[1][0]) / 2
    assert f1[0][0] < between < f1[1][0]
    gated = runner.invoke(app, ["evaluate", f"{runs}/", "--truth-dir", str(truths), "--min-f1", f"{between:.6f}"])
    assert gated.exit_code == 1
    lines = gated.stderr.splitlines()
    assert len(lines) == 1 and "1 of 2 runs" in lines[0] and f1[0][1] in lines[0] and f1[1][1] not in lines[0]
    passed = runner.invoke(app, ["evaluate", f"{runs}/", "--truth-dir", str(truths), "--min-f1", f"{f1[0][0] / 2}"])
    assert passed.exit_code == 0, passed.output


def test_truths_without_a_digest_are_matched_by_name(batch: tuple[Path, Path, Path], tmp_path: Path) -> None:
    runs, truths, _ = batch
    old = tmp_path / "old"
    shutil.copytree(truths / "a.mcap.truth", old / "a.mcap.truth")
    meta_path = old / "a.mcap.truth" / "truth.json"
    meta = json.loads(meta_path.read_text())
    del meta["recording_digest"], meta["recording"]
    meta_path.write_text(json.dumps(meta))
    result = runner.invoke(app, ["evaluate", f"{runs}/", "--truth-dir", str(old), "--json"])
    assert result.exit_code == 0, result.output
    rows = json.loads(result.stdout)["runs"]
    assert [(Path(r["run"]).name, r["matched_by"]) for r in rows] == [("a.mcap", "name"), ("b.mcap", None)]
    assert "b.mcap: no truth in" in result.stderr and "not scored" in result.stderr


def test_the_truth_of_another_recording_is_refused_unless_forced(batch: tuple[Path, Path, Path]) -> None:
    runs, truths, _ = batch
    args = ["evaluate", str(runs / "a.mcap"), "--truth", str(truths / "b.mcap.truth")]
    refused = runner.invoke(app, args)
    assert refused.exit_code == 2
    lines = refused.stderr.splitlines()
    assert len(lines) == 1 and "a.mcap" in lines[0] and "b.mcap.truth" in lines[0]
    assert lines[0].count("sha256:") == 2 and "--force" in lines[0]
    forced = runner.invoke(app, [*args, "--force"])
    assert forced.exit_code == 0, forced.output


def test_a_batch_whose_runs_named_after_truths_of_others_is_refused(
    batch: tuple[Path, Path, Path], tmp_path: Path
) -> None:
    runs, truths, _ = batch
    swapped = tmp_path / "swapped"
    shutil.copytree(truths / "b.mcap.truth", swapped / "a.mcap.truth")
    meta_path = swapped / "a.mcap.truth" / "truth.json"
    meta = json.loads(meta_path.read_text())
    meta["recording"] = "a.mcap"  # the name of a's recording, the digest of b's
    meta_path.write_text(json.dumps(meta))
    refused = runner.invoke(app, ["evaluate", f"{runs}/", "--truth-dir", str(swapped)])
    assert refused.exit_code == 2 and refused.stderr.count("sha256:") == 2, refused.output


def test_a_scene_without_obstacles_says_so(tmp_path: Path) -> None:
    rec = tmp_path / "empty.mcap"
    write_recording(rec, Scene(), 3)
    run = tmp_path / "run.mcap"
    assert runner.invoke(app, ["process", "bag", str(rec), "-o", str(run)]).exit_code == 0
    args = ["evaluate", str(run), "--truth", f"{rec}.truth"]
    scores = _json(args)
    obstacle = scores["obstacle_cells"]
    assert isinstance(obstacle, dict) and obstacle["nothing_to_find"] and obstacle["truth"] == 0
    printed = runner.invoke(app, args)
    assert printed.exit_code == 0, printed.output
    row = next(line for line in printed.stdout.splitlines() if "obstacle cells" in line)
    assert "1.000" not in row and f" {obstacle['detected']} " in row
    assert "obstacle cells: no obstacles to find" in printed.stdout


def test_one_run_shows_detected_and_true_counts(batch: tuple[Path, Path, Path], tmp_path: Path) -> None:
    runs, truths, _ = batch
    args = ["evaluate", str(runs / "a.mcap"), "--truth", str(truths / "a.mcap.truth")]
    scores = _json(args)
    printed = runner.invoke(app, args)
    obstacle = scores["obstacle_cells"]
    assert isinstance(obstacle, dict)
    line = next(line for line in printed.stdout.splitlines() if "obstacle cells" in line)
    for value in (f"{obstacle['precision']:.3f}", str(obstacle["detected"]), str(obstacle["truth"])):
        assert value in line
    assert scores["same_recording"] is True
    refused = runner.invoke(app, [*args, "-o", str(tmp_path / "scores.txt")])
    assert refused.exit_code == 2 and "expected FILE.csv" in refused.stderr

"""Building blocks of the demo: the courtyard to a path, PNG pictures of a few frames."""

from __future__ import annotations

from pathlib import Path

from tests.report.readers import check_page, colour_bars, legend
from tofnav_cli.config import Config
from tofnav_cli.report.dataset_preview import preview_figures, write_preview_pngs
from tofnav_cli.report.html import Section, render_report
from tofnav_cli.synth.generate import synthesize, synthesize_courtyard
from tofnav_cli.synth.truth import GroundTruth

PNG = b"\x89PNG\r\n\x1a\n"


def test_courtyard_to_a_path_returns_its_truth(tmp_path: Path) -> None:
    truth_dir = synthesize_courtyard(tmp_path / "demo.mcap", frames=3, config=Config())
    assert truth_dir == tmp_path / "demo.mcap.truth"
    truth = GroundTruth.load(truth_dir)
    assert truth.scene == "courtyard" and truth.frames == 3
    assert truth.obstacles.any() and truth.holes.any()
    figures = preview_figures(tmp_path / "demo.mcap", count=2)
    assert len(figures) == 2 and all(f.png.startswith(PNG) for f in figures)
    assert figures[0].title == "courtyard: frame 0" and "pose x" in figures[0].caption
    page = tmp_path / "preview.html"
    page.write_text(render_report("preview", {}, [Section("frames", figures=figures)]))
    rendered = check_page(page, tmp_path / "browser")
    for image in rendered.images:
        assert colour_bars(image) == ["amplitude", "depth z [m]"]
        assert legend(image) == ["no surface", "ground", "obstacle", "hole"]


def test_preview_of_a_capture(tmp_path: Path) -> None:
    synthesize("hole", str(tmp_path / "cap"), fmt="camcube", frames=2, config=Config())
    paths = write_preview_pngs(tmp_path / "cap", tmp_path / "png", count=5)
    assert [p.name for p in paths] == ["frame_0.png", "frame_1.png"]
    assert all(p.read_bytes().startswith(PNG) for p in paths)

"""Scene files: every shipped scene loads, bad files fail with the file and the key named."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tofnav_cli.config import Config
from tofnav_cli.errors import InputError
from tofnav_cli.synth.raycast import LABEL_GROUND, LABEL_HOLE, LABEL_OBSTACLE
from tofnav_cli.synth.scenes import datasets_dir, list_scenes, load_scene, max_slope_rad, scene_geometry

REQUIRED = {"flat", "wall", "tree", "stairs", "hole", "courtyard", "flat_high"}


def test_the_required_scenes_ship_and_load() -> None:
    names = {p.stem for p in list_scenes()}
    assert names >= REQUIRED
    for path in list_scenes():
        scene = load_scene(path, Config())
        geometry = scene_geometry(scene, Config())
        assert geometry.surfaces[0].name == "ground"
        assert scene.name == path.stem


def test_labels_of_the_objects() -> None:
    config = Config()
    courtyard = scene_geometry(load_scene("courtyard", config), config)
    labels = {s.name: s.label for s in courtyard.surfaces}
    assert labels["ramp1 top"] == LABEL_GROUND  # 0.15 m over 1.5 m: within the slope limit
    assert labels["ramp1 sides"] == LABEL_OBSTACLE  # its high end is a 0.15 m step
    assert labels["stairs1 step 1"] == LABEL_OBSTACLE
    assert labels["pit"] == LABEL_HOLE and labels["crate"] == LABEL_OBSTACLE
    assert np.degrees(max_slope_rad(config)) > np.degrees(np.arctan2(0.15, 1.5))


def test_mounting_override(tmp_path: Path) -> None:
    high = load_scene("flat_high", Config())
    thesis = load_scene("flat", Config())
    cam_high = next(tf for tf in high.tf_chain if tf.child == "camera")
    cam = next(tf for tf in thesis.tf_chain if tf.child == "camera")
    assert cam_high.translation[2] == pytest.approx(0.5) and cam.translation[2] == 0.0
    assert cam_high.rpy[0] != cam.rpy[0]
    assert Config().frames.tf_chain[2].translation[2] == 0.0  # the configuration is not modified


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "bad.toml"
    path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("[[box]]\ncentre = [1, 0]\nsize = [1, 1, 1]\nalbedo = 3\n", "albedo"),
        ("[[box]]\ncentre = [1, 0]\n", "size"),
        ("[[tree]]\ncentre = [1, 0]\ncolour = 'red'\n", "colour"),
        ("[[wall]]\nstart = [0, 0]\nend = [0, 0]\n", "end"),
        ("[robot]\nwaypoints = [[0, 0], [1]]\n", "waypoints"),
        ("[[mounting]]\nparent = 'base_link'\nchild = 'nowhere'\n", "nowhere"),
        ("[sensor]\nbackground = -1\n", "background"),
        ("frames = 0\n", "frames"),
        ("box = 3\n", "box"),
        ("name = 'x'\n[[hole]\n", "not a valid TOML"),
    ],
)
def test_bad_scene_names_file_and_key(tmp_path: Path, text: str, needle: str) -> None:
    path = _write(tmp_path, text)
    with pytest.raises(InputError) as info:
        load_scene(path, Config())
    assert str(path) in str(info.value) and needle in str(info.value)


def test_unknown_scene_lists_the_known_ones() -> None:
    with pytest.raises(InputError, match=r"known scenes: .*courtyard"):
        load_scene("no_such_scene", Config())


def test_datasets_dir_env_override(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    assert (datasets_dir() / "courtyard.toml").is_file()
    (tmp_path / "mine.toml").write_text("[[tree]]\ncentre = [1, 0]\n", encoding="utf-8")
    monkeypatch.setenv("TOFNAV_DATASETS", str(tmp_path))
    assert [p.stem for p in list_scenes()] == ["mine"]
    assert load_scene("mine", Config()).objects[0]["kind"] == "tree"

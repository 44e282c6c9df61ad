"""Ray casting against the primitive meshes: ranges, normals, labels, albedo and textures."""

from __future__ import annotations

import numpy as np
import pytest

from tofnav_cli.synth import raycast
from tofnav_cli.synth.raycast import LABEL_GROUND, LABEL_HOLE, LABEL_OBSTACLE, SceneGeometry, cast


def test_box_hit_range_normal_and_label() -> None:
    geometry = SceneGeometry([raycast.box("b", (3.0, 0.0), (1.0, 2.0, 1.0), 0.0, LABEL_OBSTACLE, albedo=0.6)])
    hits = cast(geometry, [0.0, 0.0, 0.5], [[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    assert hits.range[0] == pytest.approx(2.5, abs=1e-5)
    assert np.allclose(hits.normal[0], [-1.0, 0.0, 0.0], atol=1e-5)
    assert hits.label[0] == LABEL_OBSTACLE and hits.albedo[0] == pytest.approx(0.6)
    assert hits.cos_incidence[0] == pytest.approx(1.0)
    assert not hits.hit[1] and np.isinf(hits.range[1]) and hits.label[1] == 0 and hits.surface[1] == -1
    assert not hits.hit[2]


def test_rotated_box_and_cylinder() -> None:
    geometry = SceneGeometry(
        [
            raycast.box("b", (3.0, 0.0), (1.0, 1.0, 1.0), np.pi / 4, LABEL_OBSTACLE, albedo=0.5),
            raycast.cylinder("t", (0.0, 4.0), 0.2, 3.0, LABEL_OBSTACLE, albedo=0.3, segments=96),
        ]
    )
    hits = cast(geometry, [0.0, 0.0, 0.5], [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    assert hits.range[0] == pytest.approx(3.0 - np.sqrt(0.5), abs=1e-5)
    assert hits.range[1] == pytest.approx(3.8, abs=2e-3)
    assert hits.surface.tolist() == [0, 1]


def test_ground_with_a_hole_sees_the_pit_floor() -> None:
    rect = [1.0, 2.0, -0.5, 0.5]
    geometry = SceneGeometry(
        [
            raycast.ground_with_holes([-10, 10, -10, 10], [rect], LABEL_GROUND, 0.35),
            raycast.hole_pit("h", rect, 0.5, LABEL_HOLE, 0.3),
        ]
    )
    down = np.array([[0.0, 0.0, -1.0]])
    for x, expected, label in ((0.5, 1.0, LABEL_GROUND), (1.5, 1.5, LABEL_HOLE), (2.5, 1.0, LABEL_GROUND)):
        hits = cast(geometry, [x, 0.0, 1.0], down)
        assert hits.range[0] == pytest.approx(expected, abs=1e-5)
        assert hits.label[0] == label
    # a slanted ray into the hole hits its far wall
    d = np.array([[1.0, 0.0, -1.0]]) / np.sqrt(2.0)
    hits = cast(geometry, [1.2, 0.0, 0.3], d)
    assert hits.label[0] == LABEL_HOLE
    assert (1.2 + hits.range[0] / np.sqrt(2.0)) == pytest.approx(2.0, abs=1e-5)


def test_ramp_top_and_sides() -> None:
    surfaces = raycast.ramp(
        "r",
        (1.0, 0.0),
        0.0,
        2.0,
        1.0,
        height=0.2,
        top_label=LABEL_GROUND,
        side_label=LABEL_OBSTACLE,
        albedo=0.5,
    )
    geometry = SceneGeometry(surfaces)
    hits = cast(geometry, [2.0, 0.0, 1.0], [[0.0, 0.0, -1.0]])
    assert hits.range[0] == pytest.approx(0.9, abs=1e-5) and hits.label[0] == LABEL_GROUND
    hits = cast(geometry, [4.0, 0.0, 0.1], [[-1.0, 0.0, 0.0]])
    assert hits.range[0] == pytest.approx(1.0, abs=1e-5) and hits.label[0] == LABEL_OBSTACLE


def test_texture_albedo_of_a_board() -> None:
    def checker(s: np.ndarray, t: np.ndarray) -> np.ndarray:
        return np.where((np.floor(s / 0.1) + np.floor(t / 0.1)) % 2 == 0, 0.9, 0.1)

    board = raycast.rectangle("board", [2.0, -0.5, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], 5, texture_uv=checker)
    geometry = SceneGeometry([board])
    dirs = np.array([[1.0, 0.0, 0.0]] * 2)
    hits = cast(geometry, np.array([[0.0, -0.45, 0.05], [0.0, -0.35, 0.05]]), dirs)
    assert hits.albedo.tolist() == pytest.approx([0.9, 0.1])
    assert hits.label.tolist() == [5, 5]


def test_max_range_drops_far_hits() -> None:
    geometry = SceneGeometry([raycast.box("b", (10.0, 0.0), (1.0, 1.0, 1.0), 0.0, LABEL_OBSTACLE, albedo=0.5)])
    assert not cast(geometry, [0, 0, 0.5], [[1.0, 0, 0]], max_range=5.0).hit[0]


def test_sampled_footprint_covers_the_box() -> None:
    surface = raycast.box("b", (0.0, 0.0), (1.0, 0.5, 2.0), 0.0, LABEL_OBSTACLE, albedo=0.5)
    points = raycast.sample_surface(surface, 0.025)
    assert points[:, 0].min() == pytest.approx(-0.5) and points[:, 0].max() == pytest.approx(0.5)
    grid = np.zeros((20, 40), bool)
    cols = np.floor((points[:, 0] + 0.5) / 0.025).clip(0, 39).astype(int)
    rows = np.floor((points[:, 1] + 0.25) / 0.025).clip(0, 19).astype(int)
    grid[rows, cols] = True
    assert grid.all()

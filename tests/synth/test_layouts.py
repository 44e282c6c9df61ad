"""Random layouts: deterministic from the seed, every object within its stated range, the path clear."""

from __future__ import annotations

import math

import pytest

from tofnav_cli.config import Config
from tofnav_cli.synth.layouts import CORRIDOR_M, RANGES, random_layout, random_scene
from tofnav_cli.synth.scenes import max_slope_rad, scene_geometry

SEEDS = range(20)


def _within(value: float, key: str) -> bool:
    low, high = RANGES[key]
    return low - 1e-3 <= value <= high + 1e-3


def test_same_seed_same_layout_other_seed_other() -> None:
    assert random_layout(7, Config()) == random_layout(7, Config())
    assert random_layout(7, Config()) != random_layout(8, Config())


@pytest.mark.parametrize("seed", SEEDS)
def test_layout_respects_its_ranges(seed: int) -> None:
    config = Config()
    scene = random_scene(seed, config)
    length = scene.waypoints[-1][0]
    assert scene.waypoints[0] == (0.0, 0.0) and _within(length, "path_length_m")
    by_name = {obj["name"]: obj for obj in scene.objects}
    trunks = [o for o in scene.objects if o["name"].startswith("trunk")]
    boxes = [o for o in scene.objects if o["name"].startswith("box")]
    assert 1 <= len(trunks) + len(boxes) <= RANGES["obstacles"][1]
    for trunk in trunks:
        assert _within(2 * trunk["radius"], "obstacle_size_m") and _within(trunk["height"], "obstacle_size_m")
    for box in boxes:
        assert all(_within(v, "obstacle_size_m") for v in box["size"])
    pits = [o for o in scene.objects if o["kind"] == "hole"]
    assert 1 <= len(pits) <= RANGES["pits"][1]
    for pit in pits:
        assert all(_within(v, "pit_width_m") for v in pit["size"]) and _within(pit["centre"][1], "pit_offset_m")
        # a pit in the corridor lies ahead of the stop point
        clear = abs(pit["centre"][1]) - pit["size"][1] / 2 > CORRIDOR_M
        assert clear or pit["centre"][0] - math.hypot(*pit["size"]) / 2 > length + 0.9
    step = config.traversability.max_step_m
    above, below = by_name["kerb above step"], by_name["kerb below step"]
    assert step < above["size"][2] <= step + RANGES["kerb_margin_m"][1] + 1e-4
    assert step - RANGES["kerb_margin_m"][1] - 1e-4 <= below["size"][2] < step
    for kerb in (above, below):
        assert abs(kerb["centre"][1]) - kerb["size"][1] / 2 >= CORRIDOR_M - 1e-3
    for ramp in (o for o in scene.objects if o["kind"] == "ramp"):
        assert abs(ramp["start"][1]) - ramp["width"] / 2 > CORRIDOR_M or ramp["start"][0] > length + 0.9
    limit = max_slope_rad(config)
    drivable, steep = by_name.get("drivable slope"), by_name.get("steep slope")
    assert drivable is not None or steep is not None
    if drivable is not None:
        assert math.atan2(drivable["height"], drivable["length"]) < limit
    if steep is not None:
        assert math.atan2(steep["height"], steep["length"]) > limit
    stalks = [o for o in scene.objects if o["name"].startswith("grass")]
    if stalks:
        assert RANGES["stalks"][0] <= len(stalks) <= RANGES["stalks"][1]
        assert all(_within(s["radius"], "stalk_radius_m") and _within(s["height"], "stalk_height_m") for s in stalks)
    for obj in trunks + boxes:
        centre = obj["centre"]
        half = obj["radius"] if obj["kind"] == "tree" else math.hypot(*obj["size"][:2]) / 2
        assert abs(centre[1]) - half > CORRIDOR_M or centre[0] - half > length + 0.9


def test_most_layouts_have_a_pit_in_view_early() -> None:
    low, high = RANGES["near_pit_x_m"]
    scenes = [random_scene(s, Config()) for s in SEEDS]
    early = [any(low <= o["centre"][0] <= high for o in scene.objects if o["kind"] == "hole") for scene in scenes]
    assert sum(early) >= 0.8 * len(early)


def test_layouts_hold_every_kind_over_the_seeds() -> None:
    names = [obj["name"] for seed in SEEDS for obj in random_scene(seed, Config()).objects]
    for prefix in ("trunk", "box", "pit", "kerb above", "kerb below", "drivable slope", "steep slope", "grass"):
        assert any(n.startswith(prefix) for n in names), prefix


def test_layout_builds_its_geometry() -> None:
    geometry = scene_geometry(random_scene(3, Config()), Config())
    assert len(geometry.surfaces) > 10

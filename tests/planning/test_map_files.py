from pathlib import Path

import cv2
import numpy as np
import pytest

from tofnav_cli.errors import InputError
from tofnav_cli.mapping.inflation import LETHAL, UNKNOWN
from tofnav_cli.planning.grid import PlanningGrid
from tofnav_cli.planning.map_files import (
    load_costmap_image,
    load_map_yaml,
    occupancy_from_pixels,
    read_pgm,
    write_costmap_pgm,
    write_map_server,
)


def _map(tmp_path: Path, pixels: np.ndarray, mode: str, negate: int = 0, suffix: str = ".pgm") -> Path:
    image = tmp_path / f"m{suffix}"
    if suffix == ".pgm":
        image.write_bytes(
            f"P5\n# made by a test\n{pixels.shape[1]} {pixels.shape[0]}\n255\n".encode() + pixels.tobytes()
        )
    else:
        cv2.imwrite(str(image), pixels)
    yaml = tmp_path / "m.yaml"
    yaml.write_text(
        f"image: {image.name}\nresolution: 0.1\norigin: [1.0, 2.0, 0.0]\nnegate: {negate}\n"
        f"occupied_thresh: 0.65\nfree_thresh: 0.196\nmode: {mode}\n"
    )
    return yaml


def test_trinary_mode_and_row_order(tmp_path: Path) -> None:
    pixels = np.array([[0, 254, 205]], np.uint8).repeat(2, axis=0)
    pixels[0, 1] = 0  # top row = largest y
    grid = load_map_yaml(_map(tmp_path, pixels, "trinary"))
    assert grid.resolution == 0.1
    assert grid.origin == (1.0, 2.0)
    assert grid.costs[1].tolist() == [LETHAL, LETHAL, UNKNOWN]
    assert grid.costs[0].tolist() == [LETHAL, 0, UNKNOWN]
    assert grid.cost_at([[1.15, 2.15]])[0] == LETHAL


def test_negate_flips_meaning(tmp_path: Path) -> None:
    pixels = np.array([[0, 254]], np.uint8)
    grid = load_map_yaml(_map(tmp_path, pixels, "trinary", negate=1))
    assert grid.costs[0].tolist() == [0, LETHAL]


def test_scale_mode_follows_map_server() -> None:
    grey = np.array([[0.0, 254.0, 128.0]])
    occ = occupancy_from_pixels(grey, "scale", negate=False, occupied_thresh=0.65, free_thresh=0.196)
    ratio = ((255 - 128) / 255 - 0.196) / (0.65 - 0.196)
    assert occ[0].tolist() == [100, 0, int(1 + 98 * ratio)]
    assert occupancy_from_pixels(grey, "trinary", negate=False, occupied_thresh=0.65, free_thresh=0.196)[0, 2] == -1


def test_scale_mode_map_gives_intermediate_costs(tmp_path: Path) -> None:
    grid = load_map_yaml(_map(tmp_path, np.array([[128, 0]], np.uint8), "scale"))
    assert 0 < int(grid.costs[0, 0]) < 253
    assert grid.costs[0, 1] == LETHAL


def test_raw_mode_reads_values(tmp_path: Path) -> None:
    grid = load_map_yaml(_map(tmp_path, np.array([[0, 100, 255, 50]], np.uint8), "raw"))
    assert grid.costs[0, :3].tolist() == [0, LETHAL, UNKNOWN]
    assert 100 < int(grid.costs[0, 3]) < 253


def test_png_map(tmp_path: Path) -> None:
    grid = load_map_yaml(_map(tmp_path, np.array([[0, 254]], np.uint8), "trinary", suffix=".png"))
    assert grid.costs[0].tolist() == [LETHAL, 0]


def test_pgm_16_bit_and_ascii(tmp_path: Path) -> None:
    p16 = tmp_path / "a.pgm"
    p16.write_bytes(b"P5\n2 1\n65535\n" + np.array([0, 65535], ">u2").tobytes())
    pixels, maxval, _ = read_pgm(p16)
    assert maxval == 65535 and pixels.tolist() == [[0, 65535]]
    p2 = tmp_path / "b.pgm"
    p2.write_text("P2\n# ascii\n2 1\n255\n0 254\n")
    assert read_pgm(p2)[0].tolist() == [[0, 254]]
    yaml = tmp_path / "m.yaml"
    yaml.write_text("image: a.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n")
    assert load_map_yaml(yaml).costs[0].tolist() == [LETHAL, 0]


def test_costmap_pgm_round_trip(tmp_path: Path) -> None:
    costs = np.arange(256, dtype=np.uint8).reshape(16, 16)
    grid = PlanningGrid(costs, 0.05, (-3.5, 1.25), "odom")
    back = load_costmap_image(write_costmap_pgm(grid, tmp_path / "c.pgm"), 0.1)
    assert np.array_equal(back.costs, costs)
    assert back.resolution == 0.05 and back.origin == (-3.5, 1.25) and back.frame_id == "odom"


@pytest.mark.parametrize("mode", ["trinary", "raw"])
def test_map_server_export_round_trip(tmp_path: Path, mode: str) -> None:
    costs = np.zeros((10, 12), np.uint8)
    costs[2, 3] = LETHAL
    costs[5:, 8:] = UNKNOWN
    costs[0, 0] = 120
    grid = PlanningGrid(costs, 0.05, (1.0, -1.0), "odom")
    back = load_map_yaml(write_map_server(grid, tmp_path / "out.yaml", mode))
    assert back.origin == (1.0, -1.0)
    assert (back.costs == LETHAL).tolist() == (costs == LETHAL).tolist()
    assert (back.costs == UNKNOWN).tolist() == (costs == UNKNOWN).tolist()
    if mode == "raw":
        assert abs(int(back.costs[0, 0]) - 120) <= 3


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("image: [unclosed\n", "not valid YAML"),
        ("- a\n- b\n", "expected a map_server YAML mapping"),
        ("resolution: 0.05\norigin: [0, 0, 0]\n", "missing 'image'"),
        ("image: m.pgm\norigin: [0, 0, 0]\n", "missing 'resolution'"),
        ("image: m.pgm\nresolution: -1\norigin: [0, 0, 0]\n", "'resolution' must be positive"),
        ("image: m.pgm\nresolution: 0.05\norigin: [0, 0]\n", "'origin' must be [x, y, yaw]"),
        (
            "image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nmode: fancy\n",
            "'mode' must be trinary, scale or raw",
        ),
        (
            "image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nfree_thresh: 0.9\n",
            "free_thresh < occupied_thresh",
        ),
        ("image: gone.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n", "gone.pgm"),
    ],
)
def test_malformed_map_yaml(tmp_path: Path, text: str, message: str) -> None:
    (tmp_path / "m.pgm").write_bytes(b"P5\n1 1\n255\n\x00")
    yaml = tmp_path / "bad.yaml"
    yaml.write_text(text)
    with pytest.raises(InputError, match=None) as info:
        load_map_yaml(yaml)
    assert message in str(info.value)


@pytest.mark.parametrize("data", [b"P6\n1 1\n255\n\x00\x00\x00", b"P5\n4 4\n255\n\x00", b"P5\nx 1\n255\n", b""])
def test_malformed_images(tmp_path: Path, data: bytes) -> None:
    image = tmp_path / "m.pgm"
    image.write_bytes(data)
    with pytest.raises(InputError, match=r"m\.pgm"):
        load_costmap_image(image, 0.05)


def test_unreadable_png(tmp_path: Path) -> None:
    image = tmp_path / "m.png"
    image.write_bytes(b"not a png")
    with pytest.raises(InputError, match="not a readable image"):
        load_costmap_image(image, 0.05)

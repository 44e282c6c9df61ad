"""ROS map_server maps (YAML + PGM/PNG) and costmap images, read and written.

map_server semantics (ROS 1 ``image_loader``): the pixel value p (mean of the colour channels,
0..255, scaled from 16 bits when needed) becomes ``occ = (255 - p) / 255`` (``p / 255`` with
``negate: 1``); ``trinary``: occ > occupied_thresh -> 100, occ < free_thresh -> 0, otherwise -1;
``scale``: the same two ends and ``1 + 98 * (occ - free) / (occupied - free)`` between them;
``raw``: the (negated) pixel value itself is the occupancy, values above 100 read as unknown.
The first image row is the top of the map (largest y). Occupancy 0..100 / -1 becomes costmap_2d
values with :func:`tofnav_cli.mapping.inflation.from_occupancy`.

Costmap images hold costmap_2d values 0..255 directly, in the same row order. tofnav writes its
placement into the PGM header as comments (``# tofnav resolution R``, ``# tofnav origin X Y``,
``# tofnav frame F``); an image without them is placed at the origin with the configured resolution.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from tofnav_cli.errors import InputError
from tofnav_cli.mapping.inflation import LETHAL, UNKNOWN, from_occupancy, to_occupancy
from tofnav_cli.planning.grid import PlanningGrid

MAP_MODES = ("trinary", "scale", "raw")


@contextmanager
def _opencv_quiet() -> Iterator[None]:
    """OpenCV logs a decoder's failure on stderr; the InputError says it in one line instead."""
    from cv2.utils import logging

    level = logging.getLogLevel()
    logging.setLogLevel(logging.LOG_LEVEL_SILENT)
    try:
        yield
    finally:
        logging.setLogLevel(level)


def read_pgm(path: Path) -> tuple[npt.NDArray[np.uint16], int, list[str]]:
    """A binary (P5) or ASCII (P2) PGM: pixels, maxval and the header comments."""
    import cv2

    try:
        data = path.read_bytes()
    except OSError as exc:
        raise InputError(f"{path}: cannot read the image ({exc.strerror})") from exc
    if data[:2] not in (b"P5", b"P2"):
        raise InputError(f"{path}: not a PGM image (expected the magic number P5 or P2)")
    with _opencv_quiet():
        image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if image is None or image.ndim != 2:
        raise InputError(f"{path}: not a readable PGM image (a bad header or truncated pixel data)")
    # OpenCV neither scales by the maxval nor returns the comments, which carry tofnav's placement
    comments: list[str] = []
    numbers: list[int] = []
    for token in re.finditer(rb"#([^\r\n]*)|(\S+)", data[2:]):
        if token.group(1) is not None:
            comments.append(token.group(1).decode("utf-8", "replace").strip())
            continue
        numbers.append(int(token.group(2)))
        if len(numbers) == 3:
            break
    return image.astype(np.uint16), numbers[2], comments


def read_image_8bit(path: Path) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64] | None, list[str]]:
    """Grey values 0..255 (channel mean), the alpha channel 0..1 if any, and PGM comments."""
    if path.suffix.lower() in (".pgm", ".pnm"):
        pixels, maxval, comments = read_pgm(path)
        return pixels.astype(np.float64) * (255.0 / maxval), None, comments
    import cv2

    if not path.exists():
        raise InputError(f"{path}: image not found")
    with _opencv_quiet():
        image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise InputError(f"{path}: not a readable image (expected PGM or PNG)")
    scale = 255.0 / 65535.0 if image.dtype == np.uint16 else 1.0
    img = image.astype(np.float64) * scale
    if img.ndim == 2:
        return img, None, []
    alpha = img[:, :, 3] / 255.0 if img.shape[2] == 4 else None
    return img[:, :, :3].mean(axis=2), alpha, []


def occupancy_from_pixels(
    grey: npt.NDArray[np.float64],
    mode: str,
    *,
    negate: bool,
    occupied_thresh: float,
    free_thresh: float,
    alpha: npt.NDArray[np.float64] | None = None,
) -> npt.NDArray[np.int8]:
    """map_server's pixel -> occupancy rule (image row order kept)."""
    value = 255.0 - grey if negate else grey
    if mode == "raw":
        raw = np.rint(value).astype(np.int16)
        out = np.where(raw > 100, -1, raw)
        return out.astype(np.int8)
    occ = (255.0 - value) / 255.0
    out16 = np.full(grey.shape, -1, dtype=np.int16)
    if mode == "scale":
        ratio = (occ - free_thresh) / (occupied_thresh - free_thresh)
        scaled = np.trunc(1.0 + 98.0 * ratio).astype(np.int16)
        middle = np.ones(grey.shape, dtype=bool) if alpha is None else alpha >= 1.0
        out16 = np.where(middle, scaled, -1).astype(np.int16)
    out16[occ > occupied_thresh] = 100
    out16[occ < free_thresh] = 0
    return out16.astype(np.int8)


def _number(meta: dict[str, Any], key: str, path: Path, default: float | None = None) -> float:
    if key not in meta:
        if default is None:
            raise InputError(f"{path}: missing '{key}' (a map_server YAML needs image, resolution and origin)")
        return default
    value = meta[key]
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise InputError(f"{path}: '{key}' must be a number, got {value!r}")
    return float(value)


def load_map_yaml(path: Path) -> PlanningGrid:
    """A ROS map_server map as costmap_2d values (not inflated)."""
    from tofnav_cli.io.yaml_files import read_yaml_mapping

    meta = read_yaml_mapping(path, "map YAML", "a map_server YAML mapping (image, resolution, origin, ...)")
    image = meta.get("image")
    if not isinstance(image, str) or not image:
        raise InputError(f"{path}: missing 'image' (the PGM or PNG file of the map)")
    resolution = _number(meta, "resolution", path)
    if resolution <= 0:
        raise InputError(f"{path}: 'resolution' must be positive, got {resolution}")
    origin = meta.get("origin")
    if (
        not isinstance(origin, list)
        or len(origin) != 3
        or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in origin)
    ):
        raise InputError(f"{path}: 'origin' must be [x, y, yaw], got {origin!r}")
    if abs(float(origin[2])) > 1e-9:
        raise InputError(f"{path}: origin yaw {origin[2]} is not supported (expected 0: an axis-aligned map)")
    negate = meta.get("negate", 0)
    if negate not in (0, 1, True, False):
        raise InputError(f"{path}: 'negate' must be 0 or 1, got {negate!r}")
    occupied = _number(meta, "occupied_thresh", path, 0.65)
    free = _number(meta, "free_thresh", path, 0.196)
    if not 0.0 <= free < occupied <= 1.0:
        raise InputError(f"{path}: expected 0 <= free_thresh < occupied_thresh <= 1, got {free} and {occupied}")
    mode = meta.get("mode", "trinary")
    if mode not in MAP_MODES:
        raise InputError(f"{path}: 'mode' must be trinary, scale or raw, got {mode!r}")
    image_path = Path(image) if Path(image).is_absolute() else path.parent / image
    grey, alpha, _ = read_image_8bit(image_path)
    occupancy = occupancy_from_pixels(
        grey, str(mode), negate=bool(negate), occupied_thresh=occupied, free_thresh=free, alpha=alpha
    )
    costs = from_occupancy(np.flipud(occupancy))
    return PlanningGrid(
        costs=np.ascontiguousarray(costs),
        resolution=resolution,
        origin=(float(origin[0]), float(origin[1])),
        frame_id="map",
        source=str(path),
    )


def load_costmap_image(path: Path, default_resolution: float) -> PlanningGrid:
    """An image of costmap_2d values, placed by its tofnav header comments when it has them."""
    grey, _, comments = read_image_8bit(path)
    resolution = default_resolution
    origin = (0.0, 0.0)
    frame = "map"
    for comment in comments:
        words = comment.split()
        if len(words) < 3 or words[0] != "tofnav":
            continue
        try:
            if words[1] == "resolution":
                resolution = float(words[2])
            elif words[1] == "origin" and len(words) >= 4:
                origin = (float(words[2]), float(words[3]))
            elif words[1] == "frame":
                frame = words[2]
        except ValueError as exc:
            raise InputError(f"{path}: bad header comment '# {comment}' (expected numbers)") from exc
    if not resolution > 0:
        raise InputError(f"{path}: resolution {resolution} must be positive")
    costs = np.clip(np.rint(grey), 0, 255).astype(np.uint8)
    return PlanningGrid(
        costs=np.ascontiguousarray(np.flipud(costs)),
        resolution=resolution,
        origin=origin,
        frame_id=frame,
        source=str(path),
    )


def pgm_bytes(pixels: npt.NDArray[np.uint8], comments: list[str]) -> bytes:
    """A binary 8-bit PGM with header comments."""
    height, width = pixels.shape
    header = "P5\n" + "".join(f"# {c}\n" for c in comments) + f"{width} {height}\n255\n"
    return header.encode("ascii") + np.ascontiguousarray(pixels, dtype=np.uint8).tobytes()


def write_costmap_pgm(grid: PlanningGrid, path: Path) -> Path:
    """The costmap_2d values as a PGM that :func:`load_costmap_image` reads back exactly."""
    from tofnav_cli.io.writer import AtomicFile

    comments = [
        f"tofnav resolution {grid.resolution!r}",
        f"tofnav origin {grid.origin[0]!r} {grid.origin[1]!r}",
        f"tofnav frame {grid.frame_id}",
    ]
    with AtomicFile(path, "wb") as handle:
        handle.write(pgm_bytes(np.flipud(grid.costs), comments))
    return path


def write_map_server(grid: PlanningGrid, yaml_path: Path, mode: str = "trinary") -> Path:
    """Export to map_server YAML + PGM.

    ``trinary`` writes what map_saver writes (occupied 0 = lethal, free 254, unknown 205);
    ``raw`` writes the OccupancyGrid values 0..100 (255 unknown), keeping the inflation costs.
    """
    from tofnav_cli.io.writer import AtomicFile

    if mode not in ("trinary", "raw"):
        raise InputError(f"map export mode {mode!r}: expected trinary or raw")
    image_path = yaml_path.with_suffix(".pgm")
    if mode == "trinary":
        pixels = np.full(grid.costs.shape, 254, dtype=np.uint8)
        pixels[grid.costs == LETHAL] = 0
        pixels[grid.costs == UNKNOWN] = 205
    else:
        occ = to_occupancy(grid.costs).astype(np.int16)
        pixels = np.where(occ < 0, 255, occ).astype(np.uint8)
    with AtomicFile(image_path, "wb") as handle:
        handle.write(pgm_bytes(np.flipud(pixels), [f"tofnav map {grid.frame_id}"]))
    text = (
        f"image: {image_path.name}\n"
        f"mode: {mode}\n"
        f"resolution: {grid.resolution!r}\n"
        f"origin: [{grid.origin[0]!r}, {grid.origin[1]!r}, 0.0]\n"
        "negate: 0\n"
        "occupied_thresh: 0.65\n"
        "free_thresh: 0.196\n"
    )
    with AtomicFile(yaml_path) as handle:
        handle.write(text)
    return yaml_path

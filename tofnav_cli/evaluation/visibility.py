"""Which true obstacle cells the camera saw well enough to tell them from traversable ground.

The truth's ``seen`` grid holds every cell where some camera ray met a surface within the view range,
whatever that surface was. For obstacle cells this is too generous: a wall whose only hits in the view
lie in its bottom few centimetres looks exactly like a step the robot can climb, and the far side of a
box is in its footprint but never in front of the camera. An obstacle cell therefore counts as seen
when a camera ray within the view range met an obstacle surface in that cell higher than the truth's
``max_step_m`` above the ground. Everything is computed from the truth directory alone (per-pixel true
range and labels, true poses, camera model and static transforms), never from a run.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from typing import Any

import numpy as np
import numpy.typing as npt

from tofnav_cli.core.camera import CameraModel
from tofnav_cli.core.transforms import matrix_from_rpy

Matrix = npt.NDArray[np.float64]


def truth_camera(meta: dict[str, Any]) -> CameraModel:
    """The camera model stored in truth.json."""
    c = meta["camera"]
    return CameraModel(
        int(c["width"]),
        int(c["height"]),
        float(c["fx"]),
        float(c["fy"]),
        float(c["cx"]),
        float(c["cy"]),
        tuple(float(v) for v in c.get("distortion", [0.0] * 5)),
    )


def chain_matrix(transforms: list[dict[str, Any]], parent: str, child: str) -> Matrix:
    """parent <- child from the truth's static transforms (a chain of parent -> child edges)."""
    edges = {t["child"]: t for t in transforms}
    m = np.eye(4)
    current = child
    while current != parent:
        if current not in edges:
            raise KeyError(f"no static transform chain from {parent} to {child}")
        t = edges[current]
        m = matrix_from_rpy(t["translation"], t["rpy"]) @ m
        current = t["parent"]
    return m


def _pose(x: float, y: float, yaw: float) -> Matrix:
    m = np.eye(4)
    c, s = np.cos(yaw), np.sin(yaw)
    m[:2, :2] = [[c, -s], [s, c]]
    m[0, 3], m[1, 3] = x, y
    return m


def camera_hits(
    meta: dict[str, Any],
    ranges: npt.NDArray[np.float32],
    view_range_m: float,
    frames: Iterable[int] | None = None,
    base_frame: str = "base_footprint",
    renderer_arithmetic: bool = False,
) -> Iterator[tuple[int, npt.NDArray[np.bool_], Matrix]]:
    """Per truth frame ``k`` (``frames``, default all): the pixels whose true ray met a surface within the
    view range (H x W) and their world points (K x 3, row-major order of those pixels).

    ``renderer_arithmetic``: rays and rotation in float32 as the synthesizer casts them, so that points
    on a cell boundary (a box face at a multiple of the resolution) fall in the cell it put them in.
    """
    camera = truth_camera(meta)
    frame_id = str(meta["camera"].get("frame_id", "camera"))
    base_from_camera = chain_matrix(meta["static_transforms"], base_frame, frame_id)
    rays = camera.pixel_rays()
    rays32 = rays.reshape(-1, 3).astype(np.float32)
    poses = meta["poses"]
    for k in range(len(poses)) if frames is None else frames:
        x, y, yaw = poses[k]
        world_from_camera = _pose(x, y, yaw) @ base_from_camera
        if renderer_arithmetic:
            r32 = np.asarray(ranges[k], np.float32)
            with np.errstate(invalid="ignore"):
                hit = r32 <= view_range_m
            dirs = (rays32 @ world_from_camera[:3, :3].astype(np.float32).T)[hit.reshape(-1)]
            world = world_from_camera[:3, 3] + dirs * r32[hit][:, None]
        else:
            r = np.asarray(ranges[k], np.float64)
            with np.errstate(invalid="ignore"):
                hit = r <= view_range_m
            world = (rays[hit] * r[hit, None]) @ world_from_camera[:3, :3].T + world_from_camera[:3, 3]
        yield k, hit, world


def cells_seen(
    meta: dict[str, Any],
    ranges: npt.NDArray[np.float32],
    cells_of: Any,
    shape: tuple[int, int],
    view_range_m: float,
    frames: Iterable[int] | None = None,
) -> npt.NDArray[np.bool_]:
    """Cells where a true camera ray of ``frames`` met any surface within the view range: the truth's
    ``seen`` grid (the same cells, over every frame), for part of the recording."""
    out = np.zeros(shape, bool)
    for _, _, world in camera_hits(meta, ranges, view_range_m, frames, renderer_arithmetic=True):
        rows, cols = cells_of(world[:, :2])
        out[rows, cols] = True
    return out


def obstacle_returns(
    meta: dict[str, Any],
    labels: npt.NDArray[np.uint8],
    ranges: npt.NDArray[np.float32],
    cells_of: Any,
    shape: tuple[int, int],
    view_range_m: float,
    min_height_m: float,
    obstacle_code: int = 2,
    frames: Iterable[int] | None = None,
    kept: Callable[[int], npt.NDArray[np.bool_] | None] | None = None,
) -> npt.NDArray[np.int64]:
    """Per cell, the true camera hits on an obstacle surface within the view and above the step.

    ``kept(k)``: the pixels of truth frame ``k`` to count (H x W; None: that frame counts none), for
    instance the returns whose amplitude passed a threshold; default every pixel.
    """
    out = np.zeros(shape, np.int64)
    for k, hit, world in camera_hits(meta, ranges, view_range_m, frames):
        wanted = np.asarray(labels[k]) == obstacle_code
        if kept is not None:
            mask = kept(k)
            if mask is None:
                continue
            wanted &= mask
        pick = wanted[hit] & (world[:, 2] > min_height_m)
        rows, cols = cells_of(world[pick, :2])
        np.add.at(out, (rows, cols), 1)
    return out


def truth_obstacle_returns(
    truth: Any,
    frames: Iterable[int] | None = None,
    kept: Callable[[int], npt.NDArray[np.bool_] | None] | None = None,
) -> npt.NDArray[np.int64] | None:
    """``obstacle_returns`` of a truth directory's contents (``truth_files.Truth``) above its
    ``max_step_m``, or None when the truth does not hold what it takes (per-frame labels and ranges,
    camera, static transforms, a pose per frame, the step and the view range)."""
    meta = truth.meta
    needed = ("camera", "static_transforms", "poses", "max_step_m", "view_range_m")
    if truth.labels is None or truth.ranges is None or any(k not in meta for k in needed):
        return None
    if len(meta["poses"]) != truth.labels.shape[0]:
        return None
    return obstacle_returns(
        meta,
        truth.labels,
        truth.ranges,
        truth.grid.cells_of,
        truth.grid.shape,
        float(meta["view_range_m"]),
        float(meta["max_step_m"]),
        truth.label_codes.get("obstacle", 2),
        frames,
        kept,
    )


def hole_closest_ranges(
    meta: dict[str, Any],
    labels: npt.NDArray[np.uint8],
    ranges: npt.NDArray[np.float32],
    grid: Any,
    hole_ids: npt.NDArray[np.int32],
    view_range_m: float,
    hole_code: int = 3,
    frames: Iterable[int] | None = None,
) -> dict[int, float]:
    """Per true hole id, the shortest true range (m) of a camera ray within the view that saw into it.

    ``grid`` has ``origin_xy``, ``resolution`` and ``shape`` (the truth grid); ``hole_ids`` labels its
    holes (0: none), grown so that rays meeting a hole's rim count.
    """
    out: dict[int, float] = {}
    for k, hit, world in camera_hits(meta, ranges, view_range_m, frames):
        into = (np.asarray(labels[k]) == hole_code)[hit]
        if not into.any():
            continue
        xy = world[into, :2]
        r = np.asarray(ranges[k], np.float64)[hit][into]
        cols = np.floor((xy[:, 0] - grid.origin_xy[0]) / grid.resolution).astype(np.intp)
        rows = np.floor((xy[:, 1] - grid.origin_xy[1]) / grid.resolution).astype(np.intp)
        inside = (rows >= 0) & (rows < grid.shape[0]) & (cols >= 0) & (cols < grid.shape[1])
        ids = np.zeros(rows.shape, np.int32)
        ids[inside] = hole_ids[rows[inside], cols[inside]]
        for i in np.unique(ids[ids > 0]):
            nearest = float(r[ids == i].min())
            out[int(i)] = min(out.get(int(i), np.inf), nearest)
    return out

from types import SimpleNamespace

import numpy as np
import pytest

from tofnav_cli.evaluation.score import RunAccumulator
from tofnav_cli.evaluation.visibility import hole_closest_ranges


def _meta() -> dict:
    return {
        "camera": {"width": 4, "height": 3, "fx": 1000.0, "fy": 1000.0, "cx": 1.5, "cy": 1.0, "frame_id": "camera"},
        # camera looking along base x (optical z -> base x, x -> -y, y -> -z)
        "static_transforms": [
            {
                "parent": "base_footprint",
                "child": "camera",
                "translation": [0.0, 0.0, 0.0],
                "rpy": [-np.pi / 2, 0.0, -np.pi / 2],
            }
        ],
        "poses": [[0.0, 0.0, 0.0], [0.5, 0.0, 0.0]],
    }


def _grid() -> SimpleNamespace:
    holes = np.zeros((20, 100), bool)
    holes[8:12, 60:70] = True  # x 3.0 .. 3.5, y -0.1 .. 0.1
    return SimpleNamespace(origin_xy=(0.0, -0.5), resolution=0.05, shape=holes.shape, holes=holes)


def test_closest_range_per_true_hole() -> None:
    grid = _grid()
    ids = grid.holes.astype(np.int32)
    labels = np.full((2, 3, 4), 3, np.uint8)
    ranges = np.full((2, 3, 4), 3.2, np.float32)  # from x = 0 the hole at 3.2 m
    ranges[1] = 2.7  # from x = 0.5: the same place 2.7 m away
    ranges[1, 0, 0] = 9.0  # beyond the view: not counted
    labels[0, 1, 1] = 1  # a ground pixel: not a hole hit
    got = hole_closest_ranges(_meta(), labels, ranges, grid, ids, 5.0)
    assert got == {1: pytest.approx(2.7, abs=1e-3)}


def test_hole_list_in_the_result() -> None:
    grid = _grid()
    grid.obstacles = np.zeros(grid.shape, bool)
    grid.seen = grid.holes.copy()
    grid.cells_of = lambda xy: (
        np.floor((xy[:, 1] + 0.5) / 0.05).astype(np.intp),
        np.floor(xy[:, 0] / 0.05).astype(np.intp),
    )
    acc = RunAccumulator(grid, 1, 1, None, {1: 2.7})  # type: ignore[arg-type]
    acc.add_frame(np.zeros((0, 2)), np.array([[3.22, 0.02]]), True)
    entry = acc.result()["hole_list"]
    assert entry == [{"id": 1, "cells": 40, "in_view": True, "detected": True, "closest_seen_m": 2.7}]

"""The voxel grid's grouping through a hash table gives np.unique's voxel numbers and counts exactly."""

from __future__ import annotations

import numpy as np
import pytest

from tofnav_cli.chain.voxel import group_cells, voxel_keys


def _unique(cells: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    _, inverse, counts = np.unique(cells, axis=0, return_inverse=True, return_counts=True)
    return inverse.reshape(-1), counts


@pytest.mark.parametrize(
    ("points", "spread", "leaf"),
    [(1, 1.0, 0.08), (7, 0.01, 0.08), (5000, 3.0, 0.08), (5000, 3.0, 0.02), (20000, 0.05, 0.02), (3000, 50.0, 0.001)],
)
def test_grouping_equals_np_unique(points: int, spread: float, leaf: float) -> None:
    rng = np.random.default_rng(points)
    cells = voxel_keys(rng.normal(0.0, spread, (points, 3)), leaf)
    inverse, counts = group_cells(cells)
    expected_inverse, expected_counts = _unique(cells)
    assert np.array_equal(inverse, expected_inverse)
    assert np.array_equal(counts, expected_counts)


def test_cells_too_wide_to_pack_fall_back_to_np_unique() -> None:
    cells = np.array([[0, 0, 0], [2**40, 0, 2**40], [0, 0, 0], [-(2**40), 5, 1]], np.int64)
    inverse, counts = group_cells(cells)
    assert inverse.tolist() == [1, 2, 1, 0]
    assert counts.tolist() == [1, 2, 1]

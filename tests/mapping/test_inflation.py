import numpy as np
import pytest

from tofnav_cli.mapping.inflation import (
    FREE,
    INSCRIBED,
    LETHAL,
    UNKNOWN,
    footprint_radii,
    from_occupancy,
    inflate,
    inflation_cost,
    to_occupancy,
)


def test_footprint_radii_of_rectangle() -> None:
    inscribed, circumscribed = footprint_radii([[0.5, 0.3], [0.5, -0.3], [-0.5, -0.3], [-0.5, 0.3]])
    assert inscribed == pytest.approx(0.3)
    assert circumscribed == pytest.approx(np.hypot(0.5, 0.3))


def test_cost_follows_costmap_2d_formula() -> None:
    res, inscribed, factor, radius = 0.05, 0.3, 10.0, 1.0
    grid = np.zeros((81, 81), np.uint8)
    grid[40, 40] = LETHAL
    out = inflate(grid, res, inscribed, radius, factor)
    assert out[40, 40] == LETHAL
    for cells in range(1, 21):
        d = cells * res
        expected = INSCRIBED if d <= inscribed else int(np.floor(252 * np.exp(-factor * (d - inscribed))))
        assert out[40, 40 + cells] == expected
    assert out[40, 40 + 21] == 0  # beyond the inflation radius
    assert inflation_cost(np.array([0.0]), inscribed, factor)[0] == LETHAL


def test_inflation_creates_no_unknown_and_keeps_unknown() -> None:
    grid = np.full((30, 30), UNKNOWN, np.uint8)
    grid[:, :15] = 0
    grid[10, 14] = LETHAL
    out = inflate(grid, 0.05, 0.2, 0.6, 5.0)
    assert (out[:, :15] != UNKNOWN).all()
    assert out[10, 16] == INSCRIBED  # unknown within the inscribed radius becomes inscribed
    assert out[10, 29] == UNKNOWN


def test_occupancy_translation() -> None:
    costs = np.array([0, 1, 128, 252, 253, 254, 255], np.uint8)
    occ = to_occupancy(costs)
    assert occ.tolist() == [0, 1, 50, 98, 99, 100, -1]
    back = from_occupancy(occ)
    assert back[[0, 4, 5, 6]].tolist() == [0, 253, 254, 255]
    assert np.all(to_occupancy(back) == occ)


def test_the_cost_table_gives_the_per_cell_formula() -> None:
    from scipy import ndimage

    rng = np.random.default_rng(11)
    for trial in range(60):
        rows, cols = (int(v) for v in rng.integers(1, 120, 2))
        costs = rng.choice(np.array([FREE, 10, 100, 252, INSCRIBED, LETHAL, UNKNOWN], np.uint8), size=(rows, cols))
        if trial % 4 == 0:
            costs[costs == LETHAL] = FREE
            costs[int(rng.integers(rows)), int(rng.integers(cols))] = LETHAL
        resolution = float(rng.choice([0.025, 0.05, 0.3]))
        inscribed, radius, scaling = float(rng.uniform(0, 0.5)), float(rng.choice([0.0, 0.8, 3.0, 50.0])), 10.0
        distance = ndimage.distance_transform_edt(costs != LETHAL) * resolution
        inflated = inflation_cost(distance, inscribed, scaling)
        inflated[distance > radius] = FREE
        want = np.where(costs == UNKNOWN, np.where(inflated >= INSCRIBED, inflated, costs), np.maximum(costs, inflated))
        np.testing.assert_array_equal(inflate(costs, resolution, inscribed, radius, scaling), want)

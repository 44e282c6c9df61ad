import numpy as np

from tofnav_cli.config import Config
from tofnav_cli.mapping.costmap import V_FREE, V_OBSTACLE, RollingCostmap
from tofnav_cli.mapping.inflation import FREE, INSCRIBED, LETHAL, UNKNOWN


def _costmap(width: float = 4.0) -> RollingCostmap:
    c = Config()
    return RollingCostmap(0.05, width, 0.1, 1.0, 5.0, 5.0, c.robot.footprint, 0.8, 10.0)


def test_marking_and_inflation_follow_costmap_2d() -> None:
    cm = _costmap()
    grid = cm.update([0.0, 0.0, 0.3], [0.0, 0.0], np.array([[1.02, 0.02, 0.2]]), np.array([[1.5, 0.0, 0.0]]))
    assert cm.origin_xy == (-2.0, -2.0)
    r, c = 40, 60  # cell of (1.02, 0.02)
    assert grid.costs[r, c] == LETHAL and grid.lethal[r, c]
    inscribed = cm.inscribed
    for cells in range(1, 16):
        d = cells * 0.05
        cost = grid.costs[r + cells, c]
        if cost == UNKNOWN:
            continue
        expected = INSCRIBED if d <= inscribed else int(np.floor(252 * np.exp(-10.0 * (d - inscribed))))
        assert cost == expected


def test_inflation_creates_no_unknown_cells() -> None:
    cm = _costmap()
    grid = cm.update([0.0, 0.0, 0.3], [0.0, 0.0], np.array([[1.0, 0.0, 0.2]]), np.zeros((0, 3)))
    unknown_before = ~(cm.voxels != 0).any(axis=2)
    dist_ok = grid.costs == UNKNOWN
    assert (dist_ok <= unknown_before).all()  # every unknown cell was unknown in the voxel grid


def test_ray_tracing_frees_crossed_cells_and_clears_old_obstacles() -> None:
    cm = _costmap()
    cm.update([0.0, 0.0, 0.05], [0.0, 0.0], np.array([[1.0, 0.0, 0.05]]), np.zeros((0, 3)))
    assert cm.voxels[40, 60, 0] == V_OBSTACLE
    grid = cm.update([0.0, 0.0, 0.05], [0.0, 0.0], np.zeros((0, 3)), np.array([[1.5, 0.0, 0.05]]))
    assert cm.voxels[40, 60, 0] == V_FREE  # the ray to 1.5 m crossed the old obstacle
    assert (grid.costs[40, 41:69] == FREE).all()
    assert grid.costs[40, 70] == UNKNOWN  # the end cell is not cleared
    assert not grid.lethal.any()


def test_window_rolls_with_the_robot_and_keeps_the_overlap() -> None:
    cm = _costmap()
    cm.update([0.0, 0.0, 0.3], [0.0, 0.0], np.array([[1.02, 0.02, 0.2]]), np.zeros((0, 3)))
    grid = cm.update([1.0, 0.0, 0.3], [1.0, 0.0], np.zeros((0, 3)), np.zeros((0, 3)))
    assert cm.origin_xy == (-1.0, -2.0)
    assert grid.lethal[40, 40]
    assert cm.voxels.shape == (80, 80, 10)


def test_projection_equals_the_columns_values() -> None:
    from tofnav_cli.mapping.costmap import V_HOLE, V_UNKNOWN, _project

    rng = np.random.default_rng(5)
    values = np.array([V_UNKNOWN, V_FREE, V_OBSTACLE, V_HOLE], np.uint8)
    for p in ([0.7, 0.28, 0.01, 0.01], [0.25, 0.25, 0.25, 0.25], [1.0, 0.0, 0.0, 0.0]):
        voxels = rng.choice(values, size=(37, 41, 10), p=p)
        obstacle = (voxels == V_OBSTACLE).any(axis=2)
        hole = (voxels == V_HOLE).any(axis=2) & ~obstacle
        free = (voxels == V_FREE).any(axis=2)
        costs = np.where(obstacle | hole, LETHAL, np.where(free, FREE, UNKNOWN)).astype(np.uint8)
        got = _project(voxels)
        np.testing.assert_array_equal(got[0], costs)
        np.testing.assert_array_equal(got[1], obstacle)
        np.testing.assert_array_equal(got[2], hole)

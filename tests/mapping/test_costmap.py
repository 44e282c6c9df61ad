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


def _evidence_costmap(frames: int) -> RollingCostmap:
    footprint = Config().robot.footprint
    return RollingCostmap(0.05, 4.0, 0.1, 1.0, 5.0, 5.0, footprint, 0.8, 10.0, 3, frames)


def test_evidence_counts_a_voxels_points_over_recent_frames() -> None:
    # two points a frame in one voxel: under three in any one frame, four over two frames
    pair = np.array([[1.01, -0.61, 0.04], [1.03, -0.62, 0.06]])
    nothing = np.zeros((0, 3))
    per_frame, over_two = _evidence_costmap(1), _evidence_costmap(2)
    for cm in (per_frame, over_two):
        cm.update([0.0, 0.0, 0.3], [0.0, 0.0], pair, nothing)
    assert not per_frame.grid().lethal.any() and not over_two.grid().lethal.any()
    for cm in (per_frame, over_two):
        cm.update([0.0, 0.0, 0.3], [0.0, 0.0], pair, nothing)
    assert not per_frame.grid().lethal.any()
    rows, cols = np.nonzero(over_two.grid().lethal)
    assert (rows.tolist(), cols.tolist()) == ([27], [60])  # the cell of (1.02, -0.62), window from -2 m


def test_evidence_older_than_its_frames_and_other_voxels_do_not_count() -> None:
    one = np.array([[1.02, 0.62, 0.05]])
    nothing = np.zeros((0, 3))
    cm = _evidence_costmap(2)
    for points in (one, nothing, one, nothing, one):  # never two of them within two frames
        cm.update([0.0, 0.0, 0.3], [0.0, 0.0], points, nothing)
    assert not cm.grid().lethal.any()
    # beside it in odom, after the window moved by whole cells: points of different voxels never add up
    cm.update([0.5, -0.5, 0.3], [0.5, -0.5], np.array([[1.02, 0.62, 0.05], [1.07, 0.62, 0.05]]), nothing)
    assert not cm.grid().lethal.any()
    cm.update([0.5, -0.5, 0.3], [0.5, -0.5], np.array([[1.04, 0.61, 0.05], [1.01, 0.64, 0.05]]), nothing)
    rows, cols = np.nonzero(cm.grid().lethal)
    assert cm.origin_xy == (-1.5, -2.5)
    assert (rows.tolist(), cols.tolist()) == ([62], [50])  # (1.02, 0.62): three points over two frames

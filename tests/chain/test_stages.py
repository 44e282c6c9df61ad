import numpy as np
import pytest

from tests.chain.scenes import base_from_camera, thesis_camera
from tofnav_cli.chain import filters, holes, normals, outliers, traversability, voxel
from tofnav_cli.chain.average import TemporalAverage
from tofnav_cli.io.labels import Label


def test_amplitude_filter_keeps_threshold_and_above() -> None:
    amp = np.array([[199.0, 200.0, np.nan]], np.float32)
    keep = filters.amplitude_filter(np.ones((1, 3), bool), amp, 200.0)
    assert keep.tolist() == [[False, True, False]]


def test_pass_through_on_range() -> None:
    pts = np.array([[[0, 0, 1.0], [0, 3.0, 4.0], [0, 0, 5.5]]], np.float32)
    keep = filters.pass_through(np.ones((1, 3), bool), pts, 0.0, 5.0)
    assert keep.tolist() == [[True, True, False]]


def test_pass_through_with_the_base_frame_in_one_pass() -> None:
    pts = np.array([[[3.0, 4.0, 0.0], [0.0, 0.0, 5.5], [np.nan, 0.0, 1.0], [0.0, 0.6, 0.8]]], np.float32)
    valid = np.array([[True, True, False, True]])
    base_from_cam = base_from_camera()
    keep, kept, base = filters.pass_through_to_base(valid, pts, 0.0, 5.0, base_from_cam)
    assert keep.tolist() == [[True, False, False, True]]  # range 5 kept (closed interval), 5.5 not
    assert np.array_equal(kept[keep], pts[keep]) and np.isnan(kept[~keep]).all()
    expected = pts[keep].astype(np.float64) @ base_from_cam[:3, :3].T + base_from_cam[:3, 3]
    assert np.allclose(base[keep], expected, atol=1e-12) and np.isnan(base[~keep]).all()


def test_jump_edge_drops_flying_pixel_keeps_plane() -> None:
    cam = thesis_camera(0.1)
    dist = np.full((cam.height, cam.width), 2.0)
    dist[:, 10:] = 4.0  # a depth step between columns 9 and 10
    dist[:, 10] = 3.0  # the flying pixel column in between
    pts = cam.radial_to_points(dist)
    keep = filters.jump_edge_filter(np.ones(dist.shape, bool), pts, 8.0, 0.05)
    assert not keep[:, 10].any()
    assert keep[:, 2:8].all() and keep[:, 12:18].all()


def test_average_filter_static_camera_is_the_thesis_filter() -> None:
    cam = thesis_camera(0.1)
    f = TemporalAverage(3, 0.05)
    base = cam.radial_to_points(np.full((cam.height, cam.width), 2.0))
    valid = np.ones(base.shape[:2], bool)
    out = None
    for k, shift in enumerate((0.0, 0.01, 0.02)):
        v = valid.copy()
        if k == 1:
            v[0, 0] = False  # missing once: purged
        out, keep = f.apply((base * (1 + shift / 2.0)).astype(np.float32), v, np.eye(4), cam)
    assert out is not None
    assert not keep[0, 0] and keep[1:, 1:].all()
    expected = np.linalg.norm(base[5, 5]) * (1 + 0.01 / 2.0)
    assert np.linalg.norm(out[5, 5]) == pytest.approx(expected, rel=1e-5)


def test_average_filter_follows_motion() -> None:
    cam = thesis_camera(0.2)
    f = TemporalAverage(2, 0.02)
    wall = np.full((cam.height, cam.width), np.nan)
    # a fronto-parallel wall at z = 3 in odom, camera moving 0.2 m forward along its optical axis
    rays = cam.pixel_rays()
    for z0 in (0.0, 0.2):
        wall = (3.0 - z0) / rays[..., 2]
        pose = np.eye(4)
        pose[2, 3] = z0
        out, keep = f.apply(cam.radial_to_points(wall), np.ones(wall.shape, bool), pose, cam)
    assert keep[5:-5, 5:-5].all()
    assert np.allclose(out[keep][:, 2], 2.8, atol=1e-3)


def test_voxel_grid_anchored_at_leaf_multiples() -> None:
    pts = np.array([[0.01, 0.01, 0.01], [0.07, 0.07, 0.07], [0.09, 0.0, 0.0], [-0.01, 0.0, 0.0]])
    cents, inverse, counts = voxel.voxel_downsample(pts, 0.08)
    assert cents.shape[0] == 3
    assert inverse[0] == inverse[1]
    assert np.allclose(cents[inverse[0]], [0.04, 0.04, 0.04])
    assert sorted(counts.tolist()) == [1, 1, 2]


def test_voxels_per_class_never_mix_classes() -> None:
    pts = np.array(
        [
            [[0.01, 0.01, 0.01], [0.03, 0.05, 0.02], [0.02, 0.02, 0.02]],
            [[0.10, 0.0, 0.0], [0.05, 0.05, 0.05], [-0.01, 0.0, 0.0]],
        ]
    )
    g, o = Label.GROUND, Label.OBSTACLE
    labels = np.array([[g, g, o], [g, Label.HOLE, o]], np.uint8)
    cents, voxel_labels, pixel_voxel = voxel.voxel_downsample_classes(pts, labels, (Label.OBSTACLE, Label.GROUND), 0.08)
    # obstacle voxels first, each class in cell order; the hole pixel belongs to none
    assert voxel_labels.tolist() == [Label.OBSTACLE, Label.OBSTACLE, Label.GROUND, Label.GROUND]
    assert pixel_voxel.tolist() == [[2, 2, 1], [3, -1, 0]]  # cell (-1, 0, 0) before (0, 0, 0)
    assert np.allclose(cents[2], [0.02, 0.03, 0.015]) and np.allclose(cents[1], [0.02, 0.02, 0.02])
    assert np.allclose(cents[0], [-0.01, 0.0, 0.0]) and np.allclose(cents[3], [0.10, 0.0, 0.0])


def test_packed_keys_keep_the_rows_lexicographic_order() -> None:
    rng = np.random.default_rng(4)
    cells = rng.integers(-50, 50, (500, 4)).astype(np.int64)
    key = voxel.packed_keys(cells)
    assert key is not None
    by_key = cells[np.argsort(key, kind="stable")]
    assert np.array_equal(by_key, cells[np.lexsort(cells.T[::-1])])
    assert np.unique(key).size == np.unique(cells, axis=0).shape[0]
    assert voxel.packed_keys(np.array([[0, 0, 0], [2**30, 2**30, 2**30]], np.int64)) is None  # 2^90 cells
    assert voxel.packed_keys(np.zeros((0, 3), np.int64)).size == 0  # type: ignore[union-attr]


def test_statistical_outliers_excludes_query_point() -> None:
    grid = np.stack(np.meshgrid(np.arange(5.0), np.arange(5.0), [0.0]), -1).reshape(-1, 3)
    pts = np.vstack([grid, [[20.0, 20.0, 0.0]]])
    keep = outliers.statistical_outliers(pts, 4, 1.0)
    assert not keep[-1]
    assert keep[12]  # centre of the grid: mean distance 1 to its 4 neighbours (itself not counted)


def test_knn_and_grid_normals_of_a_plane() -> None:
    rng = np.random.default_rng(0)
    pts = np.column_stack([rng.uniform(-1, 1, 300), rng.uniform(-1, 1, 300), np.full(300, 2.0)])
    n, _ = normals.knn_normals(pts, 20)
    assert np.allclose(n, [0, 0, -1], atol=1e-6)  # oriented towards the origin
    cam = thesis_camera(0.2)
    rays = cam.pixel_rays()
    plane = cam.radial_to_points(2.0 / rays[..., 2])
    valid = np.ones(plane.shape[:2], bool)
    g, has, span = normals.grid_normals(plane, valid, np.zeros(valid.shape, np.float32), cam.fx, 0.3, 3, 4)
    assert has[5:-5, 5:-5].all()
    assert np.allclose(g[has], [0, 0, -1], atol=1e-4)
    assert np.allclose(span[has], 0.0)


def test_slope_limit_derived_from_thesis_camera_limits() -> None:
    limit = traversability.derived_slope_limit_deg([1.0, -0.2, 1.0], base_from_camera())
    # rising ahead is the binding direction: acos(0.2) minus the camera's 29.7 degree pitch
    pitch = np.degrees(np.arcsin(-base_from_camera()[2, 2]))
    assert limit == pytest.approx(np.degrees(np.arccos(0.2)) - pitch, abs=0.05)


def test_classify_slope_step_overhang_hole() -> None:
    z = np.array([0.0, 0.0, 0.2, 1.5, -0.2, 0.02])
    up = np.array([0, 0, 1.0])
    side = np.array([1.0, 0, 0])
    nb = np.array([up, side, up, up, up, side])
    span = np.array([0.0, 0.3, 0.0, 0.0, 0.0, 0.02])
    labels = traversability.classify(z, nb, np.ones(6, bool), span, 48.8, 0.05, 1.0, 0.05)
    assert labels.tolist() == [Label.GROUND, Label.OBSTACLE, Label.OBSTACLE, Label.OVERHEAD, Label.HOLE, Label.GROUND]


def test_steep_face_below_the_ground_is_a_hole_wall_not_an_obstacle() -> None:
    # a hole's far wall just under the rim (span over the step, open top edge) and a wall's foot
    z = np.array([-0.03, -0.02, 0.01, 0.3])
    side = np.array([1.0, 0, 0])
    nb = np.array([side, side, side, side])
    span = np.array([0.082, np.inf, 0.3, 0.3])
    args = (z, nb, np.ones(4, bool), span, 48.8, 0.05, 1.0, 0.05)
    assert traversability.classify(*args).tolist() == [Label.OBSTACLE] * 4
    got = traversability.classify(*args, min_face_height_m=0.0).tolist()
    assert got == [Label.GROUND, Label.GROUND, Label.OBSTACLE, Label.OBSTACLE]


def test_thesis_zone_in_robot_frame_for_default_mounting() -> None:
    x0, x1 = holes.thesis_zone_x([0.8, 1.0], base_from_camera())
    assert x0 == pytest.approx(0.28, abs=0.01)
    assert x1 == pytest.approx(0.51, abs=0.01)


def _drive_over_ground(f: TemporalAverage) -> tuple[int, int]:
    """10 frames of flat ground (cyclic error, noise), camera 0.32 m high, pitched 30 deg, 0.08 m per frame."""
    cam = thesis_camera(0.2)
    rays = cam.pixel_rays()
    pitch = np.radians(30.0)
    down = np.array([0.0, np.cos(pitch), np.sin(pitch)])  # world down in the camera frame (y down, z ahead)
    ahead = np.array([0.0, -np.sin(pitch), np.cos(pitch)])  # horizontal forward in the camera frame
    along = rays @ down
    hits = along > 0.05
    ideal = np.where(hits, 0.32 / np.where(hits, along, 1.0), np.nan)
    amplitude = np.clip(8.0e2 / np.nan_to_num(ideal, nan=1e9) ** 2, 0.0, 3e4)
    sigma = np.hypot(12.5 / np.maximum(amplitude, 1.0), 0.008)
    valid = hits & (amplitude >= 200.0)
    rng = np.random.default_rng(4)
    keep = valid
    for k in range(10):
        # the uncalibrated cyclic error (3 cm, period L / 4 = 1.875 m at 20 MHz) plus noise
        cyclic = 0.03 * np.sin(2.0 * np.pi * ideal / 1.875)
        measured = ideal + cyclic + rng.normal(0.0, 1.0, ideal.shape) * sigma
        pose = np.eye(4)
        pose[:3, 3] = ahead * 0.08 * k
        _, keep = f.apply((rays * measured[..., None]).astype(np.float32), valid, pose, cam, amplitude)
    return int((keep & valid).sum()), int(valid.sum())


def test_average_filter_keeps_noisy_ground_while_driving() -> None:
    kept, valid = _drive_over_ground(
        TemporalAverage(10, 0.05, 3, noise_scale=12.5, noise_floor_m=0.008, systematic_m=0.06)
    )
    fixed_kept, _ = _drive_over_ground(TemporalAverage(10, 0.05, 3))
    assert kept >= 0.98 * valid
    assert fixed_kept < 0.93 * valid  # a fixed 5 cm at the nearest pixel drops ground it has seen

"""The compiled hole branch against hand-checked cases and the plain numpy formulations."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
import pytest
from scipy import ndimage

from tofnav_cli.chain import average, holes
from tofnav_cli.io.labels import Label

LEAF = 0.02


def _zone() -> holes.Zone:
    return holes.Zone("centre", (0.30, 0.50), (-0.30, 0.30))


def _model(xy: npt.NDArray[np.float64]) -> holes.GroundModel:
    rng = np.where(np.isfinite(xy[..., 0]), np.hypot(xy[..., 0], xy[..., 1]) + 0.5, np.nan)
    return holes.GroundModel(expected_xy=xy, expected_range=rng)


def test_zone_counts_distinct_cells() -> None:
    base = np.full((2, 4, 3), np.nan)
    labels = np.full((2, 4), Label.GROUND, np.uint8)
    # cells (x, y, z) / 0.02: (15, 0, 0) twice, (15, 1, 0), (16, 0, 0), (15, 0, -1): 4 distinct in the zone
    base[0, 0] = (0.301, 0.001, 0.001)
    base[0, 1] = (0.309, 0.019, 0.019)
    base[0, 2] = (0.305, 0.021, 0.0)
    base[0, 3] = (0.321, 0.0, 0.0)
    base[1, 0] = (0.301, 0.001, -0.001)
    base[1, 1] = (0.60, 0.0, 0.0)  # beyond the zone in x
    base[1, 2] = (0.31, 0.0, 0.0)  # in the zone, but an obstacle
    labels[1, 2] = Label.OBSTACLE
    zone = _zone()
    holes.check_zones([zone], base, labels, None, LEAF, 5, 0, 0.5)
    assert zone.ground_points == 4
    assert zone.checked and zone.hole
    holes.check_zones([zone], base, labels, None, LEAF, 4, 0, 0.5)
    assert zone.ground_points == 4 and not zone.hole


def test_zone_counts_wide_extents_fall_back() -> None:
    base = np.zeros((1, 3, 3))
    base[0, :, 0] = 0.4
    base[0, :, 2] = (0.0, 1e5, -1e5)  # a table over these z cells would be too large
    labels = np.full((1, 3), Label.GROUND, np.uint8)
    zone = _zone()
    holes.check_zones([zone], base, labels, None, LEAF, 1, 0, 0.5)
    assert zone.ground_points == 3


def test_zone_counts_match_unique_rows() -> None:
    rng = np.random.default_rng(3)
    base = np.column_stack(
        [rng.uniform(0.2, 0.6, 5000), rng.uniform(-1.0, 1.0, 5000), rng.normal(0.0, 0.03, 5000)]
    ).reshape(50, 100, 3)
    labels = rng.choice(np.array([Label.NONE, Label.GROUND, Label.OBSTACLE], np.uint8), (50, 100))
    zones = holes.make_zones((0.3, 0.5), 0.6)
    holes.check_zones(zones, base, labels, None, LEAF, 50, 0, 0.5)
    pts = base[labels == Label.GROUND]
    for zone in zones:
        inside = (pts[:, 0] >= zone.x[0]) & (pts[:, 0] < zone.x[1]) & (pts[:, 1] >= zone.y[0]) & (pts[:, 1] < zone.y[1])
        want = np.unique(np.floor(pts[inside] / LEAF).astype(np.int64), axis=0).shape[0]
        assert zone.ground_points == want > 0


def _zone_view() -> tuple[holes.GroundModel, npt.NDArray[np.float64]]:
    """A 4 x 5 image: rows 0-1 see ground in the zone (10 pixels in 10 cells), rows 2-3 beyond it."""
    xy = np.zeros((4, 5, 2))
    xy[:2, :, 0] = 0.31 + 0.02 * np.arange(2)[:, None]
    xy[:2, :, 1] = -0.05 + 0.02 * np.arange(5)[None, :]
    xy[2:, :, 0] = 0.9
    base = np.zeros((4, 5, 3))
    base[..., :2] = xy
    return _model(xy), base


def test_occluded_zone_is_not_a_hole() -> None:
    model, base = _zone_view()
    labels = np.full((4, 5), Label.NONE, np.uint8)
    labels[0, :] = Label.OBSTACLE
    labels[1, :2] = Label.OVERHEAD  # 7 of 10 expected pixels blocked
    zone = _zone()
    holes.check_zones([zone], base, labels, model, LEAF, 50, 5, 0.6)
    assert zone.expected_voxels == 10
    assert zone.occluded and not zone.checked and not zone.hole
    holes.check_zones([zone], base, labels, model, LEAF, 50, 5, 0.7)
    assert not zone.occluded and zone.checked and zone.hole and zone.ground_points == 0


def test_zone_partly_out_of_view() -> None:
    model, base = _zone_view()
    model.expected_xy[1] = np.nan  # the second row's rays miss the ground: 5 cells in view
    model.expected_range[1] = np.nan
    labels = np.full((4, 5), Label.NONE, np.uint8)
    zone = _zone()
    holes.check_zones([zone], base, labels, model, LEAF, 50, 6, 0.5)
    assert zone.expected_voxels == 5 and not zone.checked and not zone.hole
    holes.check_zones([zone], base, labels, model, LEAF, 50, 5, 0.5)
    assert zone.checked and zone.hole


def _reference_near(
    labels: npt.NDArray[np.uint8], model: holes.GroundModel, margin: int, usable: npt.NDArray[np.bool_]
) -> npt.NDArray[np.bool_]:
    expected = np.isfinite(model.expected_range)
    ground = (labels == Label.GROUND) & expected
    blocked = np.isin(labels, (Label.OBSTACLE, Label.OVERHEAD))
    if margin > 0:
        blocked = ndimage.maximum_filter(blocked, size=2 * margin + 1, mode="nearest")
    far = np.where(ground, model.expected_range, -np.inf).max(axis=0)
    near = np.where(ground, model.expected_range, np.inf).min(axis=0)
    with np.errstate(invalid="ignore"):
        bracketed = (model.expected_range < far) & (model.expected_range > near)
    gap = (labels == Label.NONE) & expected & bracketed & ~blocked & usable
    out: npt.NDArray[np.bool_] = expected & ((labels == Label.HOLE) | gap)
    return out


@pytest.mark.parametrize("margin", [0, 1, 3])
def test_missing_ground_matches_the_filter_formulation(margin: int) -> None:
    rng = np.random.default_rng(margin)
    xy = rng.uniform(0.2, 1.5, (40, 30, 2))
    xy[rng.random((40, 30)) < 0.1] = np.nan
    model = _model(xy)
    labels = rng.choice(np.array(list(Label), np.uint8), (40, 30), p=[0.4, 0.45, 0.05, 0.05, 0.05])
    usable = rng.random((40, 30)) < 0.8
    got = holes.missing_ground_evidence(labels, model, margin, usable)
    assert np.array_equal(got, _reference_near(labels, model, margin, usable))
    assert got.any()


def test_gap_next_to_an_object_is_not_evidence() -> None:
    xy = np.zeros((5, 1, 2))
    xy[:, 0, 0] = np.arange(5) * 0.1 + 0.3
    model = _model(xy)
    labels = np.array([Label.GROUND, Label.NONE, Label.NONE, Label.NONE, Label.GROUND], np.uint8)[:, None]
    assert holes.missing_ground_evidence(labels, model, 1)[:, 0].tolist() == [False, True, True, True, False]
    labels[0, 0] = Label.OBSTACLE  # still ground at row 4 only: nothing brackets the gap
    labels[2, 0] = Label.GROUND
    assert holes.missing_ground_evidence(labels, model, 1)[:, 0].tolist() == [False, False, False, True, False]


def test_raw_tests_nan_range_and_far_return() -> None:
    xy = np.zeros((1, 4, 2))
    xy[0, :, 0] = 2.0
    model = _model(xy)  # expected range about 2.5 m
    points = np.zeros((1, 4, 3), np.float32)
    points[0, 0] = np.nan  # no return after the filters: a usable gap, never far evidence
    points[0, 1] = np.nan  # NaN raw range but marked returned: not usable
    points[0, 2] = (0.0, 0.0, 3.2)  # 0.7 m beyond the ground
    points[0, 3] = (0.0, 0.0, 2.6)  # within the margin
    returned = np.array([[False, True, True, True]])
    amplitude = np.array([[100.0, 100.0, 100.0, 100.0]], np.float32)
    raw = holes.raw_tests(points, returned, amplitude, model, 0.1, model, 1.5, 0.3, 3.0, 0.5, 0.01)
    assert raw.usable_gap.tolist() == [[True, False, True, False]]
    assert raw.far.tolist() == [[False, False, True, False]]
    dark = holes.raw_tests(
        points, returned, np.full((1, 4), 0.1, np.float32), model, 0.1, model, 1.5, 0.3, 3.0, 0.5, 0.01
    )
    assert not dark.far.any()  # noise 5 m at amplitude 0.1: 0.7 m is no evidence


@pytest.mark.parametrize("scale", [0.5, 0.0])
@pytest.mark.parametrize("with_amplitude", [True, False])
def test_raw_tests_match_norm_and_range_noise(scale: float, with_amplitude: bool) -> None:
    rng = np.random.default_rng(7)
    shape = (30, 40)
    xy = rng.uniform(0.5, 4.0, (*shape, 2))
    model = _model(xy)
    points = (rng.normal(0, 1, (*shape, 3)) * rng.uniform(0.5, 3, (*shape, 1))).astype(np.float32)
    points[rng.random(shape) < 0.1] = np.nan
    returned = rng.random(shape) < 0.7
    amplitude = rng.uniform(-1.0, 5.0, shape).astype(np.float32) if with_amplitude else None
    raw = holes.raw_tests(points, returned, amplitude, model, 0.1, model, 1.5, 0.2, 0.5, scale, 0.01)
    with np.errstate(invalid="ignore"):
        raw_range = np.linalg.norm(points, axis=-1)
        usable = ~returned | (raw_range > model.expected_range + 0.1)
    sigma = average.range_noise(amplitude, shape, scale, 0.01)
    far = holes.far_range_evidence(raw_range, sigma, model, 1.5, 0.2, 0.5, 1)
    assert np.array_equal(raw.usable_gap, usable)
    assert np.array_equal(raw.far, far) and far.any() and not far.all()


def test_hole_cells_and_evidence_cells() -> None:
    xy = np.zeros((3, 6, 2))
    xy[..., 0] = 1.0 + 0.05 * np.arange(6)[None, :] + 0.01  # six cells in x, three pixels each
    xy[..., 1] = 0.01
    model = _model(xy)
    evidence = np.zeros((3, 6), np.bool_)
    evidence[:, 1:4] = True  # cells 21..23 fully evidence
    evidence[0, 5] = True  # one pixel in cell 25
    cells = holes.hole_cells(evidence, model, 0.05, 3, 0.5, 3)
    assert np.allclose(cells, [[1.075, 0.025], [1.125, 0.025], [1.175, 0.025]])
    assert holes.hole_cells(evidence, model, 0.05, 3, 0.5, 4).shape == (0, 2)
    found = holes.evidence_cells(evidence, model, 0.05)
    assert np.allclose(found[:, 0], [1.075, 1.125, 1.175, 1.275])
    assert holes.evidence_cells(np.zeros((3, 6), np.bool_), model, 0.05).shape == (0, 2)

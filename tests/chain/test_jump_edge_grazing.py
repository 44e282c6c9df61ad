"""The jump-edge filter keeps surfaces at grazing incidence (thin uprights on request), drops flying pixels.

A kerb top a little above the climbable step, seen from 2 m, lies at about 7 deg from grazing: its rows
are 6 cm apart in range, a step along the line of sight longer than the jump, so the thesis rule took
every such pixel for a flying one. So it did with a post two pixels wide against the ground behind it.
"""

from __future__ import annotations

import numpy as np

from tests.chain.scenes import Box, Scene, drive, thesis_camera
from tofnav_cli.chain import filters
from tofnav_cli.chain.pipeline import run_chain
from tofnav_cli.config import Config
from tofnav_cli.io.labels import Label

KERB = Box((1.6, -0.6, 0.0), (1.8, 0.6, 0.065))  # 15 mm above the climbable step, its top 2 m from the camera
POST = Box((1.3, 0.3, 0.0), (1.31, 0.31, 0.5))  # 1 cm wide: under 2 pixels at 1.7 m


def _found(config: Config) -> tuple[float, float]:
    """The share of the kerb top's and of the post's pixels labelled obstacle in one noisy frame."""
    raw, tf, hits = drive(Scene(boxes=[KERB, POST]), 1, 0.03)
    result = next(iter(run_chain(raw, tf, config)))
    hit = hits[0][1]
    with np.errstate(invalid="ignore"):
        top = (hit[..., 0] > 1.6) & (hit[..., 0] < 1.8) & (hit[..., 2] > 0.064)
        post = (hit[..., 0] < 1.32) & (hit[..., 1] > 0.29) & (hit[..., 2] > 0.06)
    assert top.sum() > 100 and post.sum() > 10
    obstacle = result.labels == Label.OBSTACLE
    return float(obstacle[top].mean()), float(obstacle[post].mean())


def test_a_kerb_top_at_grazing_incidence_and_a_thin_post_are_found() -> None:
    # the jump-edge filter's part, without the drivable-slope scan, which carries part of this kerb top
    # onto the drivable side (tests/chain/test_step_uncertainty.py)
    heights = Config()
    heights.traversability.drivable_slopes = False
    top, post = _found(heights)
    assert top > 0.3
    slivers = Config()
    slivers.traversability.drivable_slopes = False
    slivers.jump_edge.keep_slivers = True
    assert _found(slivers)[1] > 0.3
    thesis = Config()
    thesis.jump_edge.smooth_tolerance = 0.0
    top, post = _found(thesis)
    assert top < 0.1 and post == 0.0  # the thesis rule: both were flying pixels


def test_flying_pixels_between_two_surfaces_still_go() -> None:
    cam = thesis_camera(0.1)
    dist = np.full((cam.height, cam.width), 2.0)
    dist[:, 10:] = 4.0  # a depth step between columns 9 and 10, flying pixels in column 10
    dist[:, 10] = 3.0
    dist[10:, :] = 4.0  # and one between rows 9 and 10, a flying pixel at a quarter of it in row 10
    dist[10, :] = 2.5
    pts = cam.radial_to_points(dist)
    keep = filters.jump_edge_filter(np.ones(dist.shape, bool), pts, 8.0, 0.05, 0.5, True)
    assert not keep[:10, 10].any() and not keep[10, :10].any()
    assert keep[10, 11:].all()  # nearer than the 4 m above and below: a sliver, kept
    assert keep[:8, 2:8].all() and keep[12:18, 12:18].all()

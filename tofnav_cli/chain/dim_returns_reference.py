"""The dim-return rule in whole-image numpy operations: the reference the compiled pass is tested against.

This is how ``chain/stages.dim_obstacles`` first ran it: the pass-through kernel over every pixel, the
noise image, the vertical shares, a range image for the jump test and a box filter. The compiled pass
of :mod:`tofnav_cli.chain.dim_returns` must mark the same pixels (tests/chain/test_dim_obstacles.py) and
is timed against it (benchmarks/dim_returns.py).
"""

from __future__ import annotations

import cv2
import numpy as np
import numpy.typing as npt

from tofnav_cli.chain import filters, traversability
from tofnav_cli.chain.average import range_noise
from tofnav_cli.chain.dim_returns import BoolImage, DimRule
from tofnav_cli.core.arrays import finite_points


def whole_image_rule(
    valid: BoolImage,
    returned: BoolImage,
    points: npt.NDArray[np.floating],
    amplitude: npt.NDArray[np.floating],
    base_from_camera: npt.NDArray[np.float64],
    rule: DimRule,
) -> BoolImage:
    """The mask of :func:`tofnav_cli.chain.dim_returns.dim_obstacle_evidence`, image by image."""
    b2c = base_from_camera
    pts = np.asarray(points, np.float32)
    ranged = valid & finite_points(pts)
    dim = ranged & ~returned
    if rule.min_jump_m > 0:
        rng = np.linalg.norm(pts, axis=-1)
        kept = returned & ranged
        beside = np.zeros(dim.shape, np.bool_)
        for axis in (0, 1):
            step = np.abs(np.diff(rng, axis=axis)) > rule.min_jump_m
            head, tail = slice(None, -1), slice(1, None)
            a = (head, slice(None)) if axis == 0 else (slice(None), head)
            b = (tail, slice(None)) if axis == 0 else (slice(None), tail)
            beside[a] |= dim[a] & kept[b] & step
            beside[b] |= dim[b] & kept[a] & step
        dim &= ~beside
    inside, _, base = filters.pass_through_to_base(dim, pts, rule.min_range_m, rule.max_range_m, b2c)
    sigma = range_noise(amplitude, dim.shape, rule.noise_scale, rule.noise_floor_m)
    error = np.maximum(rule.sigmas * sigma.astype(np.float64), rule.min_error_m)
    share = traversability.height_uncertainty(base, b2c[:3, 3], 1.0)
    with np.errstate(invalid="ignore"):
        height = base[..., 2]
        evidence = inside & (height - error * share > rule.max_step_m) & (height < rule.robot_height_m)
    support = cv2.boxFilter(evidence.astype(np.uint8), -1, (3, 3), normalize=False, borderType=cv2.BORDER_CONSTANT)
    out: BoolImage = evidence & (support >= rule.support)
    return out

"""Array types for arguments of any precision.

numpy's abstract scalar types (``np.floating``, ``np.integer``) take their bit width as a type
parameter whose default is Any. These aliases name that once, so that a function that accepts float32
and float64 alike says so without declaring an Any of its own.
"""

from __future__ import annotations

from typing import Any, TypeAlias

import numpy as np
import numpy.typing as npt

FloatArray: TypeAlias = npt.NDArray[np.floating[Any]]  # float16, float32 or float64
IntArray: TypeAlias = npt.NDArray[np.integer[Any]]  # any signed or unsigned integer width
Table: TypeAlias = npt.NDArray[np.bool_ | np.floating[Any] | np.integer[Any]]  # a grid of flags, metres or costs


def finite_points(points: FloatArray) -> npt.NDArray[np.bool_]:
    """Which points of a (..., 3) array have three finite coordinates.

    The same mask as ``np.isfinite(points).all(axis=-1)``, one coordinate plane at a time: numpy's
    reduction over a trailing axis of three runs its inner loop three elements long, some twenty times
    slower on a 204 x 204 frame.
    """
    finite: npt.NDArray[np.bool_] = np.isfinite(points[..., 0])
    for axis in range(1, points.shape[-1]):
        finite &= np.isfinite(points[..., axis])
    return finite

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

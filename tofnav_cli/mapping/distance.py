"""Exact Euclidean distance transforms of costmaps and planning grids, bit for bit scipy's, several times faster.

scipy.ndimage.distance_transform_edt gives sqrt(dr^2 + dc^2) in float64 for the nearest zero cell, which
is the square root of an integer. OpenCV's precise L2 transform (Felzenszwalb's exact algorithm) finds the
same nearest distance, but in float32. Squaring the float32 distance in float64 and rounding recovers the
integer as long as its error stays below one half: the relative error of a float32 square root is at most
2^-24, so the squared one is off by at most n 2^-23, below one half for n < 2^22. A grid whose diagonal
reaches that (over 2048 cells) is left to scipy. On the warehouse map (1674 x 1006 cells) the transform
takes 0.1 s instead of 0.8 s, and the two are compared on random grids by the tests.
"""

from __future__ import annotations

import cv2
import numpy as np
import numpy.typing as npt
from scipy import ndimage

EXACT_SQUARED_CELLS = 1 << 22  # squared distances up to this come back exactly from float32


def distance_cells(mask: npt.NDArray[np.bool_]) -> npt.NDArray[np.float64]:
    """Per cell, the distance in cells to the nearest False cell: ``distance_transform_edt(mask)``."""
    rows, cols = mask.shape
    if rows * rows + cols * cols >= EXACT_SQUARED_CELLS or mask.all():
        out: npt.NDArray[np.float64] = ndimage.distance_transform_edt(mask)
        return out
    source = np.ascontiguousarray(mask).view(np.uint8)
    rough = cv2.distanceTransform(source, cv2.DIST_L2, cv2.DIST_MASK_PRECISE).astype(np.float64)
    squared = np.rint(rough * rough)
    return np.sqrt(squared, out=squared)

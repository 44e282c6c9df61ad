"""Voxel-grid downsampling (section 3.2.3): every occupied cube is replaced by the centroid of its points.

Cubes are anchored at integer multiples of the leaf size (as PCL's VoxelGrid, whose cell index is
floor(p / leaf)); Open3D's ``voxel_down_sample`` anchors the grid at the cloud's minimum instead, so the
two can group points differently near cell borders. The centroid is the mean of the points (both).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

Cloud = npt.NDArray[np.float64]


def voxel_keys(points: npt.NDArray[np.floating], leaf: float) -> npt.NDArray[np.int64]:
    """Integer cell coordinates floor(p / leaf), N x 3."""
    keys: npt.NDArray[np.int64] = np.floor(np.asarray(points, np.float64) / leaf).astype(np.int64)
    return keys


def voxel_downsample(
    points: npt.NDArray[np.floating], leaf: float
) -> tuple[Cloud, npt.NDArray[np.intp], npt.NDArray[np.int64]]:
    """Centroids of the occupied voxels, the voxel of every input point, and the points per voxel."""
    pts = np.asarray(points, np.float64).reshape(-1, 3)
    if pts.shape[0] == 0:
        return np.zeros((0, 3)), np.zeros(0, np.intp), np.zeros(0, np.int64)
    keys = voxel_keys(pts, leaf)
    _, inverse, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    sums = np.zeros((counts.size, 3))
    np.add.at(sums, inverse, pts)
    centroids: Cloud = sums / counts[:, None]
    return centroids, inverse.astype(np.intp), counts.astype(np.int64)

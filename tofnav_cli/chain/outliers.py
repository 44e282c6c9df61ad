"""Statistical outlier removal (section 3.2.4).

For each point the mean distance to its k nearest neighbours is computed; points whose mean lies above
mean + std_multiplier * std of all those means are removed. The query point itself is not counted
among its neighbours (as PCL's StatisticalOutlierRemoval; Open3D's ``remove_statistical_outlier``
counts the point itself as its first neighbour at distance 0, so its means are (k-1)/k of PCL's for
the same k). The standard deviation is the sample one (n - 1), as PCL.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from scipy.spatial import cKDTree

from tofnav_cli.core.arrays import FloatArray


def statistical_outliers(points: FloatArray, neighbours: int, std_multiplier: float) -> npt.NDArray[np.bool_]:
    """Keep-mask of the points that are not statistical outliers."""
    pts = np.asarray(points, np.float64).reshape(-1, 3)
    n = pts.shape[0]
    if n <= 2:
        return np.ones(n, dtype=np.bool_)
    k = min(int(neighbours), n - 1)
    dist, _ = cKDTree(pts).query(pts, k=k + 1)
    mean_dist = np.asarray(dist, np.float64)[:, 1:].mean(axis=1)
    mu = float(mean_dist.mean())
    sigma = float(mean_dist.std(ddof=1))
    keep: npt.NDArray[np.bool_] = mean_dist <= mu + std_multiplier * sigma
    return keep

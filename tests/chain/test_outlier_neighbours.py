"""The outlier stage's grid search gives scipy's k-d tree distances bit for bit, and its mask."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from tofnav_cli.chain.outliers import neighbour_distances, statistical_outliers


def _clouds() -> list[np.ndarray]:
    rng = np.random.default_rng(7)
    clouds = []
    for trial in range(40):
        n = int(rng.integers(3, 1500))
        cloud = rng.normal(0.0, rng.uniform(0.01, 5.0), (n, 3))
        if trial % 3 == 0:
            cloud = np.round(cloud / 0.08) * 0.08  # a lattice: ties and duplicate points
        if trial % 4 == 0:
            cloud[:, 2] = 0.0  # a flat cloud: one level of cells
        if trial % 5 == 0:
            cloud[: n // 10] += 40.0  # far outliers widen the grid
        clouds.append(cloud)
    return clouds


@pytest.mark.parametrize("k", [1, 2, 21])
def test_distances_equal_the_kd_tree(k: int) -> None:
    for cloud in _clouds():
        kk = min(k, cloud.shape[0])
        want = np.asarray(cKDTree(cloud).query(cloud, k=kk)[0]).reshape(cloud.shape[0], kk)
        np.testing.assert_array_equal(neighbour_distances(cloud, kk), want)


def test_the_mask_is_the_kd_tree_one() -> None:
    for cloud in _clouds():
        k = min(20, cloud.shape[0] - 1)
        if k < 1:
            continue
        dist = np.asarray(cKDTree(cloud).query(cloud, k=k + 1)[0]).reshape(cloud.shape[0], k + 1)[:, 1:].mean(axis=1)
        want = dist <= dist.mean() + 1.0 * dist.std(ddof=1)
        np.testing.assert_array_equal(statistical_outliers(cloud, 20, 1.0), want)


def test_a_cloud_with_a_nan_point_is_refused_as_by_the_kd_tree() -> None:
    cloud = np.random.default_rng(3).normal(size=(50, 3))
    cloud[4] = np.nan
    with pytest.raises(ValueError, match="finite"):
        statistical_outliers(cloud, 5, 1.0)

"""The thesis obstacle branch called naively through Open3D (``normals.method = "open3d"``).

On the filtered cloud in the camera frame, as the thesis ran PCL on the camera's cloud:
``voxel_down_sample``, ``remove_statistical_outlier``, ``estimate_normals`` with a KNN search,
``orient_normals_towards_camera_location`` at the camera's origin, then the thesis's camera-frame
normal limits (section 4.3): a point whose normal the limits reject is an obstacle, every other point
is traversable. No step, height or slope rule: this is the reference tofnav's own chain is measured
against (docs/quality.md).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt
from scipy.spatial import cKDTree

from tofnav_cli.chain.traversability import camera_limit_accepts
from tofnav_cli.io.labels import Label

if TYPE_CHECKING:
    import open3d as o3d

Cloud = npt.NDArray[np.float64]


def _point_cloud(points: Cloud) -> o3d.geometry.PointCloud:
    # Open3D takes ~1.9 s to import; only this variant needs it, so every other run is spared that
    import open3d as o3d

    return o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.ascontiguousarray(points, np.float64)))


def voxel_down_sample(points: Cloud, leaf_m: float) -> Cloud:
    """Open3D's ``voxel_down_sample``: the centroid of the points of each occupied voxel."""
    if points.shape[0] == 0:
        return np.zeros((0, 3))
    out: Cloud = np.asarray(_point_cloud(points).voxel_down_sample(leaf_m).points, np.float64)
    return out


def remove_statistical_outlier(points: Cloud, neighbours: int, std_ratio: float) -> npt.NDArray[np.bool_]:
    """Open3D's ``remove_statistical_outlier``: True for the points it keeps."""
    keep = np.zeros(points.shape[0], np.bool_)
    if points.shape[0] == 0:
        return keep
    _, kept = _point_cloud(points).remove_statistical_outlier(nb_neighbors=neighbours, std_ratio=std_ratio)
    keep[np.asarray(kept, np.intp)] = True
    return keep


def estimate_normals(points: Cloud, neighbours: int) -> Cloud:
    """Open3D's ``estimate_normals`` (KNN search), oriented towards the camera at the origin."""
    if points.shape[0] == 0:
        return np.zeros((0, 3))
    import open3d as o3d

    pcd = _point_cloud(points)
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(neighbours))
    pcd.orient_normals_towards_camera_location(np.zeros(3))
    out: Cloud = np.asarray(pcd.normals, np.float64)
    return out


def classify(normals_camera: Cloud, limits: list[float]) -> npt.NDArray[np.uint8]:
    """Thesis classification: obstacle where the camera-frame limits reject the normal, else ground."""
    accepted = camera_limit_accepts(normals_camera, limits)
    labels: npt.NDArray[np.uint8] = np.where(accepted, Label.GROUND, Label.OBSTACLE).astype(np.uint8)
    return labels


def pixel_labels(
    pixels: Cloud, voxels: Cloud, voxel_labels: npt.NDArray[np.uint8], leaf_m: float
) -> npt.NDArray[np.uint8]:
    """Per-pixel labels for the image grid: the label of the nearest voxel centroid.

    ``voxel_down_sample`` does not say which points formed a voxel; a point lies within one voxel
    diagonal of its own centroid, so pixels farther from every kept centroid get none.
    """
    out = np.full(pixels.shape[0], Label.NONE, np.uint8)
    if pixels.shape[0] == 0 or voxels.shape[0] == 0:
        return out
    distance, nearest = cKDTree(voxels).query(pixels, distance_upper_bound=leaf_m * np.sqrt(3.0))
    found = np.isfinite(distance)
    out[found] = voxel_labels[nearest[found]]
    return out

"""The thesis obstacle branch called naively through Open3D (normals.method = "open3d")."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tests.chain.recordings import write_recording
from tests.chain.scenes import Box, Scene, base_from_camera
from tofnav_cli.app.process import process_recording
from tofnav_cli.chain import normals as tofnav_normals
from tofnav_cli.chain import open3d_naive
from tofnav_cli.chain.pipeline import Chain
from tofnav_cli.config import Config
from tofnav_cli.errors import InputError
from tofnav_cli.evaluation.run_file import evaluate_run
from tofnav_cli.io.labels import Label
from tofnav_cli.io.reader import open_recording


def _plane_and_wall() -> tuple[np.ndarray, np.ndarray]:
    """Ground z = 0 for x in 0.6 .. 2 m and a 1 m wall at x = 2 m, in base_footprint and the camera frame."""
    g = np.arange(0.0, 1.0, 0.02)
    xs, ys = np.meshgrid(np.arange(0.6, 2.0, 0.02), np.arange(-1.0, 1.0, 0.02))
    ground = np.stack([xs.ravel(), ys.ravel(), np.zeros(xs.size)], axis=1)
    ws, zs = np.meshgrid(np.arange(-1.0, 1.0, 0.02), g)
    wall = np.stack([np.full(ws.size, 2.0), ws.ravel(), zs.ravel()], axis=1)
    base = np.concatenate([ground, wall])
    m = base_from_camera()
    camera = (base - m[:3, 3]) @ m[:3, :3]
    return base, camera


def test_plane_and_wall_the_wall_is_obstacle_the_plane_not() -> None:
    cfg = Config()
    m = base_from_camera()
    _, camera = _plane_and_wall()
    voxels = open3d_naive.voxel_down_sample(camera, cfg.voxel.obstacle_leaf_m)
    assert 0 < voxels.shape[0] < camera.shape[0] / 10
    keep = open3d_naive.remove_statistical_outlier(voxels, cfg.outliers.neighbours, cfg.outliers.std_multiplier)
    assert keep.mean() > 0.6
    voxels = voxels[keep]
    normals = open3d_naive.estimate_normals(voxels, cfg.normals.neighbours)
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-6)
    # oriented towards the camera at the origin of its frame
    assert (np.einsum("ij,ij->i", normals, -voxels) > 0).all()
    # the same PCA as tofnav's k-nearest-neighbour normals (method knn), up to the sign
    own, _ = tofnav_normals.knn_normals(voxels, cfg.normals.neighbours)
    np.testing.assert_allclose(np.abs(np.einsum("ij,ij->i", own, normals)), 1.0, atol=1e-3)
    labels = open3d_naive.classify(normals, cfg.traversability.normal_limit_camera)
    base = voxels @ m[:3, :3].T + m[:3, 3]
    wall_top = (base[:, 0] > 1.9) & (base[:, 2] > 0.5)
    far_ground = (base[:, 0] < 1.3) & (base[:, 2] < 0.05)
    assert wall_top.sum() > 20 and far_ground.sum() > 50
    assert (labels[wall_top] == Label.OBSTACLE).all()
    assert (labels[far_ground] == Label.GROUND).all()
    # the wall's normal points back to the robot (-x), the ground's up
    up = normals[far_ground] @ m[:3, :3].T
    back = normals[wall_top] @ m[:3, :3].T
    assert np.median(up[:, 2]) > 0.99 and np.median(back[:, 0]) < -0.99


def test_the_camera_limit_and_pixel_labels() -> None:
    limits = [1.0, -0.2, 1.0]
    normals = np.array([[0.0, -0.9, -0.44], [0.0, -0.1, -0.99], [0.0, -0.2, -0.98]])
    assert open3d_naive.classify(normals, limits).tolist() == [Label.GROUND, Label.OBSTACLE, Label.GROUND]
    voxels = np.array([[0.0, 0.0, 1.0], [0.5, 0.0, 1.0]])
    pixels = np.array([[0.01, 0.0, 1.02], [0.52, 0.03, 1.0], [2.0, 0.0, 1.0]])
    got = open3d_naive.pixel_labels(pixels, voxels, np.array([Label.GROUND, Label.OBSTACLE], np.uint8), 0.08)
    assert got.tolist() == [Label.GROUND, Label.OBSTACLE, Label.NONE]
    empty = np.zeros((0, 3))
    assert open3d_naive.voxel_down_sample(empty, 0.08).shape == (0, 3)
    assert open3d_naive.remove_statistical_outlier(empty, 20, 1.0).shape == (0,)
    assert open3d_naive.estimate_normals(empty, 100).shape == (0, 3)


def test_method_open3d_stages_and_unknown_method() -> None:
    cfg = Config()
    cfg.normals.method = "open3d"
    names = Chain(cfg).stage_names
    assert names.index("pass_through") < names.index("voxel") < names.index("outliers")
    assert names.index("outliers") < names.index("normals") < names.index("classify") < names.index("holes")
    cfg.normals.method = "pcl"
    with pytest.raises(InputError, match="'grid', 'knn' or 'open3d'"):
        Chain(cfg)


def test_open3d_method_through_process_recording_is_scored(tmp_path: Path) -> None:
    """A 1 m wall at 1.6 m: the camera sees its lowest 0.1 .. 0.2 m in the top rows.

    With the thesis's 100 neighbours on the 0.08 m voxels its normals take in the ground and none is
    steep enough (the smear docs/quality.md measures); with 10 neighbours the wall reaches the costmap.
    """
    scene = Scene(boxes=[Box((1.6, -1.5, 0.0), (1.8, 1.5, 1.0))])
    rec = tmp_path / "wall.mcap"
    truth = write_recording(rec, scene, 4)
    scores = {}
    for neighbours in (100, 10):
        cfg = Config()
        cfg.normals.method = "open3d"
        cfg.normals.neighbours = neighbours
        run = tmp_path / f"run{neighbours}.mcap"
        with open_recording(rec) as recording:
            summary = process_recording(recording, run, cfg)
        assert summary.frames == 4
        assert summary.stages[4:8] == ["voxel", "outliers", "normals", "classify"]
        scores[neighbours] = evaluate_run(run, truth)
        assert scores[neighbours]["false_hole_frames"] == 0
    thesis, small = scores[100]["obstacle_cells"], scores[10]["obstacle_cells"]
    assert thesis["truth"] == small["truth"] > 10
    assert thesis["detected"] == 0
    assert small["detected"] > 5 and small["precision"] >= 0.9
    assert scores[10]["pixel_obstacle"]["precision"] >= 0.9


def test_only_the_open3d_variant_imports_open3d() -> None:
    """The default chain runs without Open3D's import (about 2 s): it is loaded on the variant's first use."""
    import subprocess
    import sys

    code = (
        "import sys, numpy as np\n"
        "import tofnav_cli.app.process\n"
        "from tofnav_cli.chain import open3d_naive\n"
        "before = 'open3d' in sys.modules\n"
        "open3d_naive.voxel_down_sample(np.zeros((4, 3)), 0.1)\n"
        "print(before, 'open3d' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "True"]

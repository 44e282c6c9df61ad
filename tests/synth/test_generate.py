"""Scene-level properties of the synthesized recordings and their truth."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest

from tofnav_cli.config import Config
from tofnav_cli.core.transforms import apply, invert
from tofnav_cli.synth.generate import Synthesizer
from tofnav_cli.synth.motion import pose_matrix, true_poses
from tofnav_cli.synth.raycast import LABEL_GROUND, LABEL_HOLE, LABEL_OBSTACLE, cast
from tofnav_cli.synth.scenes import load_scene, path_length
from tofnav_cli.synth.sensor import measure
from tofnav_cli.synth.truth import footprint_grids, grid_for


def _synth(name: str, frames: int = 1, seed: int = 0) -> Synthesizer:
    return Synthesizer(load_scene(name, Config()), Config(), frames, 20.0, seed)


def test_static_flat_scene_noise_grows_with_distance_and_follows_the_model() -> None:
    synth = _synth("flat", frames=24)
    frames = list(synth.frames_iter())
    depth = np.stack([f.measurement.distance for f in frames]).astype(np.float64)
    amplitude = np.mean([f.measurement.amplitude for f in frames], axis=0)
    offset = np.mean([f.measurement.intensity for f in frames], axis=0)
    truth = frames[0].range
    std = np.std(depth, axis=0, ddof=1)
    expected = synth.params.expected_depth_std(amplitude, offset)
    ok = np.isfinite(std) & np.isfinite(truth)
    bins = [(0.4, 0.7), (0.7, 1.0), (1.0, 1.5), (1.5, 2.2), (2.2, 3.2)]
    means, ratios = [], []
    for low, high in bins:
        sel = ok & (truth >= low) & (truth < high)
        means.append(np.sqrt(np.mean(std[sel] ** 2)))
        ratios.append(np.sqrt(np.mean(std[sel] ** 2)) / np.sqrt(np.mean(expected[sel] ** 2)))
    assert all(a < b for a, b in itertools.pairwise(means))
    assert ratios == pytest.approx([1.0] * len(bins), rel=0.10)


def test_depth_edges_give_mixed_pixels_between_the_two_surfaces() -> None:
    synth = _synth("tree")
    rig = synth.rig
    world_cam = pose_matrix(synth.poses[0]) @ synth.base_from_camera
    rot = world_cam[:3, :3].astype(np.float32)
    centre = cast(synth.geometry, world_cam[:3, 3], rig.centre_rays @ rot.T)
    ranges, refl = rig.subpixel_returns(synth.geometry, centre, rot, world_cam[:3, 3])
    quiet = dataclasses.replace(synth.params, shot_gain=0.0, read_noise=0.0, wiggling_amplitude_m=0.0)
    distance = measure(ranges, refl, rig.vignette, quiet, np.random.default_rng(0)).distance
    near, far = np.nanmin(ranges, axis=2), np.nanmax(ranges, axis=2)
    split = (far - near > 0.5) & np.isfinite(far) & ((ranges < near[..., None] + 0.05).sum(axis=2) == 2)
    assert split.sum() > 20  # the trunk's two silhouettes
    d = distance[split]
    between = (d > near[split] + 0.05) & (d < far[split] - 0.05)
    assert between.mean() > 0.9


def test_hole_gives_no_ground_return_where_the_ground_should_be() -> None:
    synth = _synth("hole")
    frame = next(synth.frames_iter())
    world_cam = pose_matrix(synth.poses[0]) @ synth.base_from_camera
    dirs = (synth.rig.centre_rays @ world_cam[:3, :3].T.astype(np.float32)).reshape(204, 204, 3)
    origin = world_cam[:3, 3]
    t_plane = -origin[2] / dirs[..., 2]
    xy = origin[:2] + dirs[..., :2] * t_plane[..., None]
    hole = load_scene("hole", Config()).objects[0]
    (cx, cy), (sx, sy) = hole["centre"], hole["size"]
    inside = (np.abs(xy[..., 0] - cx) < sx / 2 - 0.03) & (np.abs(xy[..., 1] - cy) < sy / 2 - 0.03) & (t_plane > 0)
    assert inside.sum() > 1000
    assert (frame.labels[inside] == LABEL_HOLE).all()
    assert not (frame.labels[inside] == LABEL_GROUND).any()
    assert (frame.range[inside] > t_plane[inside] + 0.01).all()
    # what the camera measures there lies below the ground
    points = origin + dirs * frame.measurement.distance[..., None]
    z = points[..., 2][inside]
    assert np.nanmedian(z) < -0.08 and np.mean(z[np.isfinite(z)] < -0.03) > 0.85
    outside = (frame.labels == LABEL_GROUND) & ~inside
    assert np.nanmedian(np.abs(points[..., 2][outside])) < 0.03


def test_laser_hits_the_surfaces_the_camera_sees() -> None:
    # with the thesis mounting every camera ray points below the laser's plane: the higher camera
    # of flat_high looks down through that plane onto the box 3.5 m ahead
    synth = _synth("flat_high")
    frame = next(synth.frames_iter())
    world_cam = pose_matrix(synth.poses[0]) @ synth.base_from_camera
    world_laser = pose_matrix(synth.poses[0]) @ synth.base_from_laser
    dirs = synth.rig.centre_rays @ world_cam[:3, :3].T.astype(np.float32)
    points = world_cam[:3, 3] + dirs * frame.range.reshape(-1, 1)
    in_laser = apply(invert(world_laser), points)
    sel = (np.abs(in_laser[:, 2]) < 0.005) & (frame.labels.reshape(-1) == LABEL_OBSTACLE)
    assert sel.sum() > 10
    bearing = np.arctan2(in_laser[sel, 1], in_laser[sel, 0])
    beam = np.round((bearing - frame.scan.angle_min) / frame.scan.angle_increment).astype(int)
    laser_range = frame.scan.ranges[beam]
    camera_range = np.hypot(in_laser[sel, 0], in_laser[sel, 1])
    assert np.median(np.abs(laser_range - camera_range)) < 0.015
    assert np.max(np.abs(laser_range - camera_range)) < 0.05
    assert frame.scan.ranges.size == 1081
    ahead = frame.scan.ranges[540]
    assert ahead == pytest.approx(3.5 - 0.25 + 0.59, abs=0.04)


def test_courtyard_course_is_long_mixed_and_collision_free() -> None:
    config = Config()
    scene = load_scene("courtyard", config)
    assert path_length(scene.waypoints) >= 30.0
    kinds = {o["kind"] for o in scene.objects}
    assert {"wall", "tree", "box", "stairs", "ramp", "hole"} <= kinds
    synth = Synthesizer(scene, config, 2, scene.rate_hz, 0)
    duration = path_length(scene.waypoints) / scene.speed_mps
    poses = true_poses(scene, np.arange(0.0, duration, 0.05 / scene.speed_mps))
    grid = grid_for(synth.geometry, poses, 0.05, 2.0)
    obstacles, holes = footprint_grids(synth.geometry, grid)
    forbidden = obstacles | holes
    corners = np.array(config.robot.footprint)
    u, v = np.meshgrid(np.linspace(0, 1, 12), np.linspace(0, 1, 12))
    lo, hi = corners.min(axis=0), corners.max(axis=0)
    footprint = np.column_stack([lo[0] + u.ravel() * (hi[0] - lo[0]), lo[1] + v.ravel() * (hi[1] - lo[1])])
    for pose in poses:
        c, s = np.cos(pose[2]), np.sin(pose[2])
        xy = footprint @ np.array([[c, s], [-s, c]]) + pose[:2]
        rows, cols = grid.cells(xy)
        assert not forbidden[rows, cols].any(), pose
    # every object comes into the camera's view on the way
    seen = set()
    rays = synth.rig.centre_rays[::3]
    for pose in poses[::20]:
        world_cam = pose_matrix(pose) @ synth.base_from_camera
        hits = cast(synth.geometry, world_cam[:3, 3], rays @ world_cam[:3, :3].T.astype(np.float32))
        seen.update(
            synth.geometry.surfaces[i].name.split(" step")[0].split(" top")[0]
            for i in np.unique(hits.surface[hits.hit])
        )
    inner = {o["name"] for o in scene.objects if o["kind"] != "wall"}
    assert inner <= seen


def test_other_mounting_sees_further() -> None:
    thesis = next(_synth("flat").frames_iter())
    high = next(_synth("flat_high").frames_iter())
    assert np.nanmax(high.range[high.labels == LABEL_GROUND]) > 1.5 * np.nanmax(
        thesis.range[thesis.labels == LABEL_GROUND]
    )
    assert (high.labels == LABEL_OBSTACLE).sum() > 100  # the box 3.5 m ahead


def test_odometry_drifts_from_the_true_start() -> None:
    scene = load_scene("courtyard", Config())
    synth = Synthesizer(scene, Config(), 400, scene.rate_hz, 0)
    assert np.allclose(synth.odom[0], synth.poses[0])
    error = np.hypot(*(synth.odom[-1, :2] - synth.poses[-1, :2]))
    assert 0.05 < error < 3.0
    still = _synth("flat", frames=30)
    assert np.allclose(still.odom, still.poses)

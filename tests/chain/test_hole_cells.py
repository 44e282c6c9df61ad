"""Hole cells of pits off the centre line: the far wall seen into is marked, not only where rays cross the ground.

Near (within the missing-ground test's range) the returns from below the ground mark their own cells; far
off, where dark returns are not kept, the rays of the far test mark the cells they passed over below the
ground, up to their return, and no farther when the range noise is larger than the chain's model.
"""

import dataclasses

import numpy as np

from tests.chain.scenes import Pit, Scene, drive, truth_cells
from tofnav_cli.chain.average import range_noise
from tofnav_cli.chain.pipeline import run_chain
from tofnav_cli.config import Config
from tofnav_cli.core.frames import ToFFrame
from tofnav_cli.evaluation.score import RunAccumulator
from tofnav_cli.evaluation.truth_files import TruthGrid

OFF_CENTRE = Scene(pits=[Pit((1.5, -1.4), (2.3, -0.45), 0.5)])
FAR_OFF_CENTRE = Scene(pits=[Pit((3.0, -1.3), (3.9, -0.5), 0.5)])  # 3.0 .. 3.9 m ahead: only the far test sees it


FAR_BESIDE = Scene(pits=[Pit((2.2, -1.0), (2.8, -0.2), 0.5)])
EXTRA_NOISE = 3.0  # range noise added, in std of the chain's model: about 3.2 times the model in all


def _noisier(frames: list[ToFFrame], extra: float) -> list[ToFFrame]:
    """The frames of a camera whose range noise is larger than the chain's model (the CamCube's) says."""
    out = []
    for i, f in enumerate(frames):
        rng = np.random.default_rng(100 + i)
        r = np.linalg.norm(f.points, axis=-1)
        sigma = range_noise(f.amplitude, r.shape, 12.5, 0.008)
        with np.errstate(invalid="ignore"):
            scale = 1.0 + extra * sigma * rng.standard_normal(r.shape) / r
        out.append(dataclasses.replace(f, points=(f.points * scale[..., None]).astype(np.float32)))
    return out


def _hole_recall(
    config: Config, frames: int = 6, scene: Scene = OFF_CENTRE, extra_noise: float = 0.0
) -> tuple[float, float]:
    """Hole-cell recall and precision of a short drive towards the pit, scored as ``tofnav evaluate``."""
    chain_frames, tf, hits = drive(scene, frames, 0.05)
    if extra_noise > 0.0:
        chain_frames = _noisier(chain_frames, extra_noise)
    origin, shape = (-1.0, -3.0), (120, 120)
    obstacles, holes_, seen = truth_cells(scene, hits, 0.05, origin, shape)
    acc = RunAccumulator(TruthGrid(0.05, origin, obstacles, holes_, seen))
    for r in run_chain(chain_frames, tf, config):
        acc.add_frame(np.zeros((0, 2)), r.costmap.cell_centres(r.costmap.holes), True)
    score = acc.result()["hole_cells"]
    return float(score["recall"]), float(score["precision"])


def test_the_far_wall_of_a_pit_off_the_centre_line_is_a_hole_cell() -> None:
    recall, precision = _hole_recall(Config())
    assert precision == 1.0
    assert recall >= 0.9


def test_a_far_pit_off_the_centre_line_is_marked_up_to_its_far_wall() -> None:
    recall, precision = _hole_recall(Config(), frames=4, scene=FAR_OFF_CENTRE)
    assert precision == 1.0
    assert recall >= 0.9
    crossing_only = Config()
    crossing_only.holes.far_ray_cell_rays = 0
    assert _hole_recall(crossing_only, frames=4, scene=FAR_OFF_CENTRE)[0] < 0.7  # the cells where rays cross the plane


def test_range_noise_beyond_the_model_does_not_carry_far_rays_past_the_far_wall() -> None:
    recall, precision = _hole_recall(Config(), scene=FAR_BESIDE, extra_noise=EXTRA_NOISE)
    assert precision == 1.0
    assert recall >= 0.9
    no_share = Config()
    no_share.holes.far_ray_min_share = 0.0  # every cell that the rays passed over, as far as noise carried them
    recall_all, precision_all = _hole_recall(no_share, scene=FAR_BESIDE, extra_noise=EXTRA_NOISE)
    assert precision_all < 0.9
    assert recall_all == recall

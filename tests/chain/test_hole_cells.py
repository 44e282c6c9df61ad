"""Hole cells of pits off the centre line: the far wall seen into is marked, not only where rays cross the ground."""

import numpy as np

from tests.chain.scenes import Pit, Scene, drive, truth_cells
from tofnav_cli.chain.pipeline import run_chain
from tofnav_cli.config import Config
from tofnav_cli.evaluation.score import RunAccumulator
from tofnav_cli.evaluation.truth_files import TruthGrid

OFF_CENTRE = Scene(pits=[Pit((1.5, -1.4), (2.3, -0.45), 0.5)])


def _hole_recall(config: Config, frames: int = 6) -> tuple[float, float]:
    """Hole-cell recall and precision of a short drive towards the pit, scored as ``tofnav evaluate``."""
    chain_frames, tf, hits = drive(OFF_CENTRE, frames, 0.05)
    origin, shape = (-1.0, -3.0), (120, 100)
    obstacles, holes_, seen = truth_cells(OFF_CENTRE, hits, 0.05, origin, shape)
    acc = RunAccumulator(TruthGrid(0.05, origin, obstacles, holes_, seen))
    for r in run_chain(chain_frames, tf, config):
        acc.add_frame(np.zeros((0, 2)), r.costmap.cell_centres(r.costmap.holes), True)
    score = acc.result()["hole_cells"]
    return float(score["recall"]), float(score["precision"])


def test_the_far_wall_of_a_pit_off_the_centre_line_is_a_hole_cell() -> None:
    recall, precision = _hole_recall(Config())
    assert precision == 1.0
    assert recall >= 0.9

"""Scores of a processed run against ground truth.

Cells: a detected cell counts as correct when a true cell lies within ``tolerance_cells`` of it (the
Chebyshev distance on the truth grid, default 1 cell = 0.05 m), and a true cell counts as found when a
detected cell lies within the tolerance. Only cells the camera saw (truth ``seen``, grown by the
tolerance for detections) are scored; a true obstacle cell is asked for only when the camera saw its
obstacle above the climbable step (:mod:`tofnav_cli.evaluation.visibility`), when the truth allows
computing it. Detected obstacle cells are the lethal cells of the per-frame costmaps accumulated over
the run, minus the cells marked as holes.

Holes: each connected group of true hole cells that the camera saw is one hole; it is detected when a
detected hole cell lies within the tolerance of it in some frame. False holes: frames whose true labels
hold no hole pixel but which report hole cells.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy import ndimage

from tofnav_cli.evaluation.truth_files import TruthGrid
from tofnav_cli.io.labels import LABEL_NAMES, Label

LABELS = LABEL_NAMES


@dataclass
class CellScore:
    precision: float
    recall: float
    f1: float
    detected: int
    truth: int
    true_positive_detections: int
    found_truth: int

    @classmethod
    def of_counts(cls, true_positive_detections: int, found_truth: int, detected: int, truth: int) -> CellScore:
        """Precision of the detections, recall of the true cells; with nothing to find, a detection is false."""
        precision = true_positive_detections / detected if detected else (1.0 if truth == 0 else 0.0)
        recall = found_truth / truth if truth else 1.0
        f1 = 2 * precision * recall / (precision + recall) if precision + recall > 0 else 0.0
        return cls(precision, recall, f1, detected, truth, true_positive_detections, found_truth)

    @property
    def nothing_to_find(self) -> bool:
        """No true cell was asked for: precision and recall say nothing about finding."""
        return self.truth == 0

    def to_dict(self) -> dict[str, Any]:
        return {**asdict(self), "nothing_to_find": self.nothing_to_find}


def pooled(scores: list[CellScore]) -> CellScore:
    """The score of several runs' counts together (each run weighs by its cells)."""
    return CellScore.of_counts(
        sum(s.true_positive_detections for s in scores),
        sum(s.found_truth for s in scores),
        sum(s.detected for s in scores),
        sum(s.truth for s in scores),
    )


def cell_score(entry: dict[str, Any]) -> CellScore:
    """A CellScore back from its ``to_dict``."""
    return CellScore.of_counts(
        int(entry["true_positive_detections"]), int(entry["found_truth"]), int(entry["detected"]), int(entry["truth"])
    )


def _grow(mask: npt.NDArray[np.bool_], cells: int) -> npt.NDArray[np.bool_]:
    if cells <= 0:
        return mask.copy()
    out: npt.NDArray[np.bool_] = ndimage.binary_dilation(mask, structure=np.ones((2 * cells + 1,) * 2, bool))
    return out


def score_cells(
    detected: npt.NDArray[np.bool_],
    truth: npt.NDArray[np.bool_],
    seen: npt.NDArray[np.bool_],
    tolerance_cells: int = 1,
    truth_seen: npt.NDArray[np.bool_] | None = None,
) -> CellScore:
    """Precision, recall and F1 of detected cells against true cells within the seen area.

    ``truth_seen`` (default ``seen``) restricts the true cells that recall asks for; detections are
    scored within ``seen`` against every true cell.
    """
    det = detected & _grow(seen, tolerance_cells)
    tru = truth & (seen if truth_seen is None else truth_seen)
    tp_det = int((det & _grow(truth, tolerance_cells)).sum())
    found = int((tru & _grow(det, tolerance_cells)).sum())
    return CellScore.of_counts(tp_det, found, int(det.sum()), int(tru.sum()))


@dataclass
class RunAccumulator:
    """Gathers a run's detections on the truth grid, frame by frame (bounded: grids of the truth's size)."""

    grid: TruthGrid
    tolerance_cells: int = 1
    hole_margin_cells: int = 0  # detected holes grown by this many cells are not obstacle detections
    obstacle_seen: npt.NDArray[np.bool_] | None = None  # true obstacle cells seen above the step
    hole_closest_m: dict[int, float] | None = None  # per true hole id, the nearest true range seeing into it
    well_seen: npt.NDArray[np.bool_] | None = None  # true obstacle cells seen by enough kept returns
    well_seen_info: dict[str, Any] = field(default_factory=dict)  # how they were counted, or why not
    obstacles: npt.NDArray[np.bool_] = field(init=False)
    holes: npt.NDArray[np.bool_] = field(init=False)
    frames: int = 0
    hole_frames_without_truth_hole: int = 0
    frames_without_truth_hole: int = 0
    confusion: npt.NDArray[np.int64] = field(default_factory=lambda: np.zeros((4, len(LABELS)), np.int64))
    pixel_frames: int = 0
    _hole_ids: npt.NDArray[np.int32] = field(init=False)
    _hole_found: set[int] = field(default_factory=set)

    def __post_init__(self) -> None:
        self.obstacles = np.zeros(self.grid.shape, bool)
        self.holes = np.zeros(self.grid.shape, bool)
        ids, _ = ndimage.label(self.grid.holes, structure=np.ones((3, 3), bool))
        self._hole_ids = _grow_labels(ids.astype(np.int32), self.tolerance_cells)

    def _mask(self, xy: npt.NDArray[np.float64]) -> npt.NDArray[np.bool_]:
        out = np.zeros(self.grid.shape, bool)
        rows, cols = self.grid.cells_of(np.asarray(xy, np.float64).reshape(-1, 2))
        out[rows, cols] = True
        return out

    def add_frame(
        self,
        lethal_xy: npt.NDArray[np.float64],
        hole_xy: npt.NDArray[np.float64],
        truth_has_hole: bool | None = None,
    ) -> None:
        """One frame's lethal cell centres and hole cell centres (odometry frame, K x 2)."""
        self.frames += 1
        holes = self._mask(hole_xy)
        self.obstacles |= self._mask(lethal_xy) & ~holes
        self.holes |= holes
        self._hole_found.update(int(i) for i in np.unique(self._hole_ids[holes]) if i > 0)
        if truth_has_hole is False:
            self.frames_without_truth_hole += 1
            self.hole_frames_without_truth_hole += int(holes.any())

    def add_lethal(self, lethal_xy: npt.NDArray[np.float64]) -> None:
        """Lethal cell centres of a costmap (odometry frame, K x 2); holes are taken out in :meth:`result`."""
        self.obstacles |= self._mask(lethal_xy)

    def add_labels(self, predicted: npt.NDArray[np.uint8], truth: npt.NDArray[np.uint8]) -> None:
        """Per-pixel confusion: rows the true label (0..3), columns the predicted one (0..4)."""
        t = np.clip(np.asarray(truth, np.int64).reshape(-1), 0, 3)
        p = np.clip(np.asarray(predicted, np.int64).reshape(-1), 0, len(LABELS) - 1)
        self.confusion += np.bincount(t * len(LABELS) + p, minlength=4 * len(LABELS)).reshape(4, len(LABELS))
        self.pixel_frames += 1

    def result(self) -> dict[str, Any]:
        g = self.grid
        holes_out = _grow(self.holes, self.hole_margin_cells)
        obstacle_seen = None if self.obstacle_seen is None else self.obstacle_seen & g.seen
        obstacle = score_cells(self.obstacles & ~holes_out, g.obstacles, g.seen, self.tolerance_cells, obstacle_seen)
        hole = score_cells(self.holes, g.holes, g.seen, self.tolerance_cells)
        well_seen = None
        if self.well_seen is not None:
            asked = self.well_seen & g.seen if obstacle_seen is None else self.well_seen & obstacle_seen
            detected = self.obstacles & ~holes_out
            score = score_cells(detected, g.obstacles, g.seen, self.tolerance_cells, asked)
            well_seen = {**score.to_dict(), **self.well_seen_info}
        ids, n = ndimage.label(g.holes, structure=np.ones((3, 3), bool))
        in_view = {int(i) for i in np.unique(ids[g.seen & g.holes]) if i > 0}
        found = sorted(in_view & self._hole_found)
        out: dict[str, Any] = {
            "frames": self.frames,
            "tolerance_cells": self.tolerance_cells,
            "tolerance_m": self.tolerance_cells * g.resolution,
            "hole_margin_cells": self.hole_margin_cells,
            "obstacle_cells": obstacle.to_dict(),
            "obstacle_truth_seen": "above max_step_m" if self.obstacle_seen is not None else "any hit",
            # recall over the true obstacle cells seen by enough returns that the amplitude filter kept
            "obstacle_cells_well_seen": well_seen,
            "obstacle_well_seen": self.well_seen_info,
            "hole_cells": hole.to_dict(),
            "holes": {"in_view": len(in_view), "detected": len(found), "total": int(n)},
            "hole_list": [
                {
                    "id": i,
                    "cells": int((ids == i).sum()),
                    "in_view": i in in_view,
                    "detected": i in self._hole_found,
                    "closest_seen_m": (
                        None
                        if self.hole_closest_m is None or i not in self.hole_closest_m
                        else round(self.hole_closest_m[i], 3)
                    ),
                }
                for i in range(1, n + 1)
            ],
            "false_hole_frames": self.hole_frames_without_truth_hole,
            "frames_without_hole": self.frames_without_truth_hole,
            "false_hole_rate": (
                self.hole_frames_without_truth_hole / self.frames_without_truth_hole
                if self.frames_without_truth_hole
                else 0.0
            ),
        }
        if self.pixel_frames:
            c = self.confusion
            out["pixel_confusion"] = {
                "rows_truth": ["none", "ground", "obstacle", "hole"],
                "columns_predicted": list(LABELS),
                "counts": c.tolist(),
            }
            o = Label.OBSTACLE  # the truth's rows use the same codes for none .. hole
            pred_obs, true_obs = c[:, o].sum(), c[o].sum()
            p = float(c[o, o] / pred_obs) if pred_obs else 0.0
            r = float(c[o, o] / true_obs) if true_obs else 0.0
            out["pixel_obstacle"] = {
                "precision": p,
                "recall": r,
                "f1": 2 * p * r / (p + r) if p + r else 0.0,
                "detected": int(pred_obs),
                "truth": int(true_obs),
                "nothing_to_find": int(true_obs) == 0,
            }
        return out


def _grow_labels(ids: npt.NDArray[np.int32], cells: int) -> npt.NDArray[np.int32]:
    """Spread every labelled region by ``cells`` (grey dilation: the larger id wins where two meet)."""
    if cells <= 0:
        return ids
    out: npt.NDArray[np.int32] = ndimage.grey_dilation(ids, size=(2 * cells + 1, 2 * cells + 1))
    return out

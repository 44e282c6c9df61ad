"""The temporal average filter of section 3.2.2, following the robot's motion.

The buffer holds the last N frames (points in their own camera frame and the odom -> camera transform
at their stamp). Each pixel of the newest frame is carried into every buffered frame (current camera
-> odom -> buffered camera), projected into that frame's image and compared with the point it measured
there: the pixel survives only when all buffered frames saw the same surface (radial distances within
``max_disagreement_m``); its value is the mean of the matched points, expressed in the current camera
frame. With a static camera this is exactly the thesis filter (same pixel, valid in all frames).
Memory is bounded by the deque of N frames.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from tofnav_cli.core.camera import CameraModel

Matrix = npt.NDArray[np.float64]


@dataclass
class _Buffered:
    points: npt.NDArray[np.float32]
    valid: npt.NDArray[np.bool_]
    odom_from_camera: Matrix


class TemporalAverage:
    """Bounded buffer of the last ``buffer_frames`` frames; :meth:`apply` filters the newest one."""

    def __init__(self, buffer_frames: int, max_disagreement_m: float) -> None:
        self.buffer_frames = max(1, int(buffer_frames))
        self.max_disagreement_m = float(max_disagreement_m)
        self._frames: deque[_Buffered] = deque(maxlen=self.buffer_frames)

    def __len__(self) -> int:
        return len(self._frames)

    def reset(self) -> None:
        self._frames.clear()

    def apply(
        self,
        points: npt.NDArray[np.float32],
        valid: npt.NDArray[np.bool_],
        odom_from_camera: Matrix,
        camera: CameraModel,
    ) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.bool_]]:
        """Push the frame, return (averaged points, validity). Until the buffer is full, a pixel must be
        valid in all frames buffered so far."""
        current = _Buffered(points.copy(), valid.copy(), np.asarray(odom_from_camera, np.float64))
        height, width = valid.shape
        keep = valid.copy()
        idx = np.flatnonzero(valid)
        p = points.reshape(-1, 3)[idx].astype(np.float64)
        ok = np.ones(idx.size, dtype=np.bool_)
        acc = p.copy()
        for old in self._frames:
            old_from_current = np.linalg.solve(old.odom_from_camera, current.odom_from_camera)
            q = p @ old_from_current[:3, :3].T + old_from_current[:3, 3]
            with np.errstate(invalid="ignore", divide="ignore"):
                front = q[:, 2] > 1e-6
                u, v = camera.project(np.where(front[:, None], q, 1.0))
            col = np.rint(u)
            row = np.rint(v)
            inside = front & (col >= 0) & (col < width) & (row >= 0) & (row < height)
            expected = np.linalg.norm(q, axis=1)
            best = np.full(idx.size, np.inf)
            measured = np.zeros((idx.size, 3))
            # after motion: the nearest pixel or one of its 8 neighbours, so that rounding to a pixel does not
            # fail grazing surfaces; a static camera compares the same pixel, as the thesis
            moved = not np.allclose(old_from_current, np.eye(4), atol=1e-9)
            offsets = (0, -1, 1) if moved else (0,)
            for dr in offsets:
                for dc in offsets:
                    rr = np.clip(np.where(inside, row, 0) + dr, 0, height - 1).astype(np.intp)
                    cc = np.clip(np.where(inside, col, 0) + dc, 0, width - 1).astype(np.intp)
                    cand = old.points[rr, cc].astype(np.float64)
                    with np.errstate(invalid="ignore"):
                        err = np.abs(np.linalg.norm(cand, axis=1) - expected)
                    better = inside & old.valid[rr, cc] & (err < best)
                    best = np.where(better, err, best)
                    measured[better] = cand[better]
            agree = best <= self.max_disagreement_m
            ok &= agree
            current_from_old = np.linalg.inv(old_from_current)
            back = (
                np.where(agree[:, None], measured, 0.0) @ current_from_old[:3, :3].T + current_from_old[:3, 3]
            )
            acc += np.where(agree[:, None], back, 0.0)
        n = len(self._frames) + 1
        self._frames.append(current)
        flat_keep = keep.reshape(-1)
        flat_keep[idx[~ok]] = False
        out = np.full((height * width, 3), np.nan, dtype=np.float64)
        out[idx[ok]] = acc[ok] / n
        return out.reshape(height, width, 3).astype(np.float32), keep

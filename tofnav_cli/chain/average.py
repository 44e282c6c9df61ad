"""The temporal average filter of section 3.2.2, following the robot's motion.

The buffer holds the last N frames (points in their own camera frame and the odom -> camera transform
at their stamp). Each pixel of the newest frame is carried into every buffered frame (current camera
-> odom -> buffered camera), projected into that frame's image (distortion applied) and compared with
the points measured there, at the pixel and its 8 neighbours: the buffered frame confirms the pixel
when one of them lies within ``max_disagreement_m`` in range of the carried point. The value is the
mean of the confirming points, expressed in the current camera frame.

Static camera: exactly the thesis filter (the same pixel, valid and confirming in all N frames).
After motion a buffered frame can say nothing about a point that projects outside its image (the view
moved) or behind a nearer surface (occluded from there): such frames are not counted; every other
buffered frame must confirm, and at least ``min_frames`` frames (current included, or all frames
buffered so far when fewer) must have. Memory is bounded by the deque of N frames.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from numba import njit

from tofnav_cli.core.camera import CameraModel

Matrix = npt.NDArray[np.float64]
NO_INFO, CONFIRMS, CONTRADICTS = 0, 1, 2


@dataclass
class _Buffered:
    points: npt.NDArray[np.float32]
    valid: npt.NDArray[np.bool_]
    odom_from_camera: Matrix


@njit(cache=True)
def _compare(
    p: npt.NDArray[np.float64],
    rot: npt.NDArray[np.float64],
    trans: npt.NDArray[np.float64],
    intr: npt.NDArray[np.float64],
    old_points: npt.NDArray[np.float32],
    old_valid: npt.NDArray[np.bool_],
    tol: float,
    search: int,
    occlusion: bool,
) -> tuple[npt.NDArray[np.uint8], npt.NDArray[np.float64]]:
    """Per point: NO_INFO / CONFIRMS / CONTRADICTS and the confirming point (buffered camera frame)."""
    n = p.shape[0]
    height, width = old_valid.shape
    fx, fy, cx, cy, k1, k2, p1, p2, k3 = (
        intr[0],
        intr[1],
        intr[2],
        intr[3],
        intr[4],
        intr[5],
        intr[6],
        intr[7],
        intr[8],
    )
    status = np.zeros(n, np.uint8)
    match = np.zeros((n, 3))
    for i in range(n):
        qx = rot[0, 0] * p[i, 0] + rot[0, 1] * p[i, 1] + rot[0, 2] * p[i, 2] + trans[0]
        qy = rot[1, 0] * p[i, 0] + rot[1, 1] * p[i, 1] + rot[1, 2] * p[i, 2] + trans[1]
        qz = rot[2, 0] * p[i, 0] + rot[2, 1] * p[i, 1] + rot[2, 2] * p[i, 2] + trans[2]
        if qz <= 1e-6:
            continue
        x = qx / qz
        y = qy / qz
        r2 = x * x + y * y
        radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
        yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
        col = int(np.rint(fx * xd + cx))
        row = int(np.rint(fy * yd + cy))
        if col < 0 or col >= width or row < 0 or row >= height:
            continue
        expected = np.sqrt(qx * qx + qy * qy + qz * qz)
        best = np.inf
        nearer = True
        any_valid = False
        for rr in range(max(0, row - search), min(height, row + search + 1)):
            for cc in range(max(0, col - search), min(width, col + search + 1)):
                if not old_valid[rr, cc]:
                    continue
                any_valid = True
                mx = old_points[rr, cc, 0]
                my = old_points[rr, cc, 1]
                mz = old_points[rr, cc, 2]
                measured = np.sqrt(mx * mx + my * my + mz * mz)
                err = abs(measured - expected)
                if measured > expected - tol:
                    nearer = False
                if err < best:
                    best = err
                    match[i, 0] = mx
                    match[i, 1] = my
                    match[i, 2] = mz
        if best <= tol:
            status[i] = CONFIRMS
        elif occlusion and any_valid and nearer:
            status[i] = NO_INFO
        else:
            status[i] = CONTRADICTS
    return status, match


class TemporalAverage:
    """Bounded buffer of the last ``buffer_frames`` frames; :meth:`apply` filters the newest one."""

    def __init__(self, buffer_frames: int, max_disagreement_m: float, min_frames: int = 3) -> None:
        self.buffer_frames = max(1, int(buffer_frames))
        self.max_disagreement_m = float(max_disagreement_m)
        self.min_frames = max(1, int(min_frames))
        self._frames: deque[_Buffered] = deque(maxlen=self.buffer_frames - 1 if self.buffer_frames > 1 else 0)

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
        """Push the frame, return (averaged points, validity)."""
        current = _Buffered(points.copy(), valid.copy(), np.asarray(odom_from_camera, np.float64))
        height, width = valid.shape
        idx = np.flatnonzero(valid)
        p = points.reshape(-1, 3)[idx].astype(np.float64)
        intr = np.array(
            [camera.fx, camera.fy, camera.cx, camera.cy, *camera.d[:2], *camera.d[2:4], camera.d[4]]
        )
        contradicted = np.zeros(idx.size, np.bool_)
        support = np.ones(idx.size, np.int32)
        acc = p.copy()
        all_static = True
        for old in self._frames:
            old_from_current = np.linalg.solve(old.odom_from_camera, current.odom_from_camera)
            moved = not np.allclose(old_from_current, np.eye(4), atol=1e-9)
            all_static &= not moved
            status, match = _compare(
                p,
                np.ascontiguousarray(old_from_current[:3, :3]),
                np.ascontiguousarray(old_from_current[:3, 3]),
                intr,
                old.points,
                old.valid,
                self.max_disagreement_m,
                1 if moved else 0,
                moved,
            )
            if not moved:
                status[status == NO_INFO] = CONTRADICTS  # a static camera sees every pixel in every frame
            agree = status == CONFIRMS
            contradicted |= status == CONTRADICTS
            support += agree
            current_from_old = np.linalg.inv(old_from_current)
            back = match[agree] @ current_from_old[:3, :3].T + current_from_old[:3, 3]
            acc[agree] += back
        needed = len(self._frames) + 1 if all_static else min(self.min_frames, len(self._frames) + 1)
        ok = ~contradicted & (support >= needed)
        self._frames.append(current)
        keep = np.zeros(height * width, np.bool_)
        keep[idx[ok]] = True
        out = np.full((height * width, 3), np.nan, dtype=np.float64)
        out[idx[ok]] = acc[ok] / support[ok, None]
        return out.reshape(height, width, 3).astype(np.float32), keep.reshape(height, width)

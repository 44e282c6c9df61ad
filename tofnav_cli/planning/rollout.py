"""The local planner's inner loops compiled: trajectory rollouts, footprint checks and cell lookups.

Each kernel does the float64 operations of the numpy expressions it replaces, in the same order, so
that the local planner's results are the same bit for bit (``tests/planning/test_rollout_kernels.py``
runs the planner against its former numpy form). The sines and cosines stay in numpy: the kernels take
them as arrays, so that no libm of a platform can differ from numpy's.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
from numba import njit

import tofnav_cli.core.compiled  # noqa: F401  (a compilation at run time says so)

Array = npt.NDArray[np.float64]
Pieces = tuple[npt.NDArray[np.int64], Array]  # see outline_pieces
PIECE_POINTS = 8  # outline points checked together when the distance table clears them all
CLEARED_MARGIN_M = 1e-6  # far above the rounding of the points and of the distance table


def outline_pieces(outline: Array, resolution: float) -> Pieces:
    """The outline cut into runs of consecutive points, each with a middle point: ((first, end, middle,
    border) per run, reach per run). No point of a run can lie in a lethal cell when the distance of the
    middle point's cell to the nearest lethal cell centre exceeds the reach (the run's farthest point from
    the middle, plus a cell diagonal, which bounds both points' offsets from their cell centres), and
    none can leave the grid when that cell is ``border`` cells inside it."""
    index, reach = [], []
    for first in range(0, len(outline), PIECE_POINTS):
        end = min(first + PIECE_POINTS, len(outline))
        middle = (first + end) // 2
        spread = float(np.max(np.hypot(*(outline[first:end] - outline[middle]).T)))
        index.append((first, end, middle, math.ceil(spread / resolution) + 2))
        reach.append(spread + resolution * math.sqrt(2.0) + CLEARED_MARGIN_M)
    return np.asarray(index, np.int64).reshape(-1, 4), np.asarray(reach, np.float64)


@njit(cache=True, nogil=True)
def _cell(x: float, y: float, ox: float, oy: float, res: float, rows: int, cols: int) -> tuple[int, int, bool]:
    c = math.floor((x - ox) / res)
    r = math.floor((y - oy) / res)
    return r, c, 0 <= r < rows and 0 <= c < cols


@njit(cache=True, nogil=True)
def lookup_cells(
    x: Array, y: Array, table: npt.NDArray[np.float64], outside: float, ox: float, oy: float, res: float
) -> Array:
    """``table`` at the cells of the points (x, y), ``outside`` beyond the grid (float64 out)."""
    rows, cols = table.shape
    out = np.empty(x.size)
    for i in range(x.size):
        r, c, inside = _cell(x[i], y[i], ox, oy, res, rows, cols)
        out[i] = table[r, c] if inside else outside
    return out


@njit(cache=True, nogil=True)
def highest_along(
    x: Array, y: Array, table: npt.NDArray[np.float64], outside: float, ox: float, oy: float, res: float
) -> Array:
    """Per trajectory (rows of x, y), the highest ``table`` value at its poses' cells."""
    rows, cols = table.shape
    count, steps = x.shape
    out = np.empty(count)
    for i in range(count):
        best = -np.inf
        for k in range(steps):
            r, c, inside = _cell(x[i, k], y[i, k], ox, oy, res, rows, cols)
            value = table[r, c] if inside else outside
            best = max(best, value)
        out[i] = best
    return out


@njit(cache=True, nogil=True)
def _outline_touches(
    x: float,
    y: float,
    cos_yaw: float,
    sin_yaw: float,
    outline: Array,
    pieces: Pieces,
    distance: Array,
    lethal: npt.NDArray[np.bool_],
    ox: float,
    oy: float,
    res: float,
) -> bool:
    """A point of the footprint outline at pose (x, y, yaw) is on a lethal cell or off the grid."""
    rows, cols = lethal.shape
    index, reach = pieces
    for q in range(index.shape[0]):
        a, border = index[q, 2], index[q, 3]
        px = x + cos_yaw * outline[a, 0] - sin_yaw * outline[a, 1]
        py = y + sin_yaw * outline[a, 0] + cos_yaw * outline[a, 1]
        r, c, _ = _cell(px, py, ox, oy, res, rows, cols)
        if border <= r < rows - border and border <= c < cols - border and distance[r, c] > reach[q]:
            continue
        for j in range(index[q, 0], index[q, 1]):
            px = x + cos_yaw * outline[j, 0] - sin_yaw * outline[j, 1]
            py = y + sin_yaw * outline[j, 0] + cos_yaw * outline[j, 1]
            r, c, inside = _cell(px, py, ox, oy, res, rows, cols)
            if not inside or lethal[r, c]:
                return True
    return False


@njit(cache=True, nogil=True)
def footprint_collides(
    x: Array,
    y: Array,
    cos_yaw: Array,
    sin_yaw: Array,
    outline: Array,
    pieces: Pieces,
    blocked: npt.NDArray[np.bool_],
    distance: Array,
    lethal: npt.NDArray[np.bool_],
    near_m: float,
    ox: float,
    oy: float,
    res: float,
) -> npt.NDArray[np.bool_]:
    """Per pose: centre in a blocked cell (or off the grid), or, within ``near_m`` of a lethal cell, a
    point of the footprint outline on a lethal cell (or off the grid)."""
    rows, cols = blocked.shape
    out = np.empty(x.size, np.bool_)
    for i in range(x.size):
        r, c, inside = _cell(x[i], y[i], ox, oy, res, rows, cols)
        out[i] = (
            not inside
            or blocked[r, c]
            or (
                distance[r, c] <= near_m
                and _outline_touches(x[i], y[i], cos_yaw[i], sin_yaw[i], outline, pieces, distance, lethal, ox, oy, res)
            )
        )
    return out


@njit(cache=True, nogil=True)
def ramp_velocities(
    start: float, target: Array, step_limit: float, steps: int, ramp: bool
) -> tuple[npt.NDArray[np.float64], Array]:
    """Velocity per sample and step (S, steps): constant ``target``, or from ``start`` towards it by at
    most ``step_limit`` a step; and the first step's velocity per sample."""
    count = target.size
    out = np.empty((count, steps))
    first = np.empty(count)
    for i in range(count):
        value = start if ramp else target[i]
        first[i] = value
        for k in range(steps):
            if ramp:
                change = target[i] - value
                if change < -step_limit:
                    change = -step_limit
                elif change > step_limit:
                    change = step_limit
                value = value + change
                if k == 0:
                    first[i] = value
            out[i, k] = value
    return out, first


@njit(cache=True, nogil=True)
def headings(yaw0: float, rot: Array, dt: float) -> Array:
    """Heading per sample after each step (S, steps + 1), from ``yaw0`` at the turn rates ``rot``."""
    count, steps = rot.shape
    out = np.empty((count, steps + 1))
    for i in range(count):
        out[i, 0] = yaw0
        for k in range(steps):
            out[i, k + 1] = out[i, k] + rot[i, k] * dt
    return out


@njit(cache=True, nogil=True)
def positions(x0: float, y0: float, vel: Array, cos_yaw: Array, sin_yaw: Array, dt: float) -> tuple[Array, Array]:
    """Positions per sample after each step (S, steps + 1) at speeds ``vel`` along the headings."""
    count, steps = vel.shape
    xs = np.empty((count, steps + 1))
    ys = np.empty((count, steps + 1))
    for i in range(count):
        xs[i, 0] = x0
        ys[i, 0] = y0
        for k in range(steps):
            xs[i, k + 1] = xs[i, k] + vel[i, k] * cos_yaw[i, k] * dt
            ys[i, k + 1] = ys[i, k] + vel[i, k] * sin_yaw[i, k] * dt
    return xs, ys


@njit(cache=True, nogil=True)
def sample_rollouts(
    v0: float,
    w0: float,
    yaw0: float,
    v: Array,
    w: Array,
    v_step: float,
    w_step: float,
    steps: int,
    ramp: bool,
    dt: float,
) -> tuple[Array, Array, Array, Array]:
    """For the speed samples ``v``: speeds (V, steps) and first-step speeds (V,); for the turn-rate samples
    ``w``: first-step turn rates (W,) and headings (W, steps + 1). A trajectory's headings depend on its
    turn rate alone, so the V x W trajectories share W rows of headings (and of their sines and cosines)."""
    vel, first_v = ramp_velocities(v0, v, v_step, steps, ramp)
    rot, first_w = ramp_velocities(w0, w, w_step, steps, ramp)
    return vel, first_v, first_w, headings(yaw0, rot, dt)


@njit(cache=True, nogil=True)
def score_rollouts(
    x0: float,
    y0: float,
    vel: Array,
    cos_yaw: Array,
    sin_yaw: Array,
    dt: float,
    outline: Array,
    pieces: Pieces,
    blocked: npt.NDArray[np.bool_],
    distance: Array,
    lethal: npt.NDArray[np.bool_],
    near_m: float,
    path_distance: Array,
    costs: Array,
    cost_outside: float,
    ox: float,
    oy: float,
    res: float,
) -> tuple[Array, Array, npt.NDArray[np.bool_], Array, Array]:
    """The V x W trajectories (speed row i // W, heading row i % W): positions (V W, steps + 1), and per
    trajectory: collides, the path distance at its end (inf off the grid), the highest cost along it. A
    trajectory's check stops at its first collision."""
    speeds, steps = vel.shape
    turns = cos_yaw.shape[0]
    count = speeds * turns
    rows, cols = costs.shape
    xs = np.empty((count, steps + 1))
    ys = np.empty((count, steps + 1))
    collide = np.zeros(count, np.bool_)
    end_distance = np.empty(count)
    highest = np.empty(count)
    for i in range(count):
        a, b = i // turns, i % turns
        xs[i, 0] = x0
        ys[i, 0] = y0
        for k in range(steps):
            xs[i, k + 1] = xs[i, k] + vel[a, k] * cos_yaw[b, k] * dt
            ys[i, k + 1] = ys[i, k] + vel[a, k] * sin_yaw[b, k] * dt
        for k in range(steps + 1):
            r, c, inside = _cell(xs[i, k], ys[i, k], ox, oy, res, rows, cols)
            if (
                not inside
                or blocked[r, c]
                or (
                    distance[r, c] <= near_m
                    and _outline_touches(
                        xs[i, k], ys[i, k], cos_yaw[b, k], sin_yaw[b, k], outline, pieces, distance, lethal, ox, oy, res
                    )
                )
            ):
                collide[i] = True
                break
        r, c, inside = _cell(xs[i, steps], ys[i, steps], ox, oy, res, rows, cols)
        end_distance[i] = path_distance[r, c] if inside else np.inf
        best = -np.inf
        for k in range(steps + 1):
            r, c, inside = _cell(xs[i, k], ys[i, k], ox, oy, res, rows, cols)
            value = costs[r, c] if inside else cost_outside
            best = max(best, value)
        highest[i] = best
    return xs, ys, collide, end_distance, highest


@njit(cache=True, nogil=True)
def window_end(plan_x: Array, plan_y: Array, start: int, x: float, y: float, half: float) -> int:
    """Offset from ``start`` of the first plan pose outside the square window of half side ``half`` around
    (x, y); the number of poses from ``start`` when none is."""
    for j in range(start, plan_x.size):
        if not (abs(plan_x[j] - x) <= half and abs(plan_y[j] - y) <= half):
            return j - start
    return plan_x.size - start

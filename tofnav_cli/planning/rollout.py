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
def footprint_collides(
    x: Array,
    y: Array,
    cos_yaw: Array,
    sin_yaw: Array,
    outline: Array,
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
        if not inside or blocked[r, c]:
            out[i] = True
            continue
        if not distance[r, c] <= near_m:
            out[i] = False
            continue
        touched = False
        for j in range(outline.shape[0]):
            px = x[i] + cos_yaw[i] * outline[j, 0] - sin_yaw[i] * outline[j, 1]
            py = y[i] + sin_yaw[i] * outline[j, 0] + cos_yaw[i] * outline[j, 1]
            r, c, inside = _cell(px, py, ox, oy, res, rows, cols)
            if not inside or lethal[r, c]:
                touched = True
                break
        out[i] = touched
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

"""The lattice planner's search compiled: motion primitives, their costs, Dubins shots and the A* loop.

Each function does the float64 operations of the Python planner it replaced, in the same order, so that
the plans are the same bit for bit (``tests/planning/test_lattice_kernels.py`` runs both): the
primitives' points are numpy's linspace, a primitive's cost is numpy's mean (pairwise summation, as
``np.add.reduce``), the open list is a binary heap of (f, node index) as Python's heapq. The sines and
cosines are libm's, which numpy's are on the machines numpy leaves float64 trigonometry to libm (every
x86-64 without AVX-512 and every ARM); the test says so where they differ. Two tests compare a
distance with a threshold only (the shot radius, the Dubins end error): those use libm's hypot where
Python has its own.
"""

from __future__ import annotations

import heapq
import math
from typing import Any

import numpy as np
import numpy.typing as npt
from numba import njit

import tofnav_cli.core.compiled  # noqa: F401  (a compilation at run time says so)

Array = npt.NDArray[np.float64]
TWO_PI = 2.0 * math.pi
SUM_BLOCK = 128  # numpy's pairwise summation block


@njit(cache=True, nogil=True)
def mod2pi(a: float) -> float:
    return a - TWO_PI * math.floor(a / TWO_PI)


@njit(cache=True, nogil=True)
def _block_sum(a: Array, first: int, n: int) -> float:
    """numpy's sum of at most one block (pairwise_sum in loops_utils.h below its split)."""
    if n < 8:
        res = -0.0
        for i in range(first, first + n):
            res += a[i]
        return res
    r = a[first : first + 8].copy()
    i = 8
    while i < n - (n % 8):
        for j in range(8):
            r[j] += a[first + i + j]
        i += 8
    res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]))
    while i < n:
        res += a[first + i]
        i += 1
    return float(res)


@njit(cache=True, nogil=True)
def _pairwise_sum(a: Array) -> float:
    """numpy's pairwise sum of ``a``, so that means equal np.mean's. numpy halves a run longer than a
    block (rounding the half down to a multiple of 8) and adds the halves' sums; the halving is done
    here with a stack of runs, as numba's cache cannot hold a recursive function."""
    runs = np.empty((128, 3), np.int64)  # first, length, 1 = add the last two sums
    sums = np.empty(128)
    runs[0, 0], runs[0, 1], runs[0, 2] = 0, a.size, 0
    pending, done = 1, 0
    while pending:
        pending -= 1
        first, n, join = runs[pending, 0], runs[pending, 1], runs[pending, 2]
        if join:
            done -= 1
            sums[done - 1] = sums[done - 1] + sums[done]
        elif n <= SUM_BLOCK:
            sums[done] = _block_sum(a, first, n)
            done += 1
        else:
            half = n // 2
            half -= half % 8
            runs[pending, 0], runs[pending, 1], runs[pending, 2] = 0, 0, 1
            runs[pending + 1, 0], runs[pending + 1, 1], runs[pending + 1, 2] = first + half, n - half, 0
            runs[pending + 2, 0], runs[pending + 2, 1], runs[pending + 2, 2] = first, half, 0
            pending += 3
    return float(sums[0])


@njit(cache=True, nogil=True)
def arc(x: float, y: float, yaw: float, curvature: float, length: float, spacing: float) -> Array:
    """Poses (K, 3) along a constant-curvature arc from (x, y, yaw), the start excluded."""
    count = max(1, math.ceil(length / spacing))
    step = length / count
    out = np.empty((count, 3))
    straight = abs(curvature) < 1e-12
    r = 1.0 if straight else 1.0 / curvature
    c0, s0 = math.cos(yaw), math.sin(yaw)
    for i in range(1, count + 1):
        s = (i * step if step != 0.0 else i / count * length) + 0.0
        if i == count:
            s = length
        k = i - 1
        if straight:
            out[k, 0], out[k, 1], out[k, 2] = x + s * c0, y + s * s0, yaw
        else:
            th = yaw + s * curvature
            out[k, 0], out[k, 1], out[k, 2] = x + r * (math.sin(th) - s0), y - r * (math.cos(th) - c0), th
    return out


@njit(cache=True, nogil=True)
def path_cost(points: Array, weights: Array, spacing: float, ox: float, oy: float, res: float) -> float:
    """Mean weight of the points' cells times their length in cells; inf when one is off the grid or
    impassable."""
    rows, cols = weights.shape
    n = points.shape[0]
    w = np.empty(n)
    for i in range(n):
        c = math.floor((points[i, 0] - ox) / res)
        r = math.floor((points[i, 1] - oy) / res)
        if not (0 <= r < rows and 0 <= c < cols):
            return np.inf
        w[i] = weights[r, c]
        if not math.isfinite(w[i]):
            return np.inf
    return float((_pairwise_sum(w) + 0.0) / n * (n * spacing) / res)


@njit(cache=True, nogil=True)
def _dubins_words(alpha: float, beta: float, d: float) -> list[tuple[int, float, float, float]]:
    """(word, t, p, q) of the Dubins words that exist; words LSL, RSR, LSR, RSL, RLR, LRL are 0..5."""
    sa, sb, ca, cb = math.sin(alpha), math.sin(beta), math.cos(alpha), math.cos(beta)
    cab = math.cos(alpha - beta)
    words = [(0, 0.0, 0.0, 0.0)]
    words.clear()
    p2 = 2 + d * d - 2 * cab + 2 * d * (sa - sb)
    if p2 >= 0:
        tmp = math.atan2(cb - ca, d + sa - sb)
        words.append((0, mod2pi(-alpha + tmp), math.sqrt(p2), mod2pi(beta - tmp)))
    p2 = 2 + d * d - 2 * cab + 2 * d * (sb - sa)
    if p2 >= 0:
        tmp = math.atan2(ca - cb, d - sa + sb)
        words.append((1, mod2pi(alpha - tmp), math.sqrt(p2), mod2pi(-beta + tmp)))
    p2 = -2 + d * d + 2 * cab + 2 * d * (sa + sb)
    if p2 >= 0:
        p = math.sqrt(p2)
        tmp = math.atan2(-ca - cb, d + sa + sb) - math.atan2(-2.0, p)
        words.append((2, mod2pi(-alpha + tmp), p, mod2pi(-mod2pi(beta) + tmp)))
    p2 = d * d - 2 + 2 * cab - 2 * d * (sa + sb)
    if p2 >= 0:
        p = math.sqrt(p2)
        tmp = math.atan2(ca + cb, d - sa - sb) - math.atan2(2.0, p)
        words.append((3, mod2pi(alpha - tmp), p, mod2pi(beta - tmp)))
    c = (6.0 - d * d + 2 * cab + 2 * d * (sa - sb)) / 8.0
    if abs(c) <= 1:
        p = mod2pi(TWO_PI - math.acos(c))
        t = mod2pi(alpha - math.atan2(ca - cb, d - sa + sb) + p / 2)
        words.append((4, t, p, mod2pi(alpha - beta - t + p)))
    c = (6.0 - d * d + 2 * cab + 2 * d * (sb - sa)) / 8.0
    if abs(c) <= 1:
        p = mod2pi(TWO_PI - math.acos(c))
        t = mod2pi(-alpha - math.atan2(ca - cb, d + sa - sb) + p / 2)
        words.append((5, t, p, mod2pi(mod2pi(beta) - alpha - t + p)))
    return words


# the turn of each segment of the six words, in units of 1 / radius (L +1, S 0, R -1)
WORD_TURNS = np.array([[1, 0, 1], [-1, 0, -1], [1, 0, -1], [-1, 0, 1], [-1, 1, -1], [1, -1, 1]], np.int64)


@njit(cache=True, nogil=True)
def dubins(
    x: float, y: float, yaw: float, goal: Array, radius: float, spacing: float, turns: npt.NDArray[np.int64]
) -> Array:
    """Poses along the shortest Dubins path whose end meets the goal pose, start excluded; (0, 3) if none."""
    dx, dy = goal[0] - x, goal[1] - y
    d = math.hypot(dx, dy) / radius
    phi = math.atan2(dy, dx)
    alpha, beta = mod2pi(yaw - phi), mod2pi(goal[2] - phi)
    words = _dubins_words(alpha, beta, d)
    order = np.argsort(np.array([(w[1] + w[2]) + w[3] for w in words]), kind="mergesort")
    best = np.empty((0, 3))
    best_length = np.inf
    for index in order:
        word, t, p, q = words[index]
        total = (((0 + t) + p) + q) * radius
        if total >= best_length:
            continue
        lengths = (t, p, q)
        px, py, pyaw = x, y, yaw
        chunks = []
        for segment in range(3):
            if lengths[segment] * radius < 1e-9:
                continue
            turn = turns[word, segment]
            curvature = 1.0 / radius if turn == 1 else (-1.0 / radius if turn == -1 else 0.0)
            chunk = arc(px, py, pyaw, curvature, lengths[segment] * radius, spacing)
            chunks.append(chunk)
            px, py, pyaw = chunk[-1, 0], chunk[-1, 1], chunk[-1, 2]
        if len(chunks) == 0:
            continue
        end_error = math.hypot(px - goal[0], py - goal[1])
        turn_error = pyaw - goal[2]
        turn_error -= TWO_PI * np.round(turn_error / TWO_PI)
        if end_error > 1e-6 * max(1.0, radius) or abs(turn_error) > 1e-6:
            continue
        best = _stack(chunks)
        best_length = total
    return best


@njit(cache=True, nogil=True)
def _stack(chunks: list[Array]) -> Array:
    size = 0
    for chunk in chunks:
        size += chunk.shape[0]
    out = np.empty((size, 3))
    at = 0
    for chunk in chunks:
        out[at : at + chunk.shape[0]] = chunk
        at += chunk.shape[0]
    return out


@njit(cache=True, nogil=True)
def _grown(values: npt.NDArray[Any], size: int) -> npt.NDArray[Any]:
    if size < values.size:
        return values
    out = np.empty(values.size * 2, values.dtype)
    out[: values.size] = values
    return out


@njit(cache=True, nogil=True)
def search(
    start: Array,
    h0: int,
    goal: Array,
    weights: Array,
    to_goal: Array,
    heuristic_scale: float,
    radius: float,
    headings: int,
    spacing: float,
    bin_size: float,
    max_expansions: int,
    ox: float,
    oy: float,
    res: float,
    turns: npt.NDArray[np.int64],
) -> tuple[Array, float, int, Array]:
    """A* over (x, y, heading) from ``start`` (heading index ``h0``) to the goal pose.

    Returns the path's poses (start first; (0, 3) when none was found), its cost, the states expanded and
    the expanded pose closest to the goal (distance, x, y)."""
    rows, cols = weights.shape
    step = radius * (TWO_PI / headings)
    bins_x = int(cols * res / bin_size) + 2
    bins_y = int(rows * res / bin_size) + 2
    closed = np.zeros((bins_x, bins_y, headings), np.bool_)
    node_pose = np.empty((1024, 3))
    node_turn = np.empty(1024, np.int64)
    node_heading = np.empty(1024, np.int64)
    node_parent = np.empty(1024, np.int64)
    node_g = np.empty(1024)
    node_pose[0] = start
    node_turn[0], node_heading[0], node_parent[0], node_g[0] = 0, h0, -1, 0.0
    nodes = 1
    r0, c0 = math.floor((start[1] - oy) / res), math.floor((start[0] - ox) / res)
    heap = [(heuristic_scale * to_goal[r0, c0], 0)]
    expanded = 0
    closest = np.array([np.inf, start[0], start[1]])
    finish, shot, total = -1, np.empty((0, 3)), np.inf
    while len(heap) > 0 and expanded < max_expansions:
        _, index = heapq.heappop(heap)
        x, y, yaw = node_pose[index, 0], node_pose[index, 1], node_pose[index, 2]
        h, g = node_heading[index], node_g[index]
        bx, by = math.floor((x - ox) / bin_size), math.floor((y - oy) / bin_size)
        if closed[bx, by, h]:
            continue
        closed[bx, by, h] = True
        expanded += 1
        dist = math.hypot(goal[0] - x, goal[1] - y)
        if dist < closest[0]:
            closest[0], closest[1], closest[2] = dist, x, y
        if expanded % 4 == 1 or dist < 4 * radius:
            candidate = dubins(x, y, yaw, goal, radius, spacing, turns)
            if candidate.shape[0] > 0:
                cost = path_cost(candidate, weights, spacing, ox, oy, res)
                if math.isfinite(cost):
                    finish, shot, total = index, candidate, g + cost
                    break
        for turn in (0, 1, -1):
            points = arc(x, y, yaw, turn / radius, step, spacing)
            cost = path_cost(points, weights, spacing, ox, oy, res)
            if not math.isfinite(cost):
                continue
            nh = (h + turn) % headings
            ex, ey, eyaw = points[-1, 0], points[-1, 1], points[-1, 2]
            if closed[math.floor((ex - ox) / bin_size), math.floor((ey - oy) / bin_size), nh]:
                continue
            r, c = math.floor((ey - oy) / res), math.floor((ex - ox) / res)
            hv = heuristic_scale * to_goal[r, c]
            if not math.isfinite(hv):
                continue
            if nodes == node_g.size:
                node_pose = np.concatenate((node_pose, np.empty_like(node_pose)))
                node_turn, node_heading = _grown(node_turn, nodes), _grown(node_heading, nodes)
                node_parent, node_g = _grown(node_parent, nodes), _grown(node_g, nodes)
            node_pose[nodes, 0], node_pose[nodes, 1], node_pose[nodes, 2] = ex, ey, eyaw
            node_turn[nodes], node_heading[nodes], node_parent[nodes], node_g[nodes] = turn, nh, index, g + cost
            heapq.heappush(heap, (g + cost + hv, nodes))
            nodes += 1
    if finish < 0:
        return np.empty((0, 3)), np.inf, expanded, closest
    chain = [finish]
    while node_parent[chain[-1]] >= 0:
        chain.append(node_parent[chain[-1]])
    chunks = [start.reshape(1, 3).copy()]
    for k in range(len(chain) - 2, -1, -1):
        node, parent = chain[k], chain[k + 1]
        px, py, pyaw = node_pose[parent, 0], node_pose[parent, 1], node_pose[parent, 2]
        chunks.append(arc(px, py, pyaw, node_turn[node] / radius, step, spacing))
    chunks.append(shot)
    return _stack(chunks), total, expanded, closest

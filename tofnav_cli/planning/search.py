"""Compiled shortest-path propagation on an 8-connected grid (Dijkstra and A*).

The graph: every passable cell is a node; a step to one of the 8 neighbours costs
``length * (w[a] + w[b]) / 2`` with length 1 (edge) or sqrt(2) (corner), ``w`` the per-cell weight
(``inf`` where the cell is impassable). A diagonal step is allowed only when both cells it passes
between are passable, so a path never squeezes between two blocked corners. The propagation runs
from the sources until the target is settled (or everything reachable is).

Dijkstra keeps its open cells in a bucket queue whose bucket width is the smallest weight, the
cheapest possible step: a cell in the lowest bucket cannot be improved by another cell of that
bucket (it would need a cheaper step), so every cell of the bucket is final and the bucket is
emptied in any order at constant cost per operation. The labels stay exact floats; only the order is
bucketed. A* orders by cost plus the octile distance to the target times the smallest weight
(consistent, never an overestimate) on an indexed binary heap with decrease-key. Both return the
exact optimum of this graph.

The arrays work on the grid padded with one impassable cell on every side, so that a neighbour
never needs a bounds check; :func:`shortest_paths` hides the padding.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from numba import njit

import tofnav_cli.core.compiled  # noqa: F401  (a compilation at run time says so)

SQRT2 = 1.4142135623730951
BLOCKED = np.uint8(1)
CLOSED = np.uint8(2)


@njit(cache=True)
def _prepare(
    weights: npt.NDArray[np.float64],
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.uint8], float, float]:
    rows, cols = weights.shape
    padded = np.full((rows + 2, cols + 2), np.inf)
    padded[1:-1, 1:-1] = weights
    w = padded.ravel()
    state = np.zeros(w.size, dtype=np.uint8)
    wmin = np.inf
    wmax = 0.0
    for i in range(w.size):
        if np.isfinite(w[i]):
            wmin = min(wmin, w[i])
            wmax = max(wmax, w[i])
        else:
            state[i] = BLOCKED
    return w, state, wmin, wmax


@njit(cache=True)
def _offsets(stride: int) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    offsets = np.array([1, -1, stride, -stride, stride + 1, stride - 1, -stride + 1, -stride - 1])
    columns = np.array([0, 0, 0, 0, 1, -1, 1, -1])
    return offsets, columns


@njit(cache=True)
def dijkstra_buckets(
    weights: npt.NDArray[np.float64], sources: npt.NDArray[np.int64], target: int, cap: int
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int32], int, int]:
    """Padded potential and parents, last settled padded cell, settled count (bucket queue).

    ``cap`` is the capacity of each bucket; the settled count is -1 when a bucket overflowed.
    """
    cols = weights.shape[1]
    stride = cols + 2
    w, state, wmin, wmax = _prepare(weights)
    potential = np.full(w.size, np.inf)
    parent = np.full(w.size, -1, dtype=np.int32)
    if not np.isfinite(wmin):
        return potential, parent, -1, 0
    inv_width = 1.0 / wmin
    nb = int(np.ceil(SQRT2 * wmax / wmin)) + 2
    buckets = np.empty((nb, cap), dtype=np.int32)
    counts = np.zeros(nb, dtype=np.int64)
    offsets, columns = _offsets(stride)
    pending = 0
    for s in sources:
        ps = (s // cols + 1) * stride + s % cols + 1
        if state[ps] == 0 and potential[ps] > 0.0:
            potential[ps] = 0.0
            buckets[0, counts[0]] = ps
            counts[0] += 1
            pending += 1
    ptarget = (target // cols + 1) * stride + target % cols + 1 if target >= 0 else -1
    last = -1
    settled = 0
    level = 0
    done = False
    while pending > 0 and not done:
        b = level % nb
        while counts[b] > 0:
            counts[b] -= 1
            pending -= 1
            cur = buckets[b, counts[b]]
            if state[cur] & CLOSED:
                continue
            state[cur] |= CLOSED
            settled += 1
            last = cur
            if cur == ptarget:
                done = True
                break
            g = potential[cur]
            wc = w[cur]
            for k in range(8):
                nxt = cur + offsets[k]
                if state[nxt] & BLOCKED:
                    continue
                if k < 4:
                    cand = g + 0.5 * (wc + w[nxt])
                else:
                    dc = columns[k]
                    if (state[cur + dc] | state[nxt - dc]) & BLOCKED:
                        continue
                    cand = g + (0.5 * SQRT2) * (wc + w[nxt])
                if cand < potential[nxt]:
                    potential[nxt] = cand
                    parent[nxt] = cur
                    q = np.int64(cand * inv_width) % nb
                    if counts[q] == cap:
                        return potential, parent, last, -1
                    buckets[q, counts[q]] = nxt
                    counts[q] += 1
                    pending += 1
        level += 1
    return potential, parent, last, settled


@njit(cache=True)
def _sift_up(heap: npt.NDArray[np.int32], keys: npt.NDArray[np.float64], pos: npt.NDArray[np.int32], i: int) -> None:
    node = heap[i]
    key = keys[i]
    while i > 0:
        up = (i - 1) >> 1
        if keys[up] <= key:
            break
        heap[i] = heap[up]
        keys[i] = keys[up]
        pos[heap[i]] = i
        i = up
    heap[i] = node
    keys[i] = key
    pos[node] = i


@njit(cache=True)
def _sift_down(
    heap: npt.NDArray[np.int32], keys: npt.NDArray[np.float64], pos: npt.NDArray[np.int32], i: int, size: int
) -> None:
    node = heap[i]
    key = keys[i]
    while True:
        child = 2 * i + 1
        if child >= size:
            break
        if child + 1 < size and keys[child + 1] < keys[child]:
            child += 1
        if keys[child] >= key:
            break
        heap[i] = heap[child]
        keys[i] = keys[child]
        pos[heap[i]] = i
        i = child
    heap[i] = node
    keys[i] = key
    pos[node] = i


@njit(cache=True)
def astar_heap(
    weights: npt.NDArray[np.float64], sources: npt.NDArray[np.int64], target: int
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int32], int, int]:
    """Padded potential and parents, last settled padded cell, settled count (A*, binary heap)."""
    cols = weights.shape[1]
    stride = cols + 2
    w, state, wmin, _ = _prepare(weights)
    potential = np.full(w.size, np.inf)
    parent = np.full(w.size, -1, dtype=np.int32)
    if not np.isfinite(wmin):
        return potential, parent, -1, 0
    pos = np.full(w.size, -1, dtype=np.int32)
    heap = np.empty(w.size, dtype=np.int32)
    keys = np.empty(w.size, dtype=np.float64)
    offsets, columns = _offsets(stride)
    ptarget = (target // cols + 1) * stride + target % cols + 1 if target >= 0 else -1
    tr = ptarget // stride
    tc = ptarget % stride
    use_h = ptarget >= 0
    size = 0
    for s in sources:
        ps = (s // cols + 1) * stride + s % cols + 1
        if state[ps] == 0 and potential[ps] > 0.0:
            potential[ps] = 0.0
            h = 0.0
            if use_h:
                dr = abs(ps // stride - tr)
                dc = abs(ps % stride - tc)
                h = wmin * (max(dr, dc) + (SQRT2 - 1.0) * min(dr, dc))
            heap[size] = ps
            keys[size] = h
            size += 1
            _sift_up(heap, keys, pos, size - 1)
    last = -1
    settled = 0
    while size > 0:
        cur = heap[0]
        pos[cur] = -1
        size -= 1
        if size > 0:
            heap[0] = heap[size]
            keys[0] = keys[size]
            pos[heap[0]] = 0
            _sift_down(heap, keys, pos, 0, size)
        state[cur] |= CLOSED
        settled += 1
        last = cur
        if cur == ptarget:
            break
        g = potential[cur]
        wc = w[cur]
        for k in range(8):
            nxt = cur + offsets[k]
            if state[nxt] != 0:
                continue
            if k < 4:
                cand = g + 0.5 * (wc + w[nxt])
            else:
                dc = columns[k]
                if (state[cur + dc] | state[nxt - dc]) & BLOCKED:
                    continue
                cand = g + (0.5 * SQRT2) * (wc + w[nxt])
            if cand < potential[nxt]:
                potential[nxt] = cand
                parent[nxt] = cur
                h = 0.0
                if use_h:
                    ar = abs(nxt // stride - tr)
                    ac = abs(nxt % stride - tc)
                    h = wmin * (max(ar, ac) + (SQRT2 - 1.0) * min(ar, ac))
                if pos[nxt] < 0:
                    heap[size] = nxt
                    keys[size] = cand + h
                    size += 1
                    _sift_up(heap, keys, pos, size - 1)
                else:
                    i = pos[nxt]
                    keys[i] = cand + h
                    _sift_up(heap, keys, pos, i)
    return potential, parent, last, settled


@dataclass
class Propagation:
    """A finished propagation, in unpadded (row, col) terms."""

    potential: npt.NDArray[np.float64]
    parent_padded: npt.NDArray[np.int32]
    last: tuple[int, int]
    settled: int

    def reached(self, cell: tuple[int, int]) -> bool:
        return bool(np.isfinite(self.potential[cell]))

    def cells_to_source(self, cell: tuple[int, int]) -> npt.NDArray[np.int64]:
        """(row, col) cells from ``cell`` back to the source, following the parents."""
        stride = self.potential.shape[1] + 2
        cur = (cell[0] + 1) * stride + cell[1] + 1
        chain: list[int] = []
        while cur >= 0:
            chain.append(cur)
            cur = int(self.parent_padded[cur])
        flat = np.asarray(chain, dtype=np.int64)
        return np.stack([flat // stride - 1, flat % stride - 1], axis=1)


def shortest_paths(
    weights: npt.NDArray[np.float64],
    sources: list[tuple[int, int]],
    target: tuple[int, int] | None,
    astar: bool,
) -> Propagation:
    """Propagate from ``sources`` (Dijkstra, or A* towards ``target``); stops once ``target`` settles."""
    rows, cols = weights.shape
    flat_sources = np.asarray([r * cols + c for r, c in sources], dtype=np.int64)
    flat_target = -1 if target is None else target[0] * cols + target[1]
    contiguous = np.ascontiguousarray(weights, dtype=np.float64)
    if astar and target is not None:
        potential, parent, last, settled = astar_heap(contiguous, flat_sources, flat_target)
    else:
        cap = 4 * (rows + cols) + 64
        while True:
            potential, parent, last, settled = dijkstra_buckets(contiguous, flat_sources, flat_target, cap)
            if settled >= 0:
                break
            cap *= 4
    stride = cols + 2
    grid = potential.reshape(rows + 2, stride)[1:-1, 1:-1]
    last_cell = (last // stride - 1, last % stride - 1) if last >= 0 else (-1, -1)
    return Propagation(grid, parent, last_cell, settled)

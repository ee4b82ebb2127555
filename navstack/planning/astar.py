"""A* global planner: the same optimal 8-connected search as Dijkstra's, guided to the goal.

Same costs and answers as :class:`navstack.planning.dijkstra.DijkstraPlanner` (step length x
``1 + m * cost / 252`` of the entered cell), searched best-first on ``g + octile(cell, goal)``.
Every step costs at least its length (weights are >= 1), so the octile distance is an
admissible, consistent heuristic and the first goal cell taken from the queue is optimal.

Why numba: a Python heapq A* costs ~1 us per edge, and scipy's csgraph has no heuristic or
early exit, so only compiled code can expand just the cells that A* needs (between the far
corners of a 1235 x 1200 map, 176,000 of 1.3 million). The kernel reads the uint8 costs
through a 258-entry weight table (no per-plan float weight grid), on a grid padded by one
blocked cell so neighbours need no bounds checks, with a 4-ary heap of (f, cell) and lazy
deletion. It compiles on first use (cached on disk by numba). Without numba the planner falls
back to Dijkstra's search, with a warning.
"""

from __future__ import annotations

import math
import time
import warnings

import numpy as np

from navstack.planning.dijkstra import (
    BORDER_CODE,
    ESCAPE_CODE,
    DijkstraPlanner,
    GridPlanner,
    PlannerParams,
    _Found,
    _Query,
)

_SQRT2 = math.sqrt(2.0)


def _astar_kernel(codes, lut, pcols, start, targets):  # pragma: no cover - compiled
    """A* on a padded flat code grid from ``start`` to the first of ``targets`` taken off the
    queue (of equal-cost ones, the lowest index); returns (found cell or -1, g, pred, state,
    settled count), state 2 = settled."""
    n = codes.shape[0]
    g = np.empty(n)
    pred = np.empty(n, dtype=np.int32)
    state = np.zeros(n, dtype=np.uint8)  # 0 unseen, 1 queued, 2 settled
    nt = targets.shape[0]
    trow = np.empty(nt, dtype=np.int64)
    tcol = np.empty(nt, dtype=np.int64)
    for t in range(nt):
        trow[t] = targets[t] // pcols
        tcol[t] = targets[t] - trow[t] * pcols
    # 4-ary min-heap of (f, cell) pairs interleaved in one float64 array: a node's four
    # children share a cache line. Stale entries are skipped when popped (lazy deletion).
    cap = 4096
    heap = np.empty(2 * cap)
    r2 = _SQRT2 - 1.0
    g[start] = 0.0
    pred[start] = -1
    state[start] = 1
    heap[0] = 0.0
    heap[1] = start
    size = 1
    settled = 0
    found = -1
    off = np.array([-pcols - 1, -pcols, -pcols + 1, -1, 1, pcols - 1, pcols, pcols + 1])
    drow = np.array([-1, -1, -1, 0, 0, 1, 1, 1])
    step = np.array([_SQRT2, 1.0, _SQRT2, 1.0, 1.0, _SQRT2, 1.0, _SQRT2])
    bound = np.inf  # once a target is settled at cost G: keep going while f <= G
    while size > 0:
        if heap[0] > bound:
            break
        u = int(heap[1])
        size -= 1
        if size > 0:  # sift the last entry down from the root
            k = heap[2 * size]
            kn = heap[2 * size + 1]
            i = 0
            while True:
                c = 4 * i + 1
                if c >= size:
                    break
                best = c
                bk = heap[2 * c]
                e = min(c + 4, size)
                for j in range(c + 1, e):
                    if heap[2 * j] < bk:
                        bk = heap[2 * j]
                        best = j
                if bk < k:
                    heap[2 * i] = bk
                    heap[2 * i + 1] = heap[2 * best + 1]
                    i = best
                else:
                    break
            heap[2 * i] = k
            heap[2 * i + 1] = kn
        if state[u] == 2:
            continue
        state[u] = 2
        settled += 1
        for t in range(nt):
            if u == targets[t]:
                # Equal-cost targets: the first in row-major order, as Dijkstra's choice.
                if found < 0:
                    found = u
                    bound = g[u] * (1.0 + 1e-12)
                elif g[u] == g[found] and u < found:
                    found = u
        gu = g[u]
        ur = u // pcols
        for d in range(8):
            v = u + off[d]
            sv = state[v]
            if sv == 2:
                continue
            wv = lut[codes[v]]
            if wv == np.inf:
                continue
            nd = gu + step[d] * wv
            if nd == np.inf:  # overflowed: as unreachable as scipy makes it
                continue
            if sv == 0 or nd < g[v]:
                g[v] = nd
                pred[v] = u
                state[v] = 1
                vr = ur + drow[d]
                vc = v - vr * pcols
                h = np.inf
                for t in range(nt):
                    a = abs(vr - trow[t])
                    b = abs(vc - tcol[t])
                    ht = (a + r2 * b) if a > b else (b + r2 * a)
                    h = min(h, ht)
                key = nd + h
                if size == cap:
                    cap *= 2
                    grown = np.empty(2 * cap)
                    grown[: 2 * size] = heap[: 2 * size]
                    heap = grown
                i = size
                size += 1
                while i > 0:  # sift up
                    p = (i - 1) >> 2
                    if heap[2 * p] > key:
                        heap[2 * i] = heap[2 * p]
                        heap[2 * i + 1] = heap[2 * p + 1]
                        i = p
                    else:
                        break
                heap[2 * i] = key
                heap[2 * i + 1] = v
    return found, g, pred, state, settled


def _chain_kernel(pred, end):  # pragma: no cover - compiled
    """Cells from the start (pred -1) to ``end``, in order."""
    m = 0
    u = end
    while u != -1:
        m += 1
        u = pred[u]
    out = np.empty(m, dtype=np.int64)
    u = end
    for i in range(m - 1, -1, -1):
        out[i] = u
        u = pred[u]
    return out


_KERNELS: tuple | None = None


def kernels() -> tuple | None:
    """The compiled (search, chain) kernels, or None without numba (imported on first use)."""
    global _KERNELS
    if _KERNELS is None:
        try:
            import numba
        except ImportError:  # pragma: no cover - numba is a dependency
            _KERNELS = ()
        else:
            jit = numba.njit(cache=True, nogil=True)
            _KERNELS = (jit(_astar_kernel), jit(_chain_kernel))
    return _KERNELS or None


def warm_up() -> float:
    """Compile (or load from numba's disk cache) the kernels with one tiny search, so a
    process's first plan does not pay for it; returns the seconds it took."""
    t0 = time.perf_counter()
    compiled = kernels()
    if compiled is not None:
        search, chain = compiled
        codes = np.full(9, BORDER_CODE, dtype=np.uint16)
        codes[4] = 0
        lut = AStarPlanner().weight_table()
        _, _, pred, _, _ = search(codes, lut, 3, 4, np.array([4], dtype=np.int64))
        chain(pred, 4)
    return time.perf_counter() - t0


class AStarPlanner(GridPlanner):
    """:class:`GridPlanner` searching with A* (octile heuristic, early exit); Dijkstra's
    answers in a fraction of the cells."""

    def _search(self, query: _Query) -> _Found | str:
        compiled = kernels()
        rows, cols = query.info.shape
        pcols = cols + 2
        if compiled is None or (rows + 2) * pcols >= 2**31:  # int32 cells in the kernel
            if compiled is None:
                warnings.warn(
                    "numba is not installed: planning with Dijkstra's search", stacklevel=3
                )
            return DijkstraPlanner(params=self.params)._search(query)
        search, chain = compiled
        codes = np.full((rows + 2, pcols), BORDER_CODE, dtype=np.uint16)
        codes[1:-1, 1:-1] = query.costs
        codes[query.escape[:, 0] + 1, query.escape[:, 1] + 1] = ESCAPE_CODE
        lut = self.weight_table()
        cand = self.goal_candidates(
            query, lambda c: np.isfinite(lut[codes[c[:, 0] + 1, c[:, 1] + 1]])
        )
        if len(cand) == 0:
            return "goal_occupied"
        ring = np.hypot(*(cand - query.g_rc).T)
        flat = (cand[:, 0] + 1) * pcols + cand[:, 1] + 1
        start = int((query.s_rc[0] + 1) * pcols + query.s_rc[1] + 1)
        # Search for the nearest candidates (one cell, or a ring at equal distance); if none
        # is reachable the search has settled everything reachable, so pick from the rest.
        found, g, pred, state, expanded = search(
            codes.ravel(), lut, pcols, start, flat[ring == ring[0]]
        )
        if found < 0:
            settled = state[flat] == 2
            if not settled.any():
                return "no_path"
            first = ring[settled][0]
            pick = settled & (ring == first)
            found = int(flat[pick][np.argmin(g[flat[pick]])])
        cells_p = chain(pred, found)
        r, c = np.divmod(cells_p, pcols)
        return _Found(
            cells=np.stack([r - 1, c - 1], axis=-1),
            cumulative=g[cells_p],
            expanded=expanded,
        )


def make_planner(params: PlannerParams | None = None) -> GridPlanner:
    """The planner ``params.algorithm`` names ('astar' by default, or 'dijkstra')."""
    params = params if params is not None else PlannerParams()
    if params.algorithm == "dijkstra":
        return DijkstraPlanner(params=params)
    return AStarPlanner(params=params)

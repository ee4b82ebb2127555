"""Path helpers shared by the planners and the navigator: densify, resample, smooth, check.

Paths are (K, 2) arrays of world (x, y) points in metres, from start to goal.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from navstack.costmap import as_costs, blocked_mask
from navstack.grid import GridInfo, sample_grid


def densify(path: np.ndarray, step: float) -> np.ndarray:
    """(K, 2) polyline -> (M, 2) points spaced at most ``step`` apart, vertices included."""
    path = np.asarray(path, dtype=np.float64).reshape(-1, 2)
    if len(path) < 2:
        return path.copy()
    seg = np.diff(path, axis=0)
    n = np.maximum(np.ceil(np.hypot(seg[:, 0], seg[:, 1]) / step).astype(np.int64), 1)
    seg_id = np.repeat(np.arange(len(seg)), n)
    first = np.concatenate([[0], np.cumsum(n)[:-1]])
    frac = (np.arange(n.sum()) - np.repeat(first, n)) / np.repeat(n, n)
    pts = path[seg_id] + seg[seg_id] * frac[:, None]
    return np.concatenate([pts, path[-1:]], axis=0)


def path_length(path: np.ndarray) -> float:
    """Length in metres of a (K, 2) polyline (0 for fewer than two points)."""
    path = np.asarray(path, dtype=np.float64).reshape(-1, 2)
    return float(np.hypot(*np.diff(path, axis=0).T).sum()) if len(path) > 1 else 0.0


def _sample_weights(points: np.ndarray, weights: np.ndarray, info: GridInfo) -> np.ndarray:
    """(M, 2) world points -> (M,) cell weights; off-grid points read inf."""
    return sample_grid(weights, info, points, np.inf)


def _segment_costs(
    a: np.ndarray, bs: np.ndarray, weights: np.ndarray, info: GridInfo, step: float
) -> np.ndarray:
    """(B,) travel cost in cells (length x mean cell weight) of segments a -> bs[j], sampled
    every ``step`` metres; inf where a sample meets an obstacle or leaves the grid."""
    d = bs - a
    length = np.hypot(d[:, 0], d[:, 1])
    n = np.maximum(np.ceil(length / step).astype(np.int64), 1) + 1
    seg = np.repeat(np.arange(len(bs)), n)
    first = np.concatenate([[0], np.cumsum(n)[:-1]])
    t = (np.arange(n.sum()) - np.repeat(first, n)) / np.repeat(n - 1, n)
    ws = _sample_weights(a + d[seg] * t[:, None], weights, info)
    return length / info.resolution * np.add.reduceat(ws, first) / n


def _resample(path: np.ndarray, spacing: float) -> np.ndarray:
    """(K, 2) polyline -> (M, 2) points evenly spaced by arc length, endpoints kept."""
    seg = np.hypot(*np.diff(path, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] <= 0:
        return path[[0, -1]].copy()
    n = max(math.ceil(s[-1] / spacing), 1)
    t = np.linspace(0.0, s[-1], n + 1)
    return np.stack([np.interp(t, s, path[:, 0]), np.interp(t, s, path[:, 1])], axis=-1)


def smooth_path(
    path: np.ndarray,
    weights: np.ndarray,
    info: GridInfo,
    *,
    cumulative_cost: np.ndarray | None = None,
    spacing: float | None = None,
    w_data: float = 0.2,
    w_smooth: float = 0.3,
    max_iterations: int = 500,
    tolerance: float = 1e-6,
) -> np.ndarray:
    """(K, 2) world path -> (M, 2) smoothed path that never enters an inf-weight cell.

    1. Line-of-sight shortcuts: from each anchor the path jumps to the farthest later vertex
       whose straight segment (sampled every half cell) crosses no obstacle and whose travel
       cost (length times mean cell weight) is no more than the path's own between the two, so
       shortcuts never pull the path closer to obstacles than the optimal search wanted.
    2. Resampling at ``spacing`` and a gradient pass (Nav2 SimpleSmoother): each interior point
       moves by ``w_data * (orig - p) + w_smooth * (prev + next - 2p)``; a point whose move
       lands in an obstacle keeps its old place. If the result is blocked anywhere when sampled
       densely, the shortcut path is returned instead.
    """
    path = np.asarray(path, dtype=np.float64)
    res = info.resolution
    spacing = res if spacing is None else spacing
    if len(path) < 3:
        return _resample(path, spacing) if len(path) == 2 else path.copy()
    step = 0.5 * res
    if cumulative_cost is None:
        seg_len = np.hypot(*np.diff(path, axis=0).T) / res
        seg_w = _sample_weights(path[1:], weights, info)
        seg_w[~np.isfinite(seg_w)] = 1.0
        cumulative_cost = np.concatenate([[0.0], np.cumsum(seg_len * seg_w)])

    keep = [0]
    i, k = 0, len(path) - 1
    batch = 32
    while i < k:
        j = i + 1
        lo = i + 2
        while lo <= k:
            cand = np.arange(lo, min(lo + batch, k + 1))
            costs = _segment_costs(path[i], path[cand], weights, info, step)
            ok = costs <= cumulative_cost[cand] - cumulative_cost[i] + 1e-9
            if ok.all():
                j = int(cand[-1])
                lo = j + 1
                continue
            first_bad = int(np.argmin(ok))
            if first_bad > 0:
                j = int(cand[first_bad - 1])
            break
        keep.append(j)
        i = j
    short = path[keep]
    dense = _resample(short, spacing)
    if len(dense) < 3 or max_iterations == 0:
        return dense

    orig = dense.copy()
    cur = dense.copy()
    for _ in range(max_iterations):
        new = cur.copy()
        new[1:-1] += w_data * (orig[1:-1] - cur[1:-1]) + w_smooth * (
            cur[:-2] + cur[2:] - 2.0 * cur[1:-1]
        )
        bad = ~np.isfinite(_sample_weights(new, weights, info))
        bad[[0, -1]] = False
        new[bad] = cur[bad]
        change = float(np.abs(new - cur).sum())
        cur = new
        if change < tolerance:
            break
    if not np.all(np.isfinite(_sample_weights(densify(cur, step), weights, info))):
        return dense
    return cur


def path_blocked(
    costmap: Any,
    path: np.ndarray,
    *,
    allow_unknown: bool = True,
    skip_distance: float = 0.0,
) -> bool:
    """True when the (K, 2) world path, sampled every half cell, touches an inscribed, lethal
    (or, without ``allow_unknown``, unknown) cell or leaves the grid.

    The first ``skip_distance`` metres are ignored, so a robot standing in inscribed space
    (just after a bump) does not make its own path look blocked; a navigator replans on True.
    """
    costs, info = as_costs(costmap)
    path = np.asarray(path, dtype=np.float64).reshape(-1, 2)
    if len(path) == 0:
        return False
    pts = densify(path, 0.5 * info.resolution)
    if skip_distance > 0 and len(pts) > 1:
        s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
        pts = pts[s >= skip_distance]
        if len(pts) == 0:
            return False
    rc = info.world_to_cell(pts)
    inside = info.in_bounds(rc)
    if not inside.all():
        return True
    return bool(blocked_mask(costs[rc[:, 0], rc[:, 1]], allow_unknown=allow_unknown).any())

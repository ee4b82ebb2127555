"""Global planner: optimal 8-connected grid search over costmap_2d costs, Smac 2D style.

The search minimises, over 8-connected cell paths, the Smac 2D travel cost: each step costs its
length times ``1 + cost_travel_multiplier * cost / 252`` of the cell it enters. LETHAL (254) and
INSCRIBED (253) cells are obstacles; NO_INFORMATION (255) cells are traversable at their raw
cost (255 / 252, as Smac 2D does) when ``allow_unknown`` is set, obstacles otherwise.

Why Dijkstra rather than a Python A*: a heapq loop in Python expands ~1 us per edge, far too slow
for a 384 x 384 map at 1 Hz, so the grid becomes a sparse graph whose topology is cached per
grid shape and whose weights are one numpy gather per plan; ``scipy.sparse.csgraph.dijkstra``
then settles it in C. The A* form of the same search (octile potential, Dijkstra on reduced
costs with a growing limit) was measured too and is slower here: computing the potential costs
as much as the search saves (see ``benchmarks/bench_astar.py``). The result is the optimal
8-connected path either way; the octile heuristic is kept as :func:`octile_distance`, used for
goal selection and available to callers.

The raw cell path is then smoothed (:func:`smooth_path`): line-of-sight shortcuts that never
cross an obstacle cell and never raise the travel cost, then a Nav2 SimpleSmoother-style
gradient pass that reverts any point that would enter an obstacle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph

from navstack.costmap import INSCRIBED_INFLATED_OBSTACLE, LETHAL_OBSTACLE, NO_INFORMATION
from navstack.errors import ConfigError
from navstack.grid import GridInfo

#: Highest cost that is not an obstacle; costs are normalised by it (costmap_2d).
MAX_NON_OBSTACLE = 252

_OFFSETS = np.array(
    [(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)], dtype=np.int64
)
_STEP_LENGTHS = np.hypot(_OFFSETS[:, 0], _OFFSETS[:, 1])


@dataclass(frozen=True)
class AStarParams:
    """Global planner parameters (Nav2 Smac 2D names where one exists)."""

    #: Goal tolerance (m): an occupied or unreachable goal is replaced by the nearest reachable
    #: cell within this radius.
    tolerance: float = 0.25
    #: Step cost = step length * (1 + cost_travel_multiplier * cost / 252).
    cost_travel_multiplier: float = 2.0
    #: NO_INFORMATION cells are traversable (at ``unknown_cost``) instead of obstacles.
    allow_unknown: bool = True
    #: Cost used for NO_INFORMATION cells in the travel cost (Smac 2D uses the raw 255).
    unknown_cost: float = 255.0
    #: Inscribed cells within this radius (m) of the start may be crossed, so a robot that
    #: ended up close to an obstacle (after a bump, say) can still leave. Lethal never.
    start_escape_radius: float = 0.3
    #: Give the returned goal yaw as the approach direction of the last path segment.
    use_final_approach_orientation: bool = False
    #: Smooth the raw cell path (shortcuts, resampling, gradient pass).
    smooth_path: bool = True
    #: Spacing (m) of the returned smoothed path; None = the costmap resolution.
    path_resolution: float | None = None
    #: SimpleSmoother weights: pull to the shortcut path and towards the neighbours' midpoint.
    smooth_w_data: float = 0.2
    smooth_w_smooth: float = 0.3
    smooth_max_iterations: int = 500
    smooth_tolerance: float = 1e-6
    #: Rate (Hz) at which a navigator replans (it also replans when the path becomes blocked).
    replan_rate_hz: float = 1.0

    def __post_init__(self) -> None:
        checks = [
            ("tolerance", self.tolerance >= 0, ">= 0"),
            ("cost_travel_multiplier", self.cost_travel_multiplier >= 0, ">= 0"),
            ("unknown_cost", 0 <= self.unknown_cost <= 255, "in [0, 255]"),
            ("start_escape_radius", self.start_escape_radius >= 0, ">= 0"),
            (
                "path_resolution",
                self.path_resolution is None or self.path_resolution > 0,
                "> 0 or null",
            ),
            ("smooth_w_data", 0 <= self.smooth_w_data <= 1, "in [0, 1]"),
            ("smooth_w_smooth", 0 <= self.smooth_w_smooth <= 0.5, "in [0, 0.5]"),
            ("smooth_max_iterations", self.smooth_max_iterations >= 0, ">= 0"),
            ("smooth_tolerance", self.smooth_tolerance > 0, "> 0"),
            ("replan_rate_hz", self.replan_rate_hz > 0, "> 0"),
        ]
        for key, ok, expected in checks:
            if not ok:
                raise ConfigError(f"planner.{key} must be {expected}, got {getattr(self, key)!r}")


@dataclass
class PlanResult:
    """Outcome of one plan: ``path`` is (K, 2) world xy from start to goal, empty on failure.

    ``reason`` is 'ok' or one of 'out_of_bounds', 'start_occupied', 'goal_occupied', 'no_path'.
    ``cost`` is the optimal travel cost of the raw cell path (metres weighted by cost), and
    ``expanded`` the number of cells a best-first search settles before reaching the goal.
    """

    ok: bool
    path: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    reason: str = "ok"
    cost: float = math.inf
    expanded: int = 0
    #: The goal actually planned to (differs from the request when tolerance was used).
    goal_xy: np.ndarray | None = None
    #: Approach yaw if use_final_approach_orientation, else the requested goal yaw (or None).
    goal_yaw: float | None = None
    #: The optimal raw 8-connected cell path, (M, 2) world xy of cell centres.
    raw_path: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))


def as_costs(costmap: Any) -> tuple[np.ndarray, GridInfo]:
    """(costs uint8 [row, col], info) from a costmap object (``.costs``, ``.info``) or a tuple."""
    if isinstance(costmap, tuple):
        if len(costmap) != 2:
            raise TypeError("costmap tuple must be (costs, info)")
        costs, info = costmap
        if isinstance(costs, GridInfo):
            costs, info = info, costs
    else:
        costs, info = costmap.costs, costmap.info
    costs = np.asarray(costs)
    if costs.shape != info.shape:
        raise ValueError(f"costs shape {costs.shape} != grid shape {info.shape}")
    if costs.dtype != np.uint8:
        costs = costs.astype(np.uint8)
    return costs, info


def blocked_mask(costs: np.ndarray, *, allow_unknown: bool = True) -> np.ndarray:
    """(rows, cols) bool: cells the robot centre may not occupy (inscribed, lethal, unknown?)."""
    blocked = (costs == INSCRIBED_INFLATED_OBSTACLE) | (costs == LETHAL_OBSTACLE)
    if not allow_unknown:
        blocked |= costs == NO_INFORMATION
    return blocked


def octile_distance(a_rc: np.ndarray, b_rc: np.ndarray) -> np.ndarray:
    """(..., 2) [row, col] pairs -> octile distance in cells (admissible for 8-connected)."""
    d = np.abs(np.asarray(a_rc, dtype=np.float64) - np.asarray(b_rc, dtype=np.float64))
    return np.maximum(d[..., 0], d[..., 1]) + (math.sqrt(2.0) - 1.0) * np.minimum(
        d[..., 0], d[..., 1]
    )


@dataclass(frozen=True)
class _Topology:
    """8-connected neighbour structure of a grid in CSR form, rows sorted by source cell."""

    indptr: np.ndarray
    indices: np.ndarray
    lengths: np.ndarray


_TOPOLOGY_CACHE: dict[tuple[int, int], _Topology] = {}


def _topology(rows: int, cols: int) -> _Topology:
    """Cached CSR neighbour lists (in-bounds only) with step lengths in cells."""
    key = (rows, cols)
    topo = _TOPOLOGY_CACHE.get(key)
    if topo is not None:
        return topo
    n = rows * cols
    rr, cc = np.divmod(np.arange(n, dtype=np.int64), cols)
    nr = rr[:, None] + _OFFSETS[:, 0]
    nc = cc[:, None] + _OFFSETS[:, 1]
    valid = (nr >= 0) & (nr < rows) & (nc >= 0) & (nc < cols)
    counts = valid.sum(axis=1)
    indptr = np.zeros(n + 1, dtype=np.int32)
    np.cumsum(counts, out=indptr[1:])
    indices = (nr * cols + nc)[valid].astype(np.int32)
    lengths = np.broadcast_to(_STEP_LENGTHS, (n, 8))[valid].astype(np.float64)
    topo = _Topology(indptr=indptr, indices=indices, lengths=lengths)
    if len(_TOPOLOGY_CACHE) >= 4:
        _TOPOLOGY_CACHE.pop(next(iter(_TOPOLOGY_CACHE)))
    _TOPOLOGY_CACHE[key] = topo
    return topo


def _disc_cells(centre_rc: np.ndarray, radius_cells: float, shape: tuple[int, int]) -> np.ndarray:
    """(M, 2) in-bounds [row, col] cells whose centres lie within radius of a cell centre."""
    r = math.floor(radius_cells)
    dr, dc = np.mgrid[-r : r + 1, -r : r + 1]
    keep = dr**2 + dc**2 <= radius_cells**2 + 1e-9
    cells = np.stack([dr[keep], dc[keep]], axis=-1) + np.asarray(centre_rc)
    ok = (
        (cells[:, 0] >= 0)
        & (cells[:, 0] < shape[0])
        & (cells[:, 1] >= 0)
        & (cells[:, 1] < shape[1])
    )
    return cells[ok]


class AStarPlanner:
    """Optimal 8-connected cost-aware grid planner with goal tolerance and path smoothing."""

    def __init__(self, *, params: AStarParams | None = None) -> None:
        self.params = params if params is not None else AStarParams()

    def cell_weights(self, costs: np.ndarray) -> np.ndarray:
        """(rows, cols) float64 per-cell travel weight ``1 + m * cost / 252``; inf = obstacle."""
        p = self.params
        c = costs.astype(np.float64)
        c[costs == NO_INFORMATION] = p.unknown_cost
        w = 1.0 + p.cost_travel_multiplier * c / MAX_NON_OBSTACLE
        w[blocked_mask(costs, allow_unknown=p.allow_unknown)] = np.inf
        return w

    def plan(
        self,
        costmap: Any,
        start_xy: Any,
        goal_xy: Any,
        *,
        goal_yaw: float | None = None,
    ) -> PlanResult:
        """Plan from world ``start_xy`` to ``goal_xy`` on a costmap (``.costs``/``.info`` or
        ``(costs, info)``); failures come back as ``PlanResult(ok=False, reason=...)``."""
        p = self.params
        costs, info = as_costs(costmap)
        rows, cols = info.shape
        start = np.asarray(start_xy, dtype=np.float64).reshape(2)
        goal = np.asarray(goal_xy, dtype=np.float64).reshape(2)
        s_rc, g_rc = info.world_to_cell(np.stack([start, goal]))
        if not (info.in_bounds(s_rc) and info.in_bounds(g_rc)):
            return PlanResult(ok=False, reason="out_of_bounds")
        if costs[s_rc[0], s_rc[1]] == LETHAL_OBSTACLE or (
            not p.allow_unknown and costs[s_rc[0], s_rc[1]] == NO_INFORMATION
        ):
            return PlanResult(ok=False, reason="start_occupied")

        w = self.cell_weights(costs)
        # Let the robot leave inscribed space it already sits in (never lethal cells).
        if p.start_escape_radius > 0:
            esc = _disc_cells(s_rc, p.start_escape_radius / info.resolution, info.shape)
            esc = esc[costs[esc[:, 0], esc[:, 1]] == INSCRIBED_INFLATED_OBSTACLE]
            w[esc[:, 0], esc[:, 1]] = 1.0 + p.cost_travel_multiplier * 253.0 / 252.0
        if not np.isfinite(w[s_rc[0], s_rc[1]]):
            w[s_rc[0], s_rc[1]] = 1.0 + p.cost_travel_multiplier * 253.0 / 252.0

        # Goal candidates: free cells within tolerance, nearest first.
        cand = _disc_cells(g_rc, max(p.tolerance / info.resolution, 0.0), info.shape)
        cand = cand[np.isfinite(w[cand[:, 0], cand[:, 1]])]
        if len(cand) == 0:
            return PlanResult(ok=False, reason="goal_occupied")

        topo = _topology(rows, cols)
        wflat = w.ravel()
        data = topo.lengths * wflat[topo.indices]
        graph = sparse.csr_matrix((data, topo.indices, topo.indptr), shape=(rows * cols,) * 2)
        s_idx = int(s_rc[0] * cols + s_rc[1])
        dist, pred = csgraph.dijkstra(graph, directed=True, indices=s_idx, return_predecessors=True)

        cand_idx = cand[:, 0] * cols + cand[:, 1]
        reach = np.isfinite(dist[cand_idx])
        if not reach.any():
            return PlanResult(ok=False, reason="no_path")
        cand, cand_idx = cand[reach], cand_idx[reach]
        order = np.lexsort((dist[cand_idx], np.hypot(*(cand - g_rc).T)))
        best_rc, best_idx = cand[order[0]], int(cand_idx[order[0]])

        chain = [best_idx]
        while chain[-1] != s_idx:
            chain.append(int(pred[chain[-1]]))
        chain.reverse()
        chain_arr = np.asarray(chain, dtype=np.int64)
        cells = np.stack(np.divmod(chain_arr, cols), axis=-1)
        raw = info.cell_to_world(cells)
        exact_goal = bool(np.all(best_rc == g_rc))
        used_goal = goal.copy() if exact_goal else raw[-1].copy()
        path = raw.copy()
        path[0] = start
        path[-1] = used_goal
        if len(path) == 1:
            path = np.stack([start, used_goal])
        if p.smooth_path:
            path = smooth_path(
                path,
                w,
                info,
                cumulative_cost=np.concatenate([[0.0], dist[chain_arr[1:]]])
                if len(chain_arr) == len(path)
                else None,
                spacing=p.path_resolution or info.resolution,
                w_data=p.smooth_w_data,
                w_smooth=p.smooth_w_smooth,
                max_iterations=p.smooth_max_iterations,
                tolerance=p.smooth_tolerance,
            )
        yaw = goal_yaw
        if p.use_final_approach_orientation and len(path) >= 2:
            d = path[-1] - path[-2]
            yaw = float(math.atan2(d[1], d[0]))
        best_dist = float(dist[best_idx])
        return PlanResult(
            ok=True,
            path=path,
            reason="ok",
            cost=best_dist * info.resolution,
            expanded=int(np.count_nonzero(dist <= best_dist)),
            goal_xy=used_goal,
            goal_yaw=yaw,
            raw_path=raw,
        )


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


def _sample_weights(points: np.ndarray, weights: np.ndarray, info: GridInfo) -> np.ndarray:
    """(M, 2) world points -> (M,) cell weights; off-grid points read inf."""
    rc = info.world_to_cell(points)
    inside = info.in_bounds(rc)
    out = np.full(len(points), np.inf)
    out[inside] = weights[rc[inside, 0], rc[inside, 1]]
    return out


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

"""Global planner: optimal 8-connected grid search over costmap_2d costs.

The search minimises, over 8-connected cell paths, the Smac 2D travel cost: each step costs its
length times ``1 + cost_travel_multiplier * cost / 252`` of the cell it enters. LETHAL (254) and
INSCRIBED (253) cells are obstacles; NO_INFORMATION (255) cells are traversable at their raw
cost (255 / 252, as Smac 2D does) when ``allow_unknown`` is set, obstacles otherwise.

:class:`GridPlanner` holds what every search shares (request checks, the escape from inscribed
space, goal tolerance, smoothing); the stack plans with ``AStarPlanner``
(:mod:`navstack.planning.astar`, compiled A*), and :class:`DijkstraPlanner` here is the same
search by ``scipy.sparse.csgraph.dijkstra`` over the whole grid: the grid becomes a sparse
graph whose topology is cached per grid shape and whose weights are one numpy gather per
plan. Both return an optimal path (ties between equal-cost paths may fall differently);
``PlannerParams.algorithm`` picks one (``navstack.planning.astar.make_planner``).

The raw cell path is then smoothed (:func:`navstack.planning.paths.smooth_path`):
line-of-sight shortcuts that never cross an obstacle cell and never raise the travel cost,
then a Nav2 SimpleSmoother-style gradient pass that reverts any point that would enter an
obstacle.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import ndimage, sparse
from scipy.sparse import csgraph

from navstack.costmap import (
    INSCRIBED_INFLATED_OBSTACLE,
    LETHAL_OBSTACLE,
    MAX_NON_OBSTACLE,
    NO_INFORMATION,
    as_costs,
)
from navstack.errors import FieldError
from navstack.geometry import disc_cells
from navstack.grid import GridInfo
from navstack.limits import check_finite_fields
from navstack.planning.paths import smooth_path

_OFFSETS = np.array(
    [(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)], dtype=np.int64
)
_STEP_LENGTHS = np.hypot(_OFFSETS[:, 0], _OFFSETS[:, 1])

#: Values of ``PlannerParams.algorithm``.
ALGORITHMS = ("astar", "dijkstra")

#: Cost codes past uint8 (in :meth:`GridPlanner.weight_table`): a blocked cell the robot may
#: cross to leave inscribed space, and a blocked border cell.
ESCAPE_CODE = 256
BORDER_CODE = 257


@dataclass(frozen=True)
class PlannerParams:
    """Global planner parameters (Nav2 Smac 2D names where one exists)."""

    #: The search: 'astar' (octile heuristic, early exit; compiled with numba) or 'dijkstra'
    #: (scipy's, over the whole grid). Both return an optimal path under the same costs.
    algorithm: str = "astar"

    #: Goal tolerance (m): an occupied or unreachable goal is replaced by the nearest reachable
    #: cell within this radius.
    tolerance: float = 0.25
    #: Step cost = step length * (1 + cost_travel_multiplier * cost / 252).
    cost_travel_multiplier: float = 2.0
    #: NO_INFORMATION cells are traversable (at ``unknown_cost``) instead of obstacles.
    allow_unknown: bool = True
    #: Cost used for NO_INFORMATION cells in the travel cost (Smac 2D uses the raw 255).
    unknown_cost: float = 255.0
    #: A robot standing in inscribed space (after a bump, say) may cross the inscribed cells
    #: joined to its own within this radius (m) to leave it; lethal cells never, and none when
    #: it stands outside inscribed space (the controller would not follow such a path).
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
        check_finite_fields(self)
        if self.algorithm not in ALGORITHMS:
            raise FieldError(
                "algorithm", f"must be one of {', '.join(ALGORITHMS)}, got {self.algorithm!r}"
            )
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
            (
                "smooth_max_iterations",
                0 <= self.smooth_max_iterations <= 100_000,
                "in [0, 100000]",
            ),
            ("smooth_tolerance", self.smooth_tolerance > 0, "> 0"),
            ("replan_rate_hz", self.replan_rate_hz > 0, "> 0"),
        ]
        for key, ok, expected in checks:
            if not ok:
                raise FieldError(key, f"must be {expected}, got {getattr(self, key)!r}")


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


def _joined(cells: np.ndarray) -> np.ndarray:
    """The cells of ``cells`` (first = the seed) 8-connected to the first one through them."""
    lo = cells.min(axis=0)
    shape = cells.max(axis=0) - lo + 1
    mask = np.zeros(shape, dtype=bool)
    mask[cells[:, 0] - lo[0], cells[:, 1] - lo[1]] = True
    labels, _ = ndimage.label(mask, structure=np.ones((3, 3)))
    seed = labels[cells[0, 0] - lo[0], cells[0, 1] - lo[1]]
    return np.argwhere(labels == seed) + lo


@dataclass(frozen=True)
class _Query:
    """One validated plan request: world start/goal, their cells, and the cells the search may
    cross though blocked (``escape``: the start's inscribed cell and those joined to it)."""

    costs: np.ndarray
    info: GridInfo
    start: np.ndarray
    goal: np.ndarray
    s_rc: np.ndarray
    g_rc: np.ndarray
    escape: np.ndarray


@dataclass(frozen=True)
class _Found:
    """A search's answer: the optimal cell chain start -> chosen goal, its cumulative cost
    (cells) at each cell, and the number of cells the search settled."""

    cells: np.ndarray
    cumulative: np.ndarray
    expanded: int
    #: The query's weights, when the search built them (smoothing needs them too).
    weights: np.ndarray | None = None


class GridPlanner:
    """Optimal 8-connected cost-aware grid planner with goal tolerance and path smoothing; the
    search itself is a subclass's (:class:`DijkstraPlanner`, ``AStarPlanner``)."""

    def __init__(self, *, params: PlannerParams | None = None) -> None:
        self.params = params if params is not None else PlannerParams()

    @property
    def escape_weight(self) -> float:
        """Travel weight of the inscribed cells a robot may cross to leave them."""
        return 1.0 + self.params.cost_travel_multiplier * 253.0 / MAX_NON_OBSTACLE

    def weight_table(self) -> np.ndarray:
        """(258,) travel weight ``1 + m * cost / 252`` per uint8 cost (inf = obstacle), then
        per code past uint8 (:data:`ESCAPE_CODE`, :data:`BORDER_CODE`)."""
        p = self.params
        c = np.arange(256, dtype=np.float64)
        c[NO_INFORMATION] = p.unknown_cost
        lut = np.empty(BORDER_CODE + 1)
        with np.errstate(over="ignore"):  # an absurd multiplier: inf weights, no path
            lut[:256] = 1.0 + p.cost_travel_multiplier * c / MAX_NON_OBSTACLE
        lut[[INSCRIBED_INFLATED_OBSTACLE, LETHAL_OBSTACLE]] = np.inf
        if not p.allow_unknown:
            lut[NO_INFORMATION] = np.inf
        lut[ESCAPE_CODE] = self.escape_weight
        lut[BORDER_CODE] = np.inf
        return lut

    def cell_weights(self, costs: np.ndarray) -> np.ndarray:
        """(rows, cols) float64 per-cell travel weight ``1 + m * cost / 252``; inf = obstacle."""
        return self.weight_table()[costs]

    def query_weights(self, query: _Query) -> np.ndarray:
        """:meth:`cell_weights` with the query's escape cells crossable."""
        w = self.cell_weights(query.costs)
        w[query.escape[:, 0], query.escape[:, 1]] = self.escape_weight
        return w

    def _query(self, costmap: Any, start_xy: Any, goal_xy: Any) -> _Query | PlanResult:
        p = self.params
        costs, info = as_costs(costmap)
        start = np.asarray(start_xy, dtype=np.float64).reshape(2)
        goal = np.asarray(goal_xy, dtype=np.float64).reshape(2)
        s_rc, g_rc = info.world_to_cell(np.stack([start, goal]))
        if not (info.in_bounds(s_rc) and info.in_bounds(g_rc)):
            return PlanResult(ok=False, reason="out_of_bounds")
        s_cost = costs[s_rc[0], s_rc[1]]
        if s_cost == LETHAL_OBSTACLE or (not p.allow_unknown and s_cost == NO_INFORMATION):
            return PlanResult(ok=False, reason="start_occupied")
        # Let the robot leave the inscribed space it stands in, as the controller does: the
        # inscribed cells joined to its own within the escape radius (never lethal ones; none
        # when it stands outside inscribed space, where the controller enters none either).
        escape_cells = np.zeros((0, 2), dtype=np.int64)
        if not np.isfinite(self.weight_table()[s_cost]):
            escape_cells = s_rc[None, :].astype(np.int64)
            if p.start_escape_radius > 0:
                esc = disc_cells(info, info.cell_to_world(s_rc), p.start_escape_radius)
                esc = esc[costs[esc[:, 0], esc[:, 1]] == INSCRIBED_INFLATED_OBSTACLE]
                escape_cells = _joined(np.concatenate([escape_cells, esc]))
        return _Query(
            costs=costs,
            info=info,
            start=start,
            goal=goal,
            s_rc=s_rc,
            g_rc=g_rc,
            escape=escape_cells,
        )

    def goal_candidates(
        self, query: _Query, traversable: Callable[[np.ndarray], np.ndarray]
    ) -> np.ndarray:
        """(K, 2) cells within the goal tolerance that ``traversable`` (cells -> bool) passes,
        nearest the goal cell first."""
        info = query.info
        cand = disc_cells(info, info.cell_to_world(query.g_rc), self.params.tolerance)
        cand = cand[traversable(cand)]
        return cand[np.argsort(np.hypot(*(cand - query.g_rc).T), kind="stable")]

    def _search(self, query: _Query) -> _Found | str:
        """The optimal chain to the nearest reachable goal candidate (ties: the cheapest), or
        the failure reason ('goal_occupied', 'no_path')."""
        raise NotImplementedError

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
        query = self._query(costmap, start_xy, goal_xy)
        if isinstance(query, PlanResult):
            return query
        found = self._search(query)
        if isinstance(found, str):
            return PlanResult(ok=False, reason=found)
        info = query.info
        raw = info.cell_to_world(found.cells)
        exact_goal = bool(np.all(found.cells[-1] == query.g_rc))
        used_goal = query.goal.copy() if exact_goal else raw[-1].copy()
        path = raw.copy()
        path[0] = query.start
        path[-1] = used_goal
        if len(path) == 1:
            path = np.stack([query.start, used_goal])
        if p.smooth_path:
            path = smooth_path(
                path,
                found.weights if found.weights is not None else self.query_weights(query),
                info,
                cumulative_cost=found.cumulative if len(found.cells) == len(path) else None,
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
        return PlanResult(
            ok=True,
            path=path,
            reason="ok",
            cost=float(found.cumulative[-1]) * info.resolution,
            expanded=found.expanded,
            goal_xy=used_goal,
            goal_yaw=yaw,
            raw_path=raw,
        )


class DijkstraPlanner(GridPlanner):
    """:class:`GridPlanner` searching with ``scipy.sparse.csgraph.dijkstra`` from the start
    over the whole grid (no heuristic, no early exit): the reference for ``AStarPlanner``."""

    def _search(self, query: _Query) -> _Found | str:
        rows, cols = query.info.shape
        w = self.query_weights(query)
        cand = self.goal_candidates(query, lambda c: np.isfinite(w[c[:, 0], c[:, 1]]))
        if len(cand) == 0:
            return "goal_occupied"
        topo = _topology(rows, cols)
        data = topo.lengths * w.ravel()[topo.indices]
        graph = sparse.csr_matrix((data, topo.indices, topo.indptr), shape=(rows * cols,) * 2)
        s_idx = int(query.s_rc[0] * cols + query.s_rc[1])
        dist, pred = csgraph.dijkstra(graph, directed=True, indices=s_idx, return_predecessors=True)
        cand_idx = cand[:, 0] * cols + cand[:, 1]
        reach = np.isfinite(dist[cand_idx])
        if not reach.any():
            return "no_path"
        cand, cand_idx = cand[reach], cand_idx[reach]
        order = np.lexsort((dist[cand_idx], np.hypot(*(cand - query.g_rc).T)))
        best_idx = int(cand_idx[order[0]])
        chain = [best_idx]
        while chain[-1] != s_idx:
            chain.append(int(pred[chain[-1]]))
        chain_arr = np.asarray(chain[::-1], dtype=np.int64)
        best_dist = float(dist[best_idx])
        return _Found(
            cells=np.stack(np.divmod(chain_arr, cols), axis=-1),
            cumulative=np.concatenate([[0.0], dist[chain_arr[1:]]]),
            expanded=int(np.count_nonzero(dist <= best_dist)),
            weights=w,
        )

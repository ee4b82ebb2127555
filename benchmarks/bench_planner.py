"""Global planner speed on real maps between far free corners, against a C++ A*.

On the 384 x 384 aws_bookstore map, prints the median wall time of the stack's planner,
``AStarPlanner.plan`` (raw and smoothed), of ``DijkstraPlanner.plan`` (raw; the same answers
by scipy's search over the whole grid) and, measured in the same run on the same grid, of
baselines: a plain
``scipy.sparse.csgraph.dijkstra`` whose graph is built from scratch with ``coo_matrix`` on
every call, the same csgraph search in A* form (octile potential, growing limit), and one run
of a pure-Python heapq A*. All find the same optimal cost, which the script checks. Target:
<= 100 ms per plan on one core.

On aws_bookstore and the 1235 x 1200 uos_rilo map, it also times the raw A* plan against
``pyastar2d`` (a C++ A*; benchmark-only, ``pip install -e '.[bench]'``), interleaved call by
call, fed navstack's per-cell multiplier ``1 + m * cost / 252`` (inf on obstacles) from the
same uint8 costs, the conversion included in its time. pyastar2d prices a diagonal step like a
straight one, so its path is not optimal under navstack's costs; both paths are priced under
navstack's model (step length x multiplier of the entered cell) and the cost ratio reported.
pyastar2d runs 4-connected and with ``allow_diagonal``; the time row compares with the faster
of the two, the cost row with the cheaper path. Targets: <= 2x pyastar2d's time (ratio >= 0.5),
and a path no costlier (ratio >= 1). Without pyastar2d those rows are skipped, with a note.

    python benchmarks/bench_planner.py [--repeats N]
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import heapq  # noqa: E402
import math  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402
from dataclasses import dataclass  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import TYPE_CHECKING  # noqa: E402

import numpy as np  # noqa: E402
from scipy import ndimage, sparse  # noqa: E402
from scipy.sparse import csgraph  # noqa: E402

from navstack.grid import GridInfo  # noqa: E402
from navstack.planning.astar import AStarPlanner  # noqa: E402
from navstack.planning.dijkstra import DijkstraPlanner, PlannerParams  # noqa: E402

if TYPE_CHECKING:
    from benchmarks.suite import Row

_MAPS_DIR = Path(__file__).resolve().parents[1].parent / "shared" / "maps"
if not _MAPS_DIR.exists():
    _MAPS_DIR = Path("/work/shared/maps")
MAP = _MAPS_DIR / "aws_bookstore" / "map.yaml"
#: Maps of the pyastar2d comparison (real ROS map_server maps, see shared/maps/PROVENANCE.md).
ASTAR_MAPS = (MAP, _MAPS_DIR / "uos_rilo" / "rilo.yaml")
INSCRIBED, INFLATION, K = 0.275, 0.55, 10.0
MULT = 2.0
TARGET_MS = 100.0
#: navstack's raw plan within this factor of pyastar2d's time (the row's ratio >= 1 / this).
TARGET_VS_PYASTAR = 2.0
PYASTAR_MISSING = "pyastar2d not installed (pip install -e '.[bench]'): its rows skipped"


def load_costmap(map_yaml: Path = MAP) -> tuple[np.ndarray, GridInfo]:
    """Map costs: occupied 254, inflated costmap_2d style, unknown 255 where not inflated."""
    from navstack.mapio import load_map

    grid = load_map(map_yaml)
    info, occ, unknown = grid.info, grid.occupied, grid.unknown
    d = ndimage.distance_transform_edt(~occ) * info.resolution
    infl = np.where(d <= INFLATION, 252.0 * np.exp(-K * (d - INSCRIBED)), 0.0)
    costs = np.where(d <= INSCRIBED, 253, np.minimum(infl, 252)).astype(np.uint8)
    costs[unknown & (costs == 0)] = 255
    costs[occ] = 254
    return costs, info


def far_corners(costs: np.ndarray) -> list[tuple[tuple[int, int], tuple[int, int]]]:
    """[row, col] pairs of free cells at opposite corners of the traversable region holding
    the most free cells,
    plus one pair whose goal lies outside it (a no-path query searches all that it reaches)."""
    traversable = (costs < 253) | (costs == 255)
    labels, _ = ndimage.label(traversable, structure=np.ones((3, 3)))
    biggest = np.bincount(labels[costs == 0])[1:].argmax() + 1
    cells = np.argwhere((labels == biggest) & (costs == 0))
    s, d = cells.sum(axis=1), cells[:, 0] - cells[:, 1]
    pick = lambda c: (int(c[0]), int(c[1]))  # noqa: E731
    pairs = [
        (pick(cells[s.argmin()]), pick(cells[s.argmax()])),
        (pick(cells[d.argmin()]), pick(cells[d.argmax()])),
    ]
    outside = np.argwhere(traversable & (labels != biggest))
    if len(outside):
        pairs.append((pairs[0][0], pick(outside[len(outside) // 2])))
    return pairs


def step_weights(costs: np.ndarray) -> np.ndarray:
    """(rows, cols) Smac 2D cell weights, inf on obstacles (allow_unknown, unknown = 255)."""
    w = 1.0 + MULT * costs.astype(np.float64) / 252.0
    w[(costs == 253) | (costs == 254)] = np.inf
    return w


def baseline_dijkstra(costs: np.ndarray, s: tuple[int, int], g: tuple[int, int]) -> float:
    """Straightforward csgraph: build the 8-connected graph with coo_matrix, then dijkstra."""
    rows, cols = costs.shape
    w = step_weights(costs)
    idx = np.arange(rows * cols).reshape(rows, cols)
    src, dst, val = [], [], []
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            if dr == dc == 0:
                continue
            a = idx[max(0, -dr) : rows - max(0, dr), max(0, -dc) : cols - max(0, dc)]
            b = idx[max(0, dr) : rows - max(0, -dr), max(0, dc) : cols - max(0, -dc)]
            wb = w.ravel()[b.ravel()]
            ok = np.isfinite(wb)
            src.append(a.ravel()[ok])
            dst.append(b.ravel()[ok])
            val.append(math.hypot(dr, dc) * wb[ok])
    n = rows * cols
    graph = sparse.coo_matrix(
        (np.concatenate(val), (np.concatenate(src), np.concatenate(dst))), shape=(n, n)
    ).tocsr()
    dist = csgraph.dijkstra(graph, indices=s[0] * cols + s[1])
    return float(dist[g[0] * cols + g[1]])


def csgraph_astar(costs: np.ndarray, s: tuple[int, int], g: tuple[int, int]) -> float:
    """A* as Dijkstra on reduced costs w + h(v) - h(u) (octile h), doubling the limit."""
    rows, cols = costs.shape
    w = step_weights(costs).ravel()
    rr, cc = np.divmod(np.arange(rows * cols), cols)
    dr, dc = np.abs(rr - g[0]), np.abs(cc - g[1])
    h = np.maximum(dr, dc) + (math.sqrt(2) - 1) * np.minimum(dr, dc)
    graph = baseline_graph_cache(costs.shape)
    src, dst, length = graph
    data = length * w[dst] + h[dst] - h[src]
    data = np.maximum(data, 0.0)  # float noise only: the octile potential is consistent
    mat = sparse.csr_matrix((data, dst, _INDPTR[costs.shape]), shape=(rows * cols,) * 2)
    si, gi = s[0] * cols + s[1], g[0] * cols + g[1]
    limit = max(h[si], 1.0) * 0.1
    while True:
        dist = csgraph.dijkstra(mat, indices=si, limit=limit)
        if np.isfinite(dist[gi]) or limit > 1e7:
            return float(dist[gi] + h[si])
        limit *= 2.0


_GRAPHS: dict[tuple[int, int], tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
_INDPTR: dict[tuple[int, int], np.ndarray] = {}


def baseline_graph_cache(shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(src, dst, length) of all in-bounds 8-neighbour edges, CSR-ordered by source."""
    if shape not in _GRAPHS:
        rows, cols = shape
        rr, cc = np.divmod(np.arange(rows * cols), cols)
        offs = np.array([(a, b) for a in (-1, 0, 1) for b in (-1, 0, 1) if (a, b) != (0, 0)])
        nr, nc = rr[:, None] + offs[:, 0], cc[:, None] + offs[:, 1]
        ok = (nr >= 0) & (nr < rows) & (nc >= 0) & (nc < cols)
        src = np.repeat(np.arange(rows * cols), ok.sum(axis=1))
        dst = (nr * cols + nc)[ok]
        length = np.broadcast_to(np.hypot(offs[:, 0], offs[:, 1]), ok.shape)[ok]
        _GRAPHS[shape] = (src, dst.astype(np.int32), length)
        _INDPTR[shape] = np.concatenate([[0], np.cumsum(ok.sum(axis=1))]).astype(np.int32)
    return _GRAPHS[shape]


def python_astar(costs: np.ndarray, s: tuple[int, int], g: tuple[int, int]) -> float:
    """Compact pure-Python heapq A* over flat indices with precomputed offsets (octile h)."""
    rows, cols = costs.shape
    w = step_weights(costs).ravel().tolist()
    offs = [
        (dr * cols + dc, dr, dc, math.hypot(dr, dc))
        for dr in (-1, 0, 1)
        for dc in (-1, 0, 1)
        if (dr, dc) != (0, 0)
    ]
    gr, gc = g
    gi, si = gr * cols + gc, s[0] * cols + s[1]
    best = {si: 0.0}
    closed = set()
    r2 = math.sqrt(2) - 1
    heap = [(0.0, 0.0, si)]
    while heap:
        _, d, u = heapq.heappop(heap)
        if u == gi:
            return d
        if u in closed:
            continue
        closed.add(u)
        ur, uc = divmod(u, cols)
        for off, dr, dc, length in offs:
            vr, vc = ur + dr, uc + dc
            if not (0 <= vr < rows and 0 <= vc < cols):
                continue
            v = u + off
            nd = d + length * w[v]
            if nd < best.get(v, math.inf):
                best[v] = nd
                ar, ac = abs(vr - gr), abs(vc - gc)
                h = (ar + r2 * ac) if ar > ac else (ac + r2 * ar)
                heapq.heappush(heap, (nd + h, nd, v))
    return math.inf


def median_ms(fn: Callable[[], object], repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return 1e3 * statistics.median(times)


BASELINE = "baseline csgraph coo+dijkstra"


@dataclass
class PairResult:
    """Median ms per method on one start/goal pair (``BASELINE`` among them), checked equal."""

    ok: bool
    summary: str
    ms: dict[str, float]


def measure_pair(
    costs: np.ndarray,
    info: GridInfo,
    s: tuple[int, int],
    g: tuple[int, int],
    *,
    repeats: int,
    extra_baselines: bool = True,
) -> PairResult:
    """Time the planner and the baselines on one pair after checking they find the same cost;
    ``extra_baselines`` adds the csgraph A* and one pure-Python A* run."""
    raw = AStarPlanner(params=PlannerParams(smooth_path=False))
    smooth = AStarPlanner()
    dijkstra = DijkstraPlanner(params=PlannerParams(smooth_path=False))
    sxy, gxy = info.cell_to_world(np.array([s, g]))
    raw.plan((costs, info), sxy, gxy)  # compile (or load) the kernel
    dijkstra.plan((costs, info), sxy, gxy)  # warm the topology cache
    res = smooth.plan((costs, info), sxy, gxy)
    ref_plan = dijkstra.plan((costs, info), sxy, gxy)
    assert ref_plan.reason == res.reason, (ref_plan.reason, res.reason)
    if res.ok:
        assert math.isclose(ref_plan.cost, res.cost, rel_tol=1e-12), (ref_plan.cost, res.cost)
        assert np.allclose(ref_plan.goal_xy, res.goal_xy), (ref_plan.goal_xy, res.goal_xy)
    ref = baseline_dijkstra(costs, s, g)
    ms: dict[str, float] = {}
    if res.ok:
        assert math.isclose(res.cost / info.resolution, ref, rel_tol=1e-9), (res.cost, ref)
        assert math.isclose(csgraph_astar(costs, s, g), ref, rel_tol=1e-6)
        length = float(np.hypot(*np.diff(res.path, axis=0).T).sum())
        summary = f"{s} -> {g}: path {length:.2f} m, cost {res.cost:.2f}, expanded {res.expanded}"
        ms["AStarPlanner.plan (raw)"] = median_ms(
            lambda: raw.plan((costs, info), sxy, gxy), repeats
        )
        ms["AStarPlanner.plan (smoothed)"] = median_ms(
            lambda: smooth.plan((costs, info), sxy, gxy), repeats
        )
        ms["DijkstraPlanner.plan (raw)"] = median_ms(
            lambda: dijkstra.plan((costs, info), sxy, gxy), repeats
        )
    else:
        assert res.reason == "no_path" and math.isinf(ref), (res.reason, ref)
        summary = f"{s} -> {g}: unreachable goal, reason {res.reason!r}"
        ms["AStarPlanner.plan"] = median_ms(lambda: raw.plan((costs, info), sxy, gxy), repeats)
        ms["DijkstraPlanner.plan"] = median_ms(
            lambda: dijkstra.plan((costs, info), sxy, gxy), repeats
        )
    ms[BASELINE] = median_ms(lambda: baseline_dijkstra(costs, s, g), repeats)
    if extra_baselines:
        if res.ok:
            ms["csgraph A* (octile, limit x2)"] = median_ms(
                lambda: csgraph_astar(costs, s, g), repeats
            )
        t0 = time.perf_counter()
        py = python_astar(costs, s, g)
        ms["pure-Python heapq A* (1 run)"] = 1e3 * (time.perf_counter() - t0)
        assert math.isclose(py, ref, rel_tol=1e-9) or (math.isinf(py) and math.isinf(ref))
    return PairResult(ok=bool(res.ok), summary=summary, ms=ms)


def bench_pair(
    costs: np.ndarray, info: GridInfo, s: tuple[int, int], g: tuple[int, int], repeats: int
) -> None:
    """Time every method on one start/goal pair and print the table (ratios vs baseline)."""
    res = measure_pair(costs, info, s, g, repeats=repeats)
    print(f"\n{res.summary}")
    t_base = res.ms[BASELINE]
    for name, ms in res.ms.items():
        print(f"  {name:32s} {ms:8.1f} ms   baseline / this = {t_base / ms:5.2f}")


def path_cost(weights: np.ndarray, cells: np.ndarray) -> float:
    """Travel cost (in cells) of an (M, 2) [row, col] 8-connected cell path under navstack's
    model: the sum of step length x the entered cell's ``weights`` (inf through obstacles)."""
    steps = np.diff(cells, axis=0)
    if len(steps) and np.abs(steps).max() > 1:
        raise ValueError("not an 8-connected cell path")
    return float((np.hypot(steps[:, 0], steps[:, 1]) * weights[cells[1:, 0], cells[1:, 1]]).sum())


def pyastar2d_module():
    """The ``pyastar2d`` module, or None when it is not installed (a benchmark-only extra)."""
    try:
        import pyastar2d
    except ImportError:
        return None
    return pyastar2d


@dataclass
class AstarComparison:
    """navstack's raw plan beside pyastar2d (4- and 8-connected) on one pair: median ms of
    interleaved calls, and each path's travel cost (m) under navstack's cost model."""

    where: str
    ms: dict[str, float]
    cost: dict[str, float]

    def fastest(self) -> str:
        return min((k for k in self.ms if k != NAVSTACK), key=self.ms.__getitem__)

    def cheapest(self) -> str:
        return min((k for k in self.cost if k != NAVSTACK), key=self.cost.__getitem__)


NAVSTACK = "navstack plan (raw)"
PYASTAR = {"pyastar2d 4-connected": False, "pyastar2d allow_diagonal": True}


def compare_pyastar(
    pyastar2d,
    costs: np.ndarray,
    info: GridInfo,
    s: tuple[int, int],
    g: tuple[int, int],
    *,
    repeats: int,
) -> AstarComparison:
    """Time navstack's raw plan and pyastar2d (from the same uint8 costs, weight conversion
    included) call by call in turn; price every path with navstack's cell weights."""
    raw = AStarPlanner(params=PlannerParams(smooth_path=False))
    sxy, gxy = info.cell_to_world(np.array([s, g]))
    weights = raw.cell_weights(costs)

    def navstack() -> np.ndarray:
        return info.world_to_cell(raw.plan((costs, info), sxy, gxy).raw_path)

    def pyastar(diagonal: bool) -> Callable[[], np.ndarray]:
        def run() -> np.ndarray:
            w32 = raw.cell_weights(costs).astype(np.float32)
            return pyastar2d.astar_path(w32, s, g, allow_diagonal=diagonal)

        return run

    calls = {NAVSTACK: navstack} | {name: pyastar(d) for name, d in PYASTAR.items()}
    cost: dict[str, float] = {}
    for name, fn in calls.items():  # warm-up, and the paths to price
        cells = fn()
        if cells is None or len(cells) == 0:
            raise RuntimeError(f"{name}: no path {s} -> {g}")
        if tuple(cells[0]) != s or tuple(cells[-1]) != g:
            raise RuntimeError(f"{name}: path does not run {s} -> {g}")
        cost[name] = path_cost(weights, np.asarray(cells, dtype=np.int64)) * info.resolution
    res = raw.plan((costs, info), sxy, gxy)
    assert math.isclose(cost[NAVSTACK], res.cost, rel_tol=1e-9), (cost[NAVSTACK], res.cost)
    times: dict[str, list[float]] = {name: [] for name in calls}
    for _ in range(repeats):
        for name, fn in calls.items():
            t0 = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - t0)
    ms = {name: 1e3 * statistics.median(t) for name, t in times.items()}
    return AstarComparison(where=f"{s}->{g}", ms=ms, cost=cost)


def astar_rows(pyastar2d, map_yaml: Path, *, repeats: int) -> list[Row]:
    """Two suite rows per far-corner pair of ``map_yaml``: time against the faster pyastar2d
    variant (target ratio >= 1/2) and path cost against the cheaper one (target ratio >= 1)."""
    from benchmarks.suite import Row, Target

    costs, info = load_costmap(map_yaml)
    rows = []
    name = map_yaml.parent.name
    for s, g in far_corners(costs)[:2]:
        cmp = compare_pyastar(pyastar2d, costs, info, s, g, repeats=repeats)
        fast, cheap = cmp.fastest(), cmp.cheapest()
        rows.append(
            Row(
                benchmark="planner",
                measure=f"plan (raw) vs C++ A*, {name} {cmp.where}",
                value=cmp.ms[NAVSTACK],
                unit="ms",
                baseline=fast + " (from costs)",
                baseline_value=cmp.ms[fast],
                target=Target(">=", 1.0 / TARGET_VS_PYASTAR, on="ratio"),
            )
        )
        rows.append(
            Row(
                benchmark="planner",
                measure=f"path cost under navstack's model vs C++ A*, {name} {cmp.where}",
                value=cmp.cost[NAVSTACK],
                unit="m weighted",
                baseline=cheap,
                baseline_value=cmp.cost[cheap],
                target=Target(">=", 1.0, on="ratio"),
            )
        )
    return rows


def suite(*, repeats: int, quick: bool) -> list[Row]:
    """Suite rows: every far-corner pair of aws_bookstore, the planner (raw, smoothed) against
    the from-scratch csgraph Dijkstra, each the median of 5 (quick) or 10 plans per repeat;
    then, when pyastar2d is installed, the two far-corner pairs of each of ``ASTAR_MAPS``
    against it (time and path cost, median of 3 (quick) or 10 interleaved calls per repeat)."""
    from benchmarks.suite import Row, Target

    costs, info = load_costmap()
    calls = max(3, repeats * (5 if quick else 10))
    rows = []
    for s, g in far_corners(costs):
        res = measure_pair(costs, info, s, g, repeats=calls, extra_baselines=False)
        where = f"{s}->{g}" + ("" if res.ok else " (no path)")
        for name, ms in res.ms.items():
            if name == BASELINE:
                continue
            rows.append(
                Row(
                    benchmark="planner",
                    measure=f"{name.replace('.plan', '')}, {MAP.parent.name} {where}",
                    value=ms,
                    unit="ms",
                    baseline="csgraph coo+dijkstra",
                    baseline_value=res.ms[BASELINE],
                    target=Target("<=", TARGET_MS),
                )
            )
    pyastar2d = pyastar2d_module()
    if pyastar2d is None:
        print(f"planner: {PYASTAR_MISSING}")
        rows[0] = dataclasses.replace(rows[0], note=PYASTAR_MISSING)
        return rows
    for map_yaml in ASTAR_MAPS:
        rows += astar_rows(pyastar2d, map_yaml, repeats=max(3, repeats * (3 if quick else 10)))
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=20)
    args = ap.parse_args()
    costs, info = load_costmap()
    print(f"map {MAP.parent.name}: {info.width} x {info.height} cells at {info.resolution} m")
    for s, g in far_corners(costs):
        bench_pair(costs, info, s, g, args.repeats)
    print(f"\nmedian of {args.repeats} runs each; target <= {TARGET_MS:g} ms per plan on one core")
    pyastar2d = pyastar2d_module()
    if pyastar2d is None:
        print(f"\n{PYASTAR_MISSING}")
        return
    print(
        f"\nagainst pyastar2d (C++ A*, from the same uint8 costs), median of {args.repeats} "
        f"interleaved calls; cost = travel cost (m) under navstack's model"
    )
    for map_yaml in ASTAR_MAPS:
        c, i = load_costmap(map_yaml)
        print(f"\nmap {map_yaml.parent.name}: {i.width} x {i.height} cells at {i.resolution} m")
        for s, g in far_corners(c)[:2]:
            cmp = compare_pyastar(pyastar2d, c, i, s, g, repeats=args.repeats)
            print(f"  {cmp.where}")
            for name in cmp.ms:
                t, cost = cmp.ms[name], cmp.cost[name]
                rel_t, rel_c = t / cmp.ms[NAVSTACK], cost / cmp.cost[NAVSTACK]
                print(
                    f"    {name:26s} {t:8.1f} ms  cost {cost:8.2f} m"
                    f"   this / navstack: time {rel_t:5.2f}, cost {rel_c:.4f}"
                )
    print(
        f"\ntargets: navstack <= {TARGET_VS_PYASTAR:g}x the faster pyastar2d's time, "
        "its path no costlier than the cheaper pyastar2d's"
    )


if __name__ == "__main__":
    main()

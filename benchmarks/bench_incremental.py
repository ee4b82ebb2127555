"""Incremental re-segmentation: a 1 x 1 m window of a 400 x 400 map changes.

The learned layer keeps the per-heading outputs of its map and, when a window changes,
re-segments for each heading only the outputs whose n x n window reads a changed cell
(``navstack.learning.segmentation.segment_changed``); the per-cell maximum then moves only
inside the window grown by ``influence_radius`` cells, and must equal a full pass there.
This script changes a 20 x 20-cell (1 x 1 m at 0.05 m) window in the middle of a 400 x 400
map, times that update with the bundled network at 8 orientations (fp32) and, as the
baseline measured in the same run, a full pass over the whole map, and checks the result
against the full pass on the grown window (NaN where unknown, else within 1e-5). Target
(issue 10, item 6): >= 20x faster than a full pass.

    python benchmarks/bench_incremental.py [--size 400] [--window 20] [--repeats 3] [--threads 2]
"""

from __future__ import annotations

import argparse
import statistics
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import torch

from navstack.costmap import CellWindow
from navstack.learning.segmentation import (
    influence_radius,
    segment,
    segment_changed,
    segment_orientations,
)

if TYPE_CHECKING:
    from benchmarks.suite import Row
    from navstack.learning.models import CollisionNet

SIZE = 400
WINDOW = 20
ORIENTATIONS = 8
TARGET_SPEEDUP = 20.0
TOLERANCE = 1e-5


@dataclass
class IncrementalResult:
    """Median seconds of both passes, the re-segmented window and how far it is from full."""

    size: int
    changed: CellWindow
    resegmented: CellWindow
    full_s: float
    window_s: float
    max_diff: float
    nan_match: bool

    @property
    def speedup(self) -> float:
        return self.full_s / self.window_s

    @property
    def equal(self) -> bool:
        return self.nan_match and self.max_diff <= TOLERANCE


def changed_map(
    *, size: int = SIZE, window: int = WINDOW, seed: int = 0
) -> tuple[np.ndarray, CellWindow]:
    """(trinary map after the change, the changed window): bench_segmentation's furnished room
    at ``size`` cells, then a ``window`` x ``window`` patch in the middle redrawn (a third of
    its cells occupied, as furniture that moved)."""
    try:
        from benchmarks.bench_segmentation import bench_map
    except ImportError:  # run as a script: benchmarks/ itself is on sys.path
        from bench_segmentation import bench_map

    rng = np.random.default_rng(seed)
    t = bench_map(rng, size)
    r0 = c0 = (size - window) // 2
    win = CellWindow(r0, r0 + window, c0, c0 + window)
    t[win.slices] = rng.choice([0.0, 1.0], size=win.shape, p=[2 / 3, 1 / 3]).astype(np.float32)
    return t, win


def map_before(*, size: int = SIZE, seed: int = 0) -> np.ndarray:
    """The room of :func:`changed_map` before its change."""
    try:
        from benchmarks.bench_segmentation import bench_map
    except ImportError:  # run as a script: benchmarks/ itself is on sys.path
        from bench_segmentation import bench_map

    return bench_map(np.random.default_rng(seed), size)


def measure(
    model: CollisionNet,
    *,
    size: int = SIZE,
    window: int = WINDOW,
    orientations: int = ORIENTATIONS,
    repeats: int = 3,
    full_repeats: int = 1,
) -> IncrementalResult:
    """Time the windowed re-segmentation (median of ``repeats``, after a warm-up call) and the
    full pass (median of ``full_repeats``) on the changed map, and compare them."""
    t, changed = changed_map(size=size, window=window)
    grown = changed.grow(influence_radius(int(model.input_size), orientations), t.shape)
    # the per-heading outputs of the map before the change, as the learned layer keeps them
    planes = segment_orientations(
        model, map_before(size=size), orientations=orientations, known_only=True
    )

    def windowed() -> np.ndarray:
        win = segment_changed(model, t, changed, planes)
        return planes[(slice(None), *win.slices)].max(axis=0)

    part = windowed()  # warm-up, and the result to check
    full_times = []
    full = None
    for _ in range(max(1, full_repeats)):
        t0 = time.perf_counter()
        full = segment(model, t, orientations=orientations)
        full_times.append(time.perf_counter() - t0)
    window_times = []
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter()
        windowed()
        window_times.append(time.perf_counter() - t0)
    assert full is not None
    ref = full[grown.slices]
    nan_part, nan_ref = np.isnan(part), np.isnan(ref)
    known = ~(nan_part | nan_ref)
    diff = float(np.abs(part[known] - ref[known]).max()) if known.any() else 0.0
    return IncrementalResult(
        size=size,
        changed=changed,
        resegmented=grown,
        full_s=statistics.median(full_times),
        window_s=statistics.median(window_times),
        max_diff=diff,
        nan_match=bool(np.array_equal(nan_part, nan_ref)),
    )


def bundled_model() -> CollisionNet:
    """The network the learned layer uses by default (navstack/data/models/)."""
    from navstack.layers.learned import PAPER_MODEL
    from navstack.learning.checkpoint import load_checkpoint

    model, _ = load_checkpoint(PAPER_MODEL)
    return model


def rows_of(res: IncrementalResult, *, orientations: int = ORIENTATIONS) -> list[Row]:
    """The two suite rows of a measurement: the speed-up and the equality check."""
    from benchmarks.suite import Row, Target

    h, w = res.resegmented.shape
    c = res.changed.shape[0]
    return [
        Row(
            benchmark="incremental",
            measure=(
                f"update each heading's outputs that read a changed {c} x {c} window of a "
                f"{res.size} x {res.size} map, max over {h} x {w} cells "
                f"({orientations} orientations, fp32)"
            ),
            value=res.window_s,
            unit="s",
            baseline=f"full pass, {res.size} x {res.size}",
            baseline_value=res.full_s,
            target=Target(">=", TARGET_SPEEDUP, on="ratio"),
        ),
        Row(
            benchmark="incremental",
            measure="updated result vs full pass on those cells, max |difference|",
            value=res.max_diff,
            better=None,
            target=Target("<=", TOLERANCE),
            note="" if res.nan_match else "NaN (unknown) cells differ",
        ),
    ]


def suite(*, repeats: int, quick: bool) -> list[Row]:
    """Suite rows: the 400 x 400 map with the bundled network on 2 torch threads; windowed
    pass median of max(3, ``repeats``), full pass median of ``repeats`` (1 when quick)."""
    from benchmarks.suite import torch_threads

    with torch_threads(2):
        res = measure(
            bundled_model(),
            repeats=max(3, repeats),
            full_repeats=1 if quick else max(1, repeats),
        )
    return rows_of(res)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=SIZE, help="map side, cells")
    ap.add_argument("--window", type=int, default=WINDOW, help="changed window side, cells")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    model = bundled_model()
    res = measure(
        model, size=args.size, window=args.window, repeats=args.repeats, full_repeats=args.repeats
    )
    r = influence_radius(int(model.input_size), ORIENTATIONS)
    h, w = res.resegmented.shape
    print(
        f"map {args.size} x {args.size}, changed {args.window} x {args.window} cells, "
        f"influence radius {r} cells -> max over {h} x {w} cells; torch {torch.__version__}, "
        f"{args.threads} threads"
    )
    print(f"full pass (baseline):    {res.full_s:8.3f} s")
    print(
        f"per-heading update:       {res.window_s:7.3f} s   {res.speedup:5.1f}x faster "
        f"(target >= {TARGET_SPEEDUP:g}x: {'ok' if res.speedup >= TARGET_SPEEDUP else 'MISSED'})"
    )
    print(
        f"equal to the full pass on those cells: max |diff| {res.max_diff:.2e}, unknown cells "
        f"{'match' if res.nan_match else 'DIFFER'} ({'ok' if res.equal else 'FAILED'})"
    )
    return 0 if res.equal else 1


if __name__ == "__main__":
    raise SystemExit(main())

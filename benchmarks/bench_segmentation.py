"""Segmentation and patch-extraction speed of the learned-collision network (paper Table I).

Segments a 100 x 100 map (the paper normalises its timings to 100 x 100) at 8 orientations
with the n = 60 dilated FCN LeNet, fp32 and bf16 autocast, and prints ms per map and the
achieved GFLOP/s: twice the multiply-accumulates of the conv layers over the padded rotated
canvases the FCN actually runs on. Beside it, a 2048^3 matmul in fp32 and bf16 measured in
the same run shows what the cores can do. Also: bf16's largest probability error against
fp32, the FCN LeNet baseline, optionally the LeNet patch-classification baseline
(``--baselines``, slow), and extract_patches throughput (target: 200,000 patches of 60 x 60
in <= 30 s).

    python benchmarks/bench_segmentation.py [--threads 2] [--device cpu] [--baselines]
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
import torch

from navstack.grid import GridInfo
from navstack.learning.models import build_model, conv_flops
from navstack.learning.patches import extract_patches, unknown_cells
from navstack.learning.segmentation import orientation_angles, rotated_canvas, segment

if TYPE_CHECKING:
    from benchmarks.suite import Row

N = 60
ORIENTATIONS = 8
PATCH_TARGET_S = 30.0


def bench_map(rng: np.random.Generator, size: int = 100) -> np.ndarray:
    """(size, size) trinary room: walls, furniture blocks, table legs, an unknown corner."""
    t = np.zeros((size, size), dtype=np.float32)
    t[:2], t[-2:], t[:, :2], t[:, -2:] = 1.0, 1.0, 1.0, 1.0
    for _ in range(8):
        r, c = rng.integers(5, size - 20, size=2)
        h, w = rng.integers(3, 15, size=2)
        t[r : r + h, c : c + w] = 1.0
    legs = rng.integers(3, size - 3, size=(40, 2))
    t[legs[:, 0], legs[:, 1]] = 1.0
    t[size - 25 :, size - 25 :] = 0.5
    return t


def timed(fn: Callable[[], object], repeats: int) -> float:
    """Best seconds of ``repeats`` calls after one warm-up call (the best, not the median,
    because a shared machine only ever slows a run down)."""
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.min(times))


def he_init(model: torch.nn.Module, rng: np.random.Generator) -> torch.nn.Module:
    """He-normal weights from ``rng``: outputs spread over [0, 1] like a trained net's, so
    the bf16 error is measured where it matters (default init gives ~0.5 everywhere)."""
    with torch.no_grad():
        for p in model.parameters():
            if p.dim() > 1:
                std = math.sqrt(2.0 / p[0].numel())
                p.copy_(torch.from_numpy(rng.normal(0.0, std, tuple(p.shape)).astype(np.float32)))
            else:
                p.copy_(torch.from_numpy(rng.normal(0.0, 0.1, tuple(p.shape)).astype(np.float32)))
    return model


def matmul_gflops(dtype: torch.dtype, device: str, size: int = 2048, repeats: int = 3) -> float:
    gen = torch.Generator().manual_seed(0)
    a = torch.randn(size, size, generator=gen).to(device=device, dtype=dtype)
    b = torch.randn(size, size, generator=gen).to(device=device, dtype=dtype)

    def run() -> None:
        a @ b
        if device.startswith("cuda"):
            torch.cuda.synchronize()

    return 2 * size**3 / timed(run, repeats) / 1e9


def segmentation_flops(model, t: np.ndarray) -> int:
    """Conv FLOPs of one segmentation as it runs: every orientation's canvas through the
    network, for a stride-1 network only the row bands that hold the map's cells."""
    from navstack.costmap import CellWindow
    from navstack.learning import segmentation as seg
    from navstack.learning.patches import padded_map

    n = model.input_size
    total = 0
    for phi in orientation_angles(ORIENTATIONS):
        if int(getattr(model, "output_stride", 1)) != 1:
            h, w = rotated_canvas(t, n, float(phi)).shape
            total += conv_flops(model, h, w)
            continue
        cv = seg._canvas(padded_map(t), n, float(phi), CellWindow(0, t.shape[0], 0, t.shape[1]))
        known = ~unknown_cells(t)  # segment() skips what only unknown cells need
        for rows, cols, _, _ in seg._band_tiles(
            (cv.out_u[known], cv.out_v[known]), cv.values.shape[0], n, seg.DEFAULT_TILE
        ):
            total += conv_flops(model, rows.stop - rows.start, cols.stop - cols.start)
    return total


def needed_flops(model, t: np.ndarray) -> int:
    """The work a segmentation cannot avoid: every layer once per output, for each known
    cell of the map and orientation (the issue's floor: 578,556 FLOP per cell and
    orientation for the n = 60 dilated FCN; no halo, no padding)."""
    per_output = sum(
        2 * c.in_channels * c.out_channels * c.kernel_size[0] * c.kernel_size[1]
        for c in model.modules()
        if isinstance(c, torch.nn.Conv2d)
    )
    return per_output * int((~unknown_cells(t)).sum()) * ORIENTATIONS


#: Run in a child process by :func:`bf16_probe`: fp32 and bf16 matmul seconds, then one small
#: conv under bf16 autocast (the step that hangs where the CPU lacks bf16 support).
_PROBE = """
import sys, time, torch
torch.set_num_threads(int(sys.argv[1]))
g = torch.Generator().manual_seed(0)
a, b = torch.randn(512, 512, generator=g), torch.randn(512, 512, generator=g)
def best(x, y):
    x @ y
    ts = []
    for _ in range(5):
        t0 = time.perf_counter(); x @ y; ts.append(time.perf_counter() - t0)
    return min(ts)
fp32, bf16 = best(a, b), best(a.bfloat16(), b.bfloat16())
x, w = torch.randn(1, 16, 64, 64, generator=g), torch.randn(32, 16, 5, 5, generator=g)
with torch.autocast("cpu", dtype=torch.bfloat16):
    torch.nn.functional.conv2d(x, w)
print(fp32, bf16)
"""


def bf16_probe(*, threads: int = 2, timeout_s: float = 60.0) -> tuple[bool, str]:
    """(bf16 worth timing, why): a 512^3 matmul in fp32 and bf16 and a small bf16-autocast
    conv, in a child process killed after ``timeout_s`` (bf16 can crawl or hang on CPUs
    without bf16 support, and a hung torch call cannot be interrupted in-process)."""
    import subprocess
    import sys

    try:
        done = subprocess.run(
            [sys.executable, "-c", _PROBE, str(threads)],
            capture_output=True,
            text=True,
            timeout=timeout_s,
            check=False,
        )
    except subprocess.TimeoutExpired:
        return False, f"bf16 probe did not finish in {timeout_s:g} s"
    if done.returncode != 0:
        tail = (done.stderr.strip().splitlines() or ["?"])[-1]
        return False, f"bf16 probe failed: {tail}"
    fp32, bf16 = (float(v) for v in done.stdout.split()[-2:])
    if bf16 >= fp32:
        return False, f"bf16 matmul not faster than fp32 ({bf16 * 1e3:.2f} vs {fp32 * 1e3:.2f} ms)"
    return True, f"bf16 matmul {fp32 / bf16:.1f}x fp32"


def suite(*, repeats: int, quick: bool) -> list[Row]:
    """Suite rows: the 100 x 100 map at 8 orientations in fp32 against the fp32 matmul floor
    (its FLOPs at the 2048^3 matmul rate), bf16 against fp32 when :func:`bf16_probe` finds
    bf16 faster, and extract_patches (20,000 patches quick, else 200,000, scaled to 200,000;
    median of ``repeats``). Segmentation times: medians of max(3, ``repeats``) calls after a
    warm-up, 2 torch threads."""
    from benchmarks.suite import Row, Target, median_seconds, torch_threads

    rows = []
    threads = 2
    with torch_threads(threads):
        rng = np.random.default_rng(0)
        t = bench_map(rng)
        model = he_init(build_model("dilated_fcn_lenet", N), rng)
        flops = segmentation_flops(model, t)
        need = needed_flops(model, t)
        rate = matmul_gflops(torch.float32, "cpu") * 1e9
        calls = max(3, repeats)
        fp32 = median_seconds(lambda: segment(model, t, orientations=ORIENTATIONS), calls)
        what = f"100 x 100 map, {ORIENTATIONS} orientations, n = {N}"
        rows.append(
            Row(
                benchmark="segmentation",
                measure=f"dilated FCN LeNet fp32, {what} (needs {need / 1e9:.1f} GFLOP)",
                value=1e3 * fp32,
                unit="ms",
                baseline="fp32 floor: the needed FLOPs at 2048^3 matmul speed",
                baseline_value=1e3 * need / rate,
                target=Target(">=", 0.833, on="ratio"),
                note="target: within 1.2x of the floor (ratio >= 1 / 1.2)",
            )
        )
        rows.append(
            Row(
                benchmark="segmentation",
                measure=f"the same, kernels only ({flops / 1e9:.1f} GFLOP computed)",
                value=1e3 * fp32,
                unit="ms",
                baseline="the computed FLOPs at 2048^3 matmul speed",
                baseline_value=1e3 * flops / rate,
            )
        )
        ok, why = bf16_probe(threads=threads, timeout_s=30.0 if quick else 60.0)
        if ok:
            bf16 = median_seconds(
                lambda: segment(model, t, orientations=ORIENTATIONS, dtype=torch.bfloat16), calls
            )
            diff = np.abs(
                segment(model, t, orientations=ORIENTATIONS)
                - segment(model, t, orientations=ORIENTATIONS, dtype=torch.bfloat16)
            )
            rows.append(
                Row(
                    benchmark="segmentation",
                    measure=f"dilated FCN LeNet bf16 autocast, {what}",
                    value=1e3 * bf16,
                    unit="ms",
                    baseline="the same in fp32",
                    baseline_value=1e3 * fp32,
                    note=why,
                )
            )
            rows.append(
                Row(
                    benchmark="segmentation",
                    measure="bf16 vs fp32, max |probability difference|",
                    value=float(np.nanmax(diff)),
                    better=None,
                )
            )
        else:
            rows.append(
                Row(
                    benchmark="segmentation",
                    measure=f"dilated FCN LeNet bf16 autocast, {what}",
                    better=None,
                    note=f"skipped: {why}",
                )
            )
    k = 20_000 if quick else 200_000
    info = GridInfo(resolution=0.05, width=400, height=300)
    big = rng.choice([0.0, 0.5, 1.0], size=info.shape).astype(np.float32)
    poses = np.column_stack(
        [rng.uniform(0, 20, k), rng.uniform(0, 15, k), rng.uniform(-math.pi, math.pi, k)]
    )
    sec = median_seconds(lambda: extract_patches(big, info, poses, N), repeats, warmup=False)
    rows.append(
        Row(
            benchmark="segmentation",
            measure=f"extract_patches {N} x {N}, 200,000 patches (scaled from {k:,})",
            value=sec * 200_000 / k,
            unit="s",
            better=None,
            target=Target("<=", PATCH_TARGET_S),
        )
    )
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--patches", type=int, default=200_000)
    ap.add_argument("--baselines", action="store_true", help="also time LeNet patch by patch")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    rng = np.random.default_rng(0)
    dev = args.device
    sync = torch.cuda.synchronize if dev.startswith("cuda") else (lambda: None)
    print(f"torch {torch.__version__}, {args.threads} threads, device {dev}")

    fp32_mm = matmul_gflops(torch.float32, dev)
    bf16_mm = matmul_gflops(torch.bfloat16, dev)
    print(f"matmul 2048^3: fp32 {fp32_mm:7.1f} GFLOP/s   bf16 {bf16_mm:7.1f} GFLOP/s")

    t = bench_map(rng)
    model = he_init(build_model("dilated_fcn_lenet", N), rng).to(dev)
    flops = segmentation_flops(model, t)
    shapes = [rotated_canvas(t, N, float(p)).shape for p in orientation_angles(ORIENTATIONS)]
    print(
        f"map 100 x 100, n = {N}, {ORIENTATIONS} orientations, canvases "
        f"{shapes[0]} (right angles) / {shapes[1]} (diagonals), {flops / 1e9:.1f} GFLOP"
    )
    results = {}
    for name, dtype in (("fp32", torch.float32), ("bf16", torch.bfloat16)):

        def run(dtype: torch.dtype = dtype) -> np.ndarray:
            out = segment(model, t, orientations=ORIENTATIONS, dtype=dtype)
            sync()
            return out

        sec = timed(run, args.repeats)
        results[name] = run()
        peak = fp32_mm if name == "fp32" else bf16_mm
        g = flops / sec / 1e9
        print(
            f"dilated FCN LeNet {name}: {sec * 1e3:8.1f} ms   {g:7.1f} GFLOP/s "
            f"({g / peak:.0%} of {name} matmul)"
        )
    diff = np.abs(results["fp32"] - results["bf16"])
    print(
        f"bf16 vs fp32: max |prob difference| {np.nanmax(diff):.4f}, mean {np.nanmean(diff):.5f} "
        f"(fp32 probs span {np.nanmin(results['fp32']):.3f}..{np.nanmax(results['fp32']):.3f})"
    )

    fcn = he_init(build_model("fcn_lenet", N), rng).to(dev)
    sec = timed(lambda: (segment(fcn, t, orientations=ORIENTATIONS), sync()), args.repeats)
    print(
        f"FCN LeNet + bilinear x4 fp32: {sec * 1e3:8.1f} ms   "
        f"{segmentation_flops(fcn, t) / sec / 1e9:7.1f} GFLOP/s"
    )
    if args.baselines:
        lenet = he_init(build_model("lenet", N), rng).to(dev)
        sec = timed(lambda: (segment(lenet, t, orientations=ORIENTATIONS), sync()), 1)
        print(
            f"LeNet patch by patch fp32: {sec:8.2f} s   "
            f"{segmentation_flops(lenet, t) / sec / 1e9:7.1f} GFLOP/s"
        )

    info = GridInfo(resolution=0.05, width=400, height=300)
    big = rng.choice([0.0, 0.5, 1.0], size=info.shape).astype(np.float32)
    k = args.patches
    poses = np.column_stack(
        [rng.uniform(0, 20, k), rng.uniform(0, 15, k), rng.uniform(-math.pi, math.pi, k)]
    )
    t0 = time.perf_counter()
    extract_patches(big, info, poses, N)
    sec = time.perf_counter() - t0
    print(
        f"extract_patches: {k} patches of {N} x {N} in {sec:.1f} s = {k / sec:,.0f} patches/s "
        f"(target 200,000 in <= 30 s: {200_000 / (k / sec):.1f} s)"
    )


if __name__ == "__main__":
    main()

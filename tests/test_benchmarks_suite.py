"""``python -m benchmarks``: the table, results.md's header, error rows, the incremental check.

Runs only the quick benchmarks (laser, planner) and a small incremental map, in seconds.
"""

from __future__ import annotations

import dataclasses
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
HEADER_FIELDS = ("date", "command", "cpu", "cores", "torch", "python", "mode")


@pytest.fixture
def suite(monkeypatch: pytest.MonkeyPatch):
    """benchmarks.suite, importable from the repository root (the thread variables the
    benchmarks set on import are set here first, so the test undoes them)."""
    for var in (
        "OMP_NUM_THREADS",
        "OPENBLAS_NUM_THREADS",
        "MKL_NUM_THREADS",
        "NUMEXPR_NUM_THREADS",
    ):
        monkeypatch.setenv(var, os.environ.get(var, "1"))
    monkeypatch.syspath_prepend(str(ROOT))
    import benchmarks.suite as mod

    return mod


def _table_rows(text: str) -> list[str]:
    return [ln for ln in text.splitlines() if ln.startswith("| ") and "---" not in ln]


def test_quick_run_prints_one_table_and_writes_results(suite, tmp_path, capsys):
    names = ["laser"]
    from benchmarks.bench_planner import MAP

    if MAP.exists():  # the bookstore map lives outside the repository (shared/maps)
        names.append("planner")
    out = tmp_path / "sub" / "results.md"
    assert suite.main(["--quick", "--only", *names, "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    header = printed.splitlines()
    for column in ("benchmark", "figure", "baseline (same run)", "ratio", "target"):
        assert column in printed
    assert "pymunk segment_query_first loop" in printed
    assert any(ln.startswith("laser ") and ln.rstrip().endswith("ok") for ln in header)

    md = out.read_text(encoding="utf-8")
    assert md.startswith("# Benchmark results")
    for field in HEADER_FIELDS:
        assert f"- **{field}**: " in md, field
    assert f"`python -m benchmarks --quick --only {' '.join(names)} --out {out}`" in md
    assert "CPU capability" in md and "oneDNN" in md
    import torch

    assert torch.__version__ in md
    rows = _table_rows(md)
    columns = [c.strip() for c in rows[0].strip("|").split("|")]
    assert columns[:3] == ["benchmark", "measures", "figure"] and "ratio" in columns
    ratio_at = columns.index("ratio")
    body = rows[1:]
    assert len(body) >= 2 and all(
        r.startswith("| laser") or r.startswith("| planner") for r in body
    )
    for r in body:
        ratio = r.strip("|").split("|")[ratio_at].strip()
        assert ratio.endswith("x") and float(ratio[:-1]) > 0, r


def test_failing_benchmark_becomes_an_error_row_and_the_suite_goes_on(
    suite, tmp_path, monkeypatch, capsys
):
    def boom(*, repeats: int, quick: bool):
        raise RuntimeError("kaboom\nsecond line of the message")

    def fine(*, repeats: int, quick: bool):
        return [
            suite.Row(
                benchmark="planner",
                measure="stand-in",
                value=2.0,
                unit="ms",
                baseline="slow way",
                baseline_value=8.0,
                target=suite.Target("<=", 1.0),
            )
        ]

    monkeypatch.setitem(suite.BENCHMARKS, "laser", boom)
    monkeypatch.setitem(suite.BENCHMARKS, "planner", fine)
    out = tmp_path / "results.md"
    assert suite.main(["--quick", "--only", "laser", "planner", "--out", str(out)]) == 1
    captured = capsys.readouterr()
    assert "error: RuntimeError: kaboom" in captured.out
    assert "second line" not in captured.out
    assert "failed: laser" in captured.err
    md = out.read_text(encoding="utf-8")
    rows = _table_rows(md)
    assert rows[1].startswith("| laser") and "error: RuntimeError: kaboom" in rows[1]
    assert rows[2].startswith("| planner") and "4.00x" in rows[2] and "MISSED" in rows[2]


def test_row_ratio_and_verdict(suite):
    Row, Target = suite.Row, suite.Target
    fast = Row("b", "time", value=2.0, unit="s", baseline="x", baseline_value=10.0)
    assert fast.ratio == pytest.approx(5.0)
    rate = Row("b", "rate", value=30.0, baseline="x", baseline_value=10.0, better="higher")
    assert rate.ratio == pytest.approx(3.0)
    assert Row("b", "check", value=0.0, better=None, baseline_value=1.0).ratio is None
    on_ratio = Row("b", "t", value=1.0, baseline="x", baseline_value=12.0)
    assert dataclasses.replace(on_ratio, target=Target(">=", 20, on="ratio")).verdict == "MISSED"
    assert dataclasses.replace(on_ratio, target=Target(">=", 10, on="ratio")).verdict == "ok"
    assert Target(">=", 20, on="ratio").describe("s") == "ratio >= 20"
    assert Target("<=", 100.0).describe("ms") == "<= 100 ms"
    failed = Row.failed("b", ValueError("x" * 500))
    assert failed.error.startswith("error: ValueError: ") and len(failed.error) < 200
    assert [suite.fmt(v) for v in (None, 0.0, 0.1234, 3.14159, 42.42, 1234.5, math.inf)] == [
        "-",
        "0",
        "0.123",
        "3.14",
        "42.4",
        "1234",
        "inf",
    ]


def test_one_core_and_torch_threads_restore_what_they_change(suite):
    import torch

    threads = torch.get_num_threads()
    with suite.torch_threads(threads + 1):
        assert torch.get_num_threads() == threads + 1
    assert torch.get_num_threads() == threads
    if hasattr(os, "sched_getaffinity"):
        before = os.sched_getaffinity(0)
        with suite.one_core():
            assert len(os.sched_getaffinity(0)) == 1
        assert os.sched_getaffinity(0) == before


def test_incremental_window_equals_full_pass_on_a_small_map(suite):
    from benchmarks import bench_incremental as inc

    model = inc.bundled_model()
    res = inc.measure(model, size=140, window=10, repeats=1, full_repeats=1)
    assert res.resegmented.shape == (100, 100)  # 10 cells grown by the radius 45 at 8 orientations
    assert res.nan_match and res.max_diff <= inc.TOLERANCE
    speed, check = inc.rows_of(res)
    assert speed.baseline_value == res.full_s and speed.ratio == pytest.approx(res.speedup)
    assert check.verdict == "ok"


def test_command_line_entry_point(tmp_path):
    """``python -m benchmarks`` itself: a bad name is refused before anything runs."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run(
        [sys.executable, "-m", "benchmarks", "--only", "nonesuch", "--out", str(tmp_path / "r")],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert done.returncode == 2 and "invalid choice" in done.stderr
    assert not (tmp_path / "r").exists()


def test_segmentation_flop_counts_run_on_a_small_map(suite):
    # The segmentation benchmark's floor and its kernel count read the library's internals
    # (canvases, unknown cells, row bands); this keeps them in step with it.
    import numpy as np

    from benchmarks import bench_segmentation as bs
    from navstack.learning.models import build_model

    model = build_model("dilated_fcn_lenet", n=60)
    t = np.zeros((30, 30), np.float32)
    t[:, :5] = np.nan  # unknown cells need no output
    needed = bs.needed_flops(model, t)
    assert needed == bs.needed_flops(model, t[:, 5:])
    assert bs.segmentation_flops(model, t) >= needed > 0


@pytest.mark.parametrize("form", ["fft", "winograd3", "winograd6"])
@pytest.mark.parametrize("size", [(60, 60), (71, 93)])
def test_fc1_kernel_forms_equal_the_direct_layer(suite, form, size):
    # benchmarks/fc1_kernel_forms.py times these against oneDNN; the times mean something only
    # if each form computes the same layer (odd sizes: the sub-grid and tile padding)
    import torch

    from benchmarks import fc1_kernel_forms as kf

    gen = torch.Generator().manual_seed(0)
    conv = torch.nn.Conv2d(16, 120, kernel_size=12, dilation=4)
    with torch.no_grad():
        conv.weight.copy_(torch.randn(conv.weight.shape, generator=gen) * 0.05)
        x = torch.rand((2, 16, *size), generator=gen)
        fn = {
            "fft": lambda: kf.FFTConv(conv),
            "winograd3": lambda: kf.Winograd(conv, 3, (0, 1, -1, 2)),
            "winograd6": lambda: kf.Winograd(conv, 6, (0, 1, -1, 2, -2, 0.5, -0.5)),
        }[form]()
        ref, got = conv(x), fn(x)
    assert got.shape == ref.shape
    assert float((got - ref).abs().max()) < 1e-3 * float(ref.abs().max())

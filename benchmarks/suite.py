"""Run every benchmark, print one table, write ``benchmarks/results.md``.

    python -m benchmarks [--quick] [--only NAME ...] [--repeats K] [--out benchmarks/results.md]

Each benchmark is the ``suite(repeats=K, quick=...)`` of its ``bench_*.py`` script, which
reuses the script's own measurements and returns :class:`Row` s: what is measured, the
figure, and the baseline the script measures in the same run. Every figure is the median of
K repeated runs (K = 3, or 1 with ``--quick``; a micro-benchmark's run is itself a median
of many calls). A benchmark that fails becomes one "error: ..." row, the others still run,
and the command then exits 1. A missed target is reported, not a failure.

BLAS/OpenMP threads are 1 (as in the scripts); mapping and the closed loop run pinned to one
core, segmentation with 2 torch threads, collection with 2 worker processes.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import datetime  # noqa: E402
import importlib  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import shlex  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import traceback  # noqa: E402
from collections.abc import Callable, Iterator, Sequence  # noqa: E402
from contextlib import contextmanager  # noqa: E402
from dataclasses import dataclass  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Literal, Protocol  # noqa: E402

HERE = Path(__file__).resolve().parent
DEFAULT_OUT = HERE / "results.md"

#: Run by default, in this order.
DEFAULT_SET = (
    "planner",
    "laser",
    "mapping",
    "collection",
    "segmentation",
    "closed_loop",
    "incremental",
    "cli",
)
#: Only with ``--only``: the soak takes long, the executor scaling starts Ray.
OPTIONAL_SET = ("soak", "executor")
#: Benchmark name -> its script module in this package.
MODULES = {
    "planner": "bench_planner",
    "laser": "bench_laser",
    "mapping": "bench_mapping",
    "collection": "bench_collection",
    "segmentation": "bench_segmentation",
    "closed_loop": "bench_closed_loop",
    "incremental": "bench_incremental",
    "soak": "bench_soak",
    "executor": "bench_executor",
    "cli": "bench_cli",
}

RATIO_NOTE = (
    "ratio: how many times better the figure is than its baseline (baseline / figure for "
    "times, figure / baseline for rates); above 1 the figure beats its baseline."
)


def _bound(x: float) -> str:
    return f"{x:g}" if float(x).is_integer() or abs(x) < 1e-3 else fmt(x)


@dataclass(frozen=True)
class Target:
    """A bound a figure (``on="value"``) or its ratio (``on="ratio"``) should meet."""

    op: Literal["<=", ">="]
    bound: float
    on: Literal["value", "ratio"] = "value"

    def describe(self, unit: str) -> str:
        if self.on == "ratio":
            return f"ratio {self.op} {_bound(self.bound)}"
        return f"{self.op} {_bound(self.bound)} {unit}".rstrip()

    def met(self, value: float | None, ratio: float | None) -> bool | None:
        x = ratio if self.on == "ratio" else value
        if x is None or math.isnan(x):
            return None
        return x <= self.bound if self.op == "<=" else x >= self.bound


@dataclass(frozen=True)
class Row:
    """One line of the table: a figure beside its baseline measured in the same run.

    ``better`` says which way is better ("lower" for times, "higher" for rates) and so how the
    ratio is taken; None when a ratio would mean nothing (a check, a count).
    """

    benchmark: str
    measure: str
    value: float | None = None
    unit: str = ""
    baseline: str = ""
    baseline_value: float | None = None
    better: Literal["lower", "higher"] | None = "lower"
    target: Target | None = None
    note: str = ""
    error: str = ""

    @property
    def ratio(self) -> float | None:
        a, b = self.value, self.baseline_value
        if self.better is None or a is None or b is None or a <= 0 or b <= 0:
            return None
        return a / b if self.better == "higher" else b / a

    @property
    def verdict(self) -> str:
        if self.error:
            return "error"
        if self.target is None:
            return self.note
        met = self.target.met(self.value, self.ratio)
        word = "" if met is None else ("ok" if met else "MISSED")
        return "; ".join(s for s in (word, self.note) if s)

    @classmethod
    def failed(cls, benchmark: str, exc: BaseException) -> Row:
        """The row a benchmark that raised leaves: ``error: <type>: <first line>``."""
        text = str(exc).strip().splitlines()
        line = f"{type(exc).__name__}: {text[0]}" if text else type(exc).__name__
        if len(line) > 160:
            line = line[:157] + "..."
        return cls(benchmark=benchmark, measure="(benchmark failed)", error=f"error: {line}")


class Benchmark(Protocol):
    def __call__(self, *, repeats: int, quick: bool) -> list[Row]: ...


def fmt(x: float | None) -> str:
    """A figure with 3 significant digits, no exponent below a million."""
    if x is None:
        return "-"
    if math.isnan(x):
        return "nan"
    if math.isinf(x):
        return "inf"
    a = abs(x)
    if a == 0:
        return "0"
    if a >= 1e6 or a < 1e-3:
        return f"{x:.2e}"
    if a >= 100:
        return f"{x:.0f}"
    if a >= 10:
        return f"{x:.1f}"
    if a >= 1:
        return f"{x:.2f}"
    return f"{x:.3g}"


def median_seconds(fn: Callable[[], object], repeats: int, *, warmup: bool = True) -> float:
    """Median wall seconds of ``repeats`` calls of ``fn`` (after one untimed call if
    ``warmup``): the figure every suite row reports."""
    if warmup:
        fn()
    times = []
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


@contextmanager
def one_core() -> Iterator[str]:
    """Pin this process to one CPU for the block (the 'on one core' targets), then restore
    the previous affinity so later benchmarks (and their worker processes) get every core."""
    if not hasattr(os, "sched_setaffinity"):
        yield "not pinned (no sched_setaffinity)"
        return
    before = os.sched_getaffinity(0)
    cpu = min(before)
    os.sched_setaffinity(0, {cpu})
    try:
        yield f"pinned to CPU {cpu}"
    finally:
        os.sched_setaffinity(0, before)


@contextmanager
def torch_threads(n: int) -> Iterator[None]:
    """torch intra-op threads set to ``n`` for the block, restored afterwards."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def _script(name: str) -> Benchmark:
    """The ``suite`` of ``benchmarks/<module>.py``, imported only when the benchmark runs."""

    def run(*, repeats: int, quick: bool) -> list[Row]:
        module = importlib.import_module(f"benchmarks.{MODULES[name]}")
        return module.suite(repeats=repeats, quick=quick)

    run.__name__ = f"suite_{name}"
    return run


#: Every benchmark the suite knows, by name (tests swap entries).
BENCHMARKS: dict[str, Benchmark] = {name: _script(name) for name in MODULES}


def run_suite(
    names: Sequence[str],
    *,
    repeats: int,
    quick: bool,
    log: Callable[[str], None] | None = None,
) -> list[Row]:
    """Rows of every benchmark in ``names``, in order; one that raises leaves an error row
    (its traceback goes to ``log``) and the rest still run."""
    say = log or (lambda text: print(text, file=sys.stderr, flush=True))
    rows: list[Row] = []
    for name in names:
        say(f"[{name}] running ...")
        t0 = time.perf_counter()
        try:
            got = list(BENCHMARKS[name](repeats=repeats, quick=quick))
        except Exception as exc:  # a failed benchmark is a row; the suite goes on
            say(traceback.format_exc().rstrip())
            got = [Row.failed(name, exc)]
        rows.extend(got)
        say(f"[{name}] {len(got)} rows in {time.perf_counter() - t0:.1f} s")
    return rows


def cpu_model() -> str:
    """The CPU's model name (/proc/cpuinfo on Linux, else what platform knows)."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as f:
            for line in f:
                if line.lower().startswith(("model name", "hardware", "cpu model")):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


def _bf16_flags() -> str:
    """The CPU's bf16/AMX feature flags, which decide whether bf16 segmentation pays."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as f:
            flags = next((ln.split(":", 1)[1].split() for ln in f if ln.startswith("flags")), [])
    except OSError:
        return ""
    have = [f for f in ("avx512_bf16", "amx_bf16", "amx_tile") if f in flags]
    return f" (flags: {' '.join(have)})" if have else " (no bf16/AMX flags)"


def machine_header(*, command: str, quick: bool, repeats: int) -> list[tuple[str, str]]:
    """(field, value) pairs saying when, where and how the figures were measured."""
    import numpy as np
    import torch

    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    try:
        capability = torch.backends.cpu.get_cpu_capability()
    except AttributeError:  # older torch
        capability = "unknown"
    build = "debug" if torch.version.debug else "release"
    cuda = f"CUDA {torch.version.cuda}" if torch.version.cuda else "CPU only"
    mkldnn = "available" if torch.backends.mkldnn.is_available() else "not available"
    return [
        ("date", datetime.datetime.now().astimezone().isoformat(timespec="seconds")),
        ("command", f"`{command}`"),
        ("cpu", cpu_model() + _bf16_flags()),
        ("cores", f"{os.cpu_count()} logical, {usable} usable by this process"),
        (
            "torch",
            f"{torch.__version__} ({build}, {cuda}), CPU capability {capability}, "
            f"oneDNN (mkldnn) {mkldnn}; intra-op threads by default: {torch.get_num_threads()}",
        ),
        ("python", f"{platform.python_version()}, numpy {np.__version__}, {platform.platform()}"),
        (
            "mode",
            f"{'quick' if quick else 'full'}; every figure the median of {repeats} repeated "
            f"run{'s' if repeats != 1 else ''}",
        ),
    ]


COLUMNS = (
    "benchmark",
    "measures",
    "figure",
    "unit",
    "baseline (same run)",
    "baseline figure",
    "ratio",
    "target",
    "verdict",
)


def _cells(row: Row) -> list[str]:
    if row.error:
        return [row.benchmark, row.measure, row.error, "", "", "", "", "", "error"]
    ratio = row.ratio
    return [
        row.benchmark,
        row.measure,
        fmt(row.value),
        row.unit,
        row.baseline or "-",
        fmt(row.baseline_value) if row.baseline else "-",
        f"{fmt(ratio)}x" if ratio is not None else "-",
        row.target.describe(row.unit) if row.target else "-",
        row.verdict,
    ]


def text_table(rows: Sequence[Row]) -> str:
    """The rows as an aligned plain-text table (numbers right-aligned)."""
    cells = [list(COLUMNS), *(_cells(r) for r in rows)]
    widths = [max(len(c[i]) for c in cells) for i in range(len(COLUMNS))]
    right = {2, 5, 6}
    lines = []
    for k, line in enumerate(cells):
        parts = [
            c.rjust(w) if i in right and k > 0 else c.ljust(w)
            for i, (c, w) in enumerate(zip(line, widths, strict=True))
        ]
        lines.append("  ".join(parts).rstrip())
        if k == 0:
            lines.append("  ".join("-" * w for w in widths))
    return "\n".join(lines)


def markdown(rows: Sequence[Row], header: Sequence[tuple[str, str]]) -> str:
    """results.md: the header fields, the ratio's meaning, and the table."""
    esc = lambda s: s.replace("|", "\\|")  # noqa: E731
    out = ["# Benchmark results", ""]
    out += [f"- **{k}**: {v}" for k, v in header]
    out += ["", RATIO_NOTE, ""]
    out.append("| " + " | ".join(COLUMNS) + " |")
    out.append(
        "|" + "|".join("---:" if i in (2, 5, 6) else "---" for i in range(len(COLUMNS))) + "|"
    )
    out += ["| " + " | ".join(esc(c) for c in _cells(r)) + " |" for r in rows]
    return "\n".join(out) + "\n"


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(
        prog="python -m benchmarks",
        description="Run every benchmark, print one table, write benchmarks/results.md.",
    )
    ap.add_argument("--quick", action="store_true", help="smallest settings, 1 repeat")
    ap.add_argument(
        "--only",
        nargs="+",
        metavar="NAME",
        choices=sorted(MODULES),
        help=f"run only these ({', '.join(MODULES)}); default: {' '.join(DEFAULT_SET)}",
    )
    ap.add_argument("--repeats", type=int, default=None, help="runs per figure (3; quick: 1)")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT, help="results file (markdown)")
    args = ap.parse_args(argv)
    if args.repeats is not None and args.repeats < 1:
        ap.error("--repeats must be at least 1")
    return args


def main(argv: Sequence[str] | None = None) -> int:
    """The command: run, print the table, write the results file; 1 if a benchmark failed."""
    args = parse_args(argv)
    given = list(sys.argv[1:] if argv is None else argv)
    repeats = args.repeats or (1 if args.quick else 3)
    names = list(dict.fromkeys(args.only or DEFAULT_SET))
    command = shlex.join(["python", "-m", "benchmarks", *given])
    rows = run_suite(names, repeats=repeats, quick=args.quick)
    header = machine_header(command=command, quick=args.quick, repeats=repeats)
    print()
    for key, value in header:
        print(f"{key:8s} {value.strip('`')}")
    print(RATIO_NOTE)
    print()
    print(text_table(rows))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(markdown(rows, header), encoding="utf-8")
    print(f"\nwrote {args.out}")
    failed = [r.benchmark for r in rows if r.error]
    if failed:
        print(f"failed: {', '.join(dict.fromkeys(failed))}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

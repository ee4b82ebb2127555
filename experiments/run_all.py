"""Rerun the paper reproduction with the recommended model and configuration, in one command.

    python experiments/run_all.py                 # Fig. 1, Table I, Fig. 5, Fig. 8/9 (~1 hour)
    python experiments/run_all.py --only table1 fig8
    python experiments/run_all.py --smoke --results /tmp/smoke   # every one, tiny (CI)

Run it whenever the bundled model or configs/learned.yaml changes: each experiment reads them
at run time, and its cached datasets and models (``--work``, keyed by their settings) are
reused. Results go to experiments/results/ (``--results``); the README's Results section
quotes them.
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import common

#: Experiment name -> whether it takes ``--smoke`` and ``--work``.
EXPERIMENTS = {"fig1": False, "table1": True, "fig5": True, "fig8": True}


def load(name: str):
    """The experiment module ``experiments/NAME.py``."""
    path = Path(__file__).resolve().parent / f"{name}.py"
    spec = importlib.util.spec_from_file_location(f"experiment_{name}", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--only", nargs="+", choices=list(EXPERIMENTS), default=list(EXPERIMENTS))
    ap.add_argument("--smoke", action="store_true", help="tiny versions (seconds each)")
    ap.add_argument("--work", default=str(common.WORK))
    ap.add_argument("--results", default=str(common.RESULTS))
    args = ap.parse_args(argv)
    for name in args.only:
        argv = ["--results", args.results]
        if EXPERIMENTS[name]:
            argv += ["--work", args.work] + (["--smoke"] if args.smoke else [])
        t0 = time.perf_counter()
        print(f"== {name} {' '.join(argv)}", flush=True)
        code = load(name).main(argv)
        print(f"== {name}: done in {time.perf_counter() - t0:.0f} s", flush=True)
        if code:
            return code
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

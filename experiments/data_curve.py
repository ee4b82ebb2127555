"""How many training worlds are enough: validation AP against the number of training worlds.

    python experiments/data_curve.py                    # K = 2, 7, 14, 28, 56 worlds per category
    python experiments/data_curve.py --per-category 2 7 --examples 100000 --epochs 1   # smaller

For each K the first K seeds of every category's training range (``split_worlds("train",
per_category=K)``) are collected with the bundled model's labels (the paper's plus approach
examples), the same number of examples whatever K, trained the same way, and scored on the
validation split's maps as the learned layer sees them (network output fused with the map's
occupied cells, AP over the valid cells; calibration is monotone and does not change AP).
Beside each point: occupancy only. The bundled model's world count is chosen where the curve
stops rising. Datasets and models are cached under ``--work`` keyed by their settings, so a
rerun only computes what is missing.

Writes experiments/results/data_curve.{json,md,png}.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import time
from pathlib import Path

import numpy as np

from navstack.executor import add_executor_arguments, executor_from_args
from navstack.learning.checkpoint import load_checkpoint
from navstack.learning.dataset import load_dataset
from navstack.learning.metrics import average_precision
from navstack.learning.scoring import layer_scores, valid_cells
from navstack.learning.training import TrainParams, train_to_directory
from sims.collection import collect
from sims.driving import CollectionParams
from sims.worlds import split_worlds

ROOT = Path(__file__).resolve().parent.parent


def _key(**kw) -> str:
    return hashlib.sha256(json.dumps(kw, sort_keys=True).encode()).hexdigest()[:10]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--per-category", type=int, nargs="+", default=[2, 7, 14, 28, 56])
    ap.add_argument("--examples", type=int, default=300_000)
    ap.add_argument("--val-examples", type=int, default=20_000)
    ap.add_argument("--epochs", type=int, default=1)
    ap.add_argument("--approach-free", type=int, default=2)
    add_executor_arguments(
        ap,
        workers=2,
        workers_help="collection: local processes (default 2); ray: jobs in flight (0 = all)",
        executor_help="where collection runs: a local process pool (default) or Ray",
    )
    ap.add_argument("--work", default="out/data_curve")
    ap.add_argument("--results", default=str(ROOT / "experiments" / "results"))
    args = ap.parse_args()
    executor = executor_from_args(args)
    work = Path(args.work)
    params = CollectionParams(approach_free=args.approach_free)
    val_dir = work / f"val_{_key(n=args.val_examples, a=args.approach_free)}"
    if not (val_dir / "manifest.json").exists():
        collect("val", val_dir, args.val_examples, executor=executor, overwrite=True,
                params=params, progress=False)  # fmt: skip
    val = load_dataset(val_dir)
    cases = [(val.maps[n], val.truths[n]) for n in val.names]
    rows = []
    for k in args.per_category:
        key = _key(k=k, n=args.examples, a=args.approach_free, e=args.epochs)
        data, model_dir = work / f"train_{key}", work / f"model_{key}"
        t0 = time.perf_counter()
        if not (data / "manifest.json").exists():
            collect("train", data, args.examples, executor=executor, overwrite=True,
                    worlds=split_worlds("train", k), params=params, progress=False)  # fmt: skip
        if not (model_dir / "model.pkl").exists():
            train_to_directory(
                load_dataset(data),
                model_dir,
                params=TrainParams(epochs=args.epochs),
                progress=False,
                calibrate=False,
            )
        model, cfg = load_checkpoint(model_dir)
        y, raw, tri, _ = valid_cells(model, cfg.resolution, cases)
        score = layer_scores(raw, tri)
        rows.append(
            {
                "worlds_per_category": k,
                "worlds": 5 * k,
                "examples": args.examples,
                "val_ap": average_precision(y, np.where(np.isnan(score), 0.5, score)),
                "val_ap_network": average_precision(y, np.where(np.isnan(raw), 0.5, raw)),
                "occupancy_ap": average_precision(y, tri),
                "seconds": time.perf_counter() - t0,
            }
        )
        print(json.dumps(rows[-1]), flush=True)
    out = Path(args.results)
    out.mkdir(parents=True, exist_ok=True)
    doc = {"rows": rows, "settings": vars(args)}
    (out / "data_curve.json").write_text(json.dumps(doc, indent=1) + "\n")
    lines = [
        "# Validation AP against the number of training worlds",
        "",
        f"{args.examples} examples and {args.epochs} epoch(s) at every point; validation split "
        f"({len(cases)} worlds), learned-layer score (network fused with the map).",
        "",
        "| worlds per category | worlds | val AP | network alone | occupancy only |",
        "|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r['worlds_per_category']} | {r['worlds']} | {100 * r['val_ap']:.1f} | "
            f"{100 * r['val_ap_network']:.1f} | {100 * r['occupancy_ap']:.1f} |"
        )
    cmd = " ".join(f"{k}" for k in args.per_category)
    lines += ["", f"command: `python experiments/data_curve.py --per-category {cmd} "
              f"--examples {args.examples} --epochs {args.epochs}`"]  # fmt: skip
    (out / "data_curve.md").write_text("\n".join(lines) + "\n")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    w = [r["worlds"] for r in rows]
    ax.plot(w, [100 * r["val_ap"] for r in rows], "o-", label="learned layer")
    ax.plot(w, [100 * r["val_ap_network"] for r in rows], "s--", label="network alone")
    ax.plot(w, [100 * r["occupancy_ap"] for r in rows], ":", label="occupancy only")
    ax.set_xscale("log")
    ax.set_xlabel("training worlds")
    ax.set_ylabel("validation AP [%]")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "data_curve.png", dpi=90)


if __name__ == "__main__":
    main()

"""The paper's Table I: precision, recall, AP and map time of the four methods, beside the paper.

    python experiments/table1.py                      # about 15 minutes on a 2-core machine
    python experiments/table1.py --paper-checkpoint DIR   # add the paper's published model
    python experiments/table1.py --smoke --results /tmp/t1   # seconds (CI)

Rows, all at n = 60 on the test split's maps (every cell with a ground-truth label, the
network's probability as the score, collision where it is above 0.5, as in the paper):
occupancy only; the original LeNet classifying one patch per cell; the same LeNet weights run
as an FCN with bilinear upsampling; the dilated FCN LeNet trained on the same data; and the
bundled model (the dilated FCN the README recommends, trained on five times the data). Time:
one 100 x 100 crop of a test map at 8 orientations on this CPU, fp32, median of repeats (the
paper's column is a GPU's). The LeNet and the same-data dilated FCN are trained here at a
reduced scale (``--per-category``, ``--examples``, ``--epochs``; the paper trained 10 epochs
on 206,532 examples from 34 rooms), with the paper's loss and schedule.

Writes experiments/results/table1.{md,json}.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import common

#: The paper's Table I (precision, recall, AP in %, GPU seconds for a 100 x 100 map).
PAPER = {
    "occupancy only": (87.90, 53.27, 49.31, None),
    "LeNet + patch classification": (34.47, 82.22, 51.70, 181.07),
    "FCN LeNet + bilinear upsample": (31.06, 81.40, 35.50, 0.0825),
    "dilated FCN LeNet": (33.32, 82.33, 55.66, 0.3118),
}


def busiest_crop(cases, size: int = 100) -> np.ndarray:
    """The ``size`` x ``size`` window of the first test map with the most occupied cells."""
    t = cases[0][0].trinary()
    size = min(size, *t.shape)
    occ = (t == 1.0).astype(np.float64)
    ii = np.pad(occ.cumsum(0).cumsum(1), ((1, 0), (1, 0)))
    sums = ii[size:, size:] - ii[:-size, size:] - ii[size:, :-size] + ii[:-size, :-size]
    r, c = np.unravel_index(int(np.argmax(sums)), sums.shape)
    return t[r : r + size, c : c + size].copy()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--per-category", type=int, default=common.Scale.per_category)
    ap.add_argument("--examples", type=int, default=common.Scale.examples)
    ap.add_argument("--epochs", type=int, default=common.Scale.epochs)
    ap.add_argument("--repeats", type=int, default=5, help="timing repeats (LeNet patch: 1)")
    ap.add_argument("--paper-checkpoint", help="a checkpoint directory of the paper's model")
    ap.add_argument(
        "--bundled",
        default=None,
        help="checkpoint of navstack's trained paper network (default: dilated_fcn_lenet_60)",
    )
    ap.add_argument("--smoke", action="store_true", help="tiny data, n = 20, one test map")
    ap.add_argument("--work", default=str(common.WORK))
    ap.add_argument("--results", default=str(common.RESULTS))
    args = ap.parse_args(argv)

    from navstack.layers.learned import PAPER_MODEL
    from navstack.learning.checkpoint import load_checkpoint
    from navstack.learning.models import FCNLeNet

    scale = common.Scale(per_category=args.per_category, examples=args.examples, epochs=args.epochs)
    n = 60
    if args.smoke:
        scale, n = common.SMOKE, 20
    work = Path(args.work)
    cases = common.split_cases("test", 1 if args.smoke else None)
    crop = busiest_crop(cases)
    bf16 = common.probe_bf16()
    print(f"bf16 training: {bf16} (probed); {scale.describe()}", flush=True)

    lenet, cfg_l, _ = common.base_model(work, scale, "lenet", n, bf16=bf16)
    fcn = FCNLeNet(n)
    fcn.load_state_dict(lenet.state_dict())
    fcn.eval()
    dilated, cfg_d, _ = common.base_model(work, scale, "dilated_fcn_lenet", n, bf16=bf16)
    models = [
        ("LeNet + patch classification", lenet, cfg_l.resolution, 1),
        ("FCN LeNet + bilinear upsample", fcn, cfg_l.resolution, args.repeats),
        ("dilated FCN LeNet", dilated, cfg_d.resolution, args.repeats),
    ]
    if not args.smoke:
        bundled, cfg_b = load_checkpoint(args.bundled or PAPER_MODEL)
        models.append(("dilated FCN LeNet, bundled model", bundled, cfg_b.resolution, args.repeats))
    if args.paper_checkpoint:
        paper, cfg_p = load_checkpoint(args.paper_checkpoint)
        models.append(("paper's published checkpoint", paper, cfg_p.resolution, args.repeats))

    rows = [{"method": "occupancy only", **common.occupancy_metrics(cases), "seconds": None}]
    for name, model, res, repeats in models:
        t0 = time.perf_counter()
        m = common.network_metrics(model, res, cases)
        rows.append({"method": name, **m, "seconds": common.map_seconds(model, crop, repeats)})
        print(f"{name}: AP {100 * m['ap']:.1f} ({time.perf_counter() - t0:.0f} s)", flush=True)

    import torch

    doc = {
        "rows": rows,
        "paper": {
            k: dict(zip(("precision", "recall", "ap", "gpu_seconds"), v, strict=True))
            for k, v in PAPER.items()
        },
        "scale": {**vars(scale), "input_size": n, "smoke": args.smoke},
        "test_maps": len(cases),
        "crop_shape": list(crop.shape),
        "threads": torch.get_num_threads(),
        "bf16_training": bf16,
    }
    lines = [
        "# Table I: map segmentation on the test split, beside the paper",
        "",
        f"{len(cases)} test-split maps, every cell with a ground-truth label; the network's "
        "probability (max over 8 orientations) as the score, collision above 0.5. Time: a "
        f"{crop.shape[0]} x {crop.shape[1]} crop of a test map at 8 orientations, fp32, "
        f"{torch.get_num_threads()} CPU threads, median (LeNet patch: one run). LeNet and the "
        f"dilated FCN trained here on the same data: {scale.describe()}, n = {n}; the bundled "
        "model: the README's recommended model (its MODEL_CARD.md).",
        "",
        "| method | prec. | recall | AP | CPU time [s] "
        "| paper: prec. | recall | AP | GPU time [s] |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        key = r["method"].replace(", bundled model", "")
        p = PAPER.get(key, (None,) * 4) if r["method"] != "paper's published checkpoint" else ()
        p = tuple(p) + (None,) * (4 - len(p))
        sec = "–" if r["seconds"] is None else f"{r['seconds']:.3g}"
        pt = "–" if p[3] is None else f"{p[3]:g}"
        paper = " | ".join("–" if v is None else f"{v:.2f}" for v in p[:3])
        lines.append(
            f"| {r['method']} | {common.pct(r['precision'])} | {common.pct(r['recall'])} | "
            f"{common.pct(r['ap'])} | {sec} | {paper} | {pt} |"
        )
    by = {r["method"]: r for r in rows}
    d, le = by["dilated FCN LeNet"], by["LeNet + patch classification"]
    lines += [
        "",
        f"Dilated FCN against LeNet patch classification: {le['seconds'] / d['seconds']:.0f}x "
        f"faster (paper: {181.07 / 0.3118:.0f}x on a GPU); FCN LeNet + bilinear: "
        f"{d['seconds'] / by['FCN LeNet + bilinear upsample']['seconds']:.1f}x faster than the "
        "dilated FCN (paper 3.8x).",
        "",
        "command: `python experiments/table1.py"
        + (" --smoke" if args.smoke else "")
        + (
            ""
            if args.smoke
            else f" --per-category {scale.per_category} --examples "
            f"{scale.examples} --epochs {scale.epochs}"
        )
        + "`",
    ]
    common.write_results(Path(args.results), "table1", doc, lines)
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""The paper's Fig. 5: average precision against the receptive field, known and unknown rooms.

    python experiments/fig5.py                       # n = 20 40 60 80 100, about 25 minutes
    python experiments/fig5.py --sizes 20 60 --examples 60000   # smaller
    python experiments/fig5.py --smoke --results /tmp/f5        # seconds (CI)

As in the paper (Sec. IV-C), the measure is the classification of collision examples: for
each input size n the dilated FCN is trained by 3-fold cross-validation on the training
split's examples and scored on the held-out fold (*known env*: other examples from the rooms
it was trained in), and trained on all of them and scored on examples from the validation
split's rooms (*unknown env*). Occupancy only classifies an example by its map cell. Beside
the paper's measure, the map AP that the costmap layer depends on: the network's score over
every labelled cell of the validation maps. Reduced scale: ``--examples`` (default 120,000,
the paper's 206,532), one epoch (the paper's 10). The paper finds that unknown rooms gain
nothing past 2 x 2 m (n = 40) while known rooms keep gaining; the Markdown says whether that
holds here.

Writes experiments/results/fig5.{json,md,png}.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import common


def example_scores(model, ds, bf16: bool) -> np.ndarray:
    """(N,) collision probabilities of the network on the examples of ``ds``."""
    from navstack.learning.training import predict_patches

    n = int(model.input_size)
    out = np.empty(len(ds), dtype=np.float32)
    for i in range(0, len(ds), 8192):
        idx = np.arange(i, min(i + 8192, len(ds)))
        codes = np.rint(ds.patches(n, idx) * 2.0).astype(np.uint8)
        out[idx] = predict_patches(model, codes, bf16=bf16)
    return out


def occupancy_scores(ds) -> np.ndarray:
    """(N,) the map's trinary value at each example's cell (occupancy only)."""
    from navstack.grid import sample_grid
    from navstack.learning.patches import UNKNOWN

    out = np.empty(len(ds), dtype=np.float32)
    for w, name in enumerate(ds.names):
        sel = np.flatnonzero(ds.world == w)
        info = ds.maps[name].info
        out[sel] = sample_grid(ds.trinary(name), info, ds.poses[sel, :2], outside=UNKNOWN)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="+", default=[20, 40, 60, 80, 100])
    ap.add_argument("--per-category", type=int, default=common.Scale.per_category)
    ap.add_argument("--examples", type=int, default=120_000)
    ap.add_argument("--val-examples", type=int, default=30_000)
    ap.add_argument("--epochs", type=int, default=1)
    ap.add_argument("--folds", type=int, default=3)
    ap.add_argument("--smoke", action="store_true", help="tiny data, n = 16 and 20")
    ap.add_argument("--work", default=str(common.WORK))
    ap.add_argument("--results", default=str(common.RESULTS))
    args = ap.parse_args(argv)

    from navstack.learning.metrics import average_precision
    from navstack.learning.training import TrainParams

    scale = common.Scale(per_category=args.per_category, examples=args.examples, epochs=args.epochs)
    sizes, val_examples = args.sizes, args.val_examples
    if args.smoke:
        scale, sizes, val_examples = common.SMOKE, [16, 20], 300
    work = Path(args.work)
    train, train_key = common.training_set(work, scale)
    from sims.worlds import split_worlds

    val_worlds = split_worlds("val")[: 2 if args.smoke else None]
    val = common.collected(
        work, "val", val_examples, worlds=val_worlds, approach_free=scale.approach_free
    )
    val_cases = [(val.maps[k], val.truths[k]) for k in val.names if k in val.truths]
    bf16 = common.probe_bf16()
    folds = train.folds(args.folds, seed=scale.seed)
    occ_known = [average_precision(h.labels, occupancy_scores(h)) for _, h in folds]
    occ_unknown = average_precision(val.labels, occupancy_scores(val))
    occ_map = common.occupancy_metrics(val_cases)["ap"]
    print(
        f"{scale.describe()}; bf16 {bf16}; occupancy AP known {np.mean(occ_known):.3f} "
        f"unknown {occ_unknown:.3f}",
        flush=True,
    )
    rows = []
    for n in sizes:
        params = TrainParams(input_size=n, epochs=scale.epochs, seed=scale.seed, bf16=bf16)
        known = []
        for i, (tr, held) in enumerate(folds):
            model, _, _ = common.trained(
                work, tr, f"{train_key}/fold{i}of{args.folds}", params, label=f"fig5_n{n}_fold{i}"
            )
            known.append(average_precision(held.labels, example_scores(model, held, bf16)))
        model, cfg, _ = common.trained(work, train, train_key, params, label=f"fig5_n{n}")
        unknown = average_precision(val.labels, example_scores(model, val, bf16))
        map_ap = common.network_metrics(model, cfg.resolution, val_cases)["ap"]
        rows.append(
            {
                "n": n,
                "metres": n * cfg.resolution,
                "known_ap": float(np.mean(known)),
                "known_ap_folds": known,
                "unknown_ap": unknown,
                "val_map_ap": map_ap,
            }
        )
        print(
            f"n = {n}: known {np.mean(known):.3f} unknown {unknown:.3f} map {map_ap:.3f}",
            flush=True,
        )

    best = max(rows, key=lambda r: r["unknown_ap"])
    spread = float(np.mean([np.std(r["known_ap_folds"]) for r in rows]))
    at40 = next((r for r in rows if r["n"] == 40), None)
    beyond = [r for r in rows if r["n"] > 40]
    if at40 and beyond:
        gain = max(r["unknown_ap"] for r in beyond) - at40["unknown_ap"]
        verdict = (
            f"Unknown rooms: the best receptive field is n = {best['n']} "
            f"({best['metres']:.0f} x {best['metres']:.0f} m); past n = 40 (2 x 2 m) the "
            f"unknown-room AP changes by at most {100 * gain:+.1f} points "
            + (
                "(the paper's finding holds: no gain past 2 x 2 m)."
                if gain <= 0.01
                else "(here larger receptive fields still help in unknown rooms, unlike the paper)."
            )
        )
    else:
        verdict = f"Unknown rooms: the best receptive field is n = {best['n']}."
    kg = rows[-1]["known_ap"] - rows[0]["known_ap"]
    verdict += (
        f" Known rooms: {100 * kg:+.1f} points from n = {rows[0]['n']} to "
        f"n = {rows[-1]['n']} (fold spread about {100 * spread:.1f})."
    )
    doc = {
        "rows": rows,
        "occupancy": {
            "known_ap": float(np.mean(occ_known)),
            "unknown_ap": occ_unknown,
            "val_map_ap": occ_map,
        },
        "scale": {
            **vars(scale),
            "val_examples": val_examples,
            "folds": args.folds,
            "smoke": args.smoke,
        },
        "train_examples": len(train),
        "val_examples": len(val),
        "verdict": verdict,
    }
    lines = [
        "# Fig. 5: AP against the receptive field",
        "",
        f"Example classification AP (the paper's measure): *known env* = {args.folds}-fold "
        f"cross-validation over the training examples ({len(train):,} from "
        f"{5 * scale.per_category} rooms), *unknown env* = trained on all of them, scored on "
        f"{len(val):,} examples from the {len(val.names)} validation rooms. Map AP: the "
        "network's score over every labelled cell of the validation maps. "
        f"{scale.epochs} epoch(s).",
        "",
        "| n | field [m] | known env AP | unknown env AP | val map AP |",
        "|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r['n']} | {r['metres']:.1f} x {r['metres']:.1f} | "
            f"{common.pct(r['known_ap'])} ± {100 * np.std(r['known_ap_folds']):.1f} | "
            f"{common.pct(r['unknown_ap'])} | {common.pct(r['val_map_ap'])} |"
        )
    lines.append(
        f"| occupancy only | | {common.pct(np.mean(occ_known))} | "
        f"{common.pct(occ_unknown)} | {common.pct(occ_map)} |"
    )
    sz = " ".join(str(s) for s in sizes)
    lines += [
        "",
        verdict,
        "",
        "command: `python experiments/fig5.py"
        + (
            " --smoke`"
            if args.smoke
            else f" --sizes {sz} --examples {scale.examples} --epochs {scale.epochs}`"
        ),
    ]
    results = Path(args.results)
    common.write_results(results, "fig5", doc, lines)
    _plot(rows, doc["occupancy"], results / "fig5.png")
    print("\n".join(lines))
    return 0


def _plot(rows: list[dict], occ: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    m = [r["metres"] for r in rows]
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    known = [100 * r["known_ap"] for r in rows]
    err = [100 * np.std(r["known_ap_folds"]) for r in rows]
    ax[0].errorbar(m, known, yerr=err, fmt="o-", label="ours, known env", capsize=3)
    ax[0].plot(m, [100 * r["unknown_ap"] for r in rows], "s-", label="ours, unknown env")
    ax[0].axhline(100 * occ["known_ap"], ls=":", c="C0", label="occupancy only, known env")
    ax[0].axhline(100 * occ["unknown_ap"], ls=":", c="C1", label="occupancy only, unknown env")
    ax[0].set_title("collision examples (the paper's Fig. 5)")
    ax[1].plot(m, [100 * r["val_map_ap"] for r in rows], "s-", c="C1", label="ours")
    ax[1].axhline(100 * occ["val_map_ap"], ls=":", c="C1", label="occupancy only")
    ax[1].set_title("validation maps, every labelled cell")
    for a in ax:
        a.set_xlabel("receptive field [m]")
        a.set_ylabel("average precision [%]")
        a.set_xticks(m)
        a.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


if __name__ == "__main__":
    raise SystemExit(main())

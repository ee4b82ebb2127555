"""A single-pass student of the bundled network: distil, calibrate, compare, ship.

    python experiments/distill.py                 # about 15 minutes on a 2-core machine
    python experiments/distill.py --smoke --results /tmp/d --out /tmp/d/student   # seconds

The teacher (the bundled dilated FCN, or ``--teacher``) segments the training split's maps at
8 headings; a :class:`~navstack.learning.models.StudentNet` learns that maximum from the
unrotated map (``navstack.learning.distill``), is calibrated on the validation split's maps
like the teacher, and is compared with it on the test split as the learned layer of
``configs/learned_paper_network.yaml`` uses them (both networks under the same settings, the
paper network's): AP of the layer's score, recall of the hidden cells at the
lethal threshold, and the time to segment a 100 x 100 map (the teacher fp32 at 8 headings, the
student fp32 in one pass, medians measured in the same run). The checkpoint goes to ``--out``
(default ``navstack/data/models/student_96``) with its config, log and comparison.

Writes experiments/results/distill.{md,json}.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import common

DEFAULT_OUT = common.ROOT / "navstack" / "data" / "models" / "student_96"


def _distill_to(
    out: Path,
    teacher,
    teacher_dir: Path,
    res: float,
    worlds,
    params,
    want: dict,
    work: Path,
    *,
    smoke: bool,
) -> float:
    """Distil a student on the maps of ``worlds``, calibrate it on the validation maps and
    write its checkpoint to ``out``; returns the training seconds."""

    from navstack.learning.distill import distill, teacher_targets
    from sims.evaluation import world_case
    from sims.worlds import generate_world

    tkey = common.key(teacher=str(teacher_dir.resolve()), worlds=[list(w) for w in worlds])
    cache = work / f"distill_targets_{tkey}.npz"
    grids = [world_case(generate_world(c, s)).grid for c, s in worlds]
    if cache.exists():
        with np.load(cache) as z:
            targets = [z[f"t{i}"] for i in range(len(grids))]
    else:
        t0 = time.perf_counter()
        targets = teacher_targets(grids, teacher, res)
        work.mkdir(parents=True, exist_ok=True)
        np.savez(cache, **{f"t{i}": t for i, t in enumerate(targets)})
        print(f"teacher targets for {len(grids)} maps: {time.perf_counter() - t0:.0f} s")
    t0 = time.perf_counter()
    student, history = distill(grids, targets, params=params)
    train_s = time.perf_counter() - t0
    extra = {**want, "distill_bf16": params.bf16, "distill_seconds": round(train_s, 1)}
    common.save_calibrated(out, student, res, history, extra, smoke=smoke)
    return train_s


def main(argv: list[str] | None = None) -> int:
    from navstack.learning.models import StudentNet

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--teacher", default=None, help="teacher checkpoint (default: bundled)")
    ap.add_argument(
        "--per-category",
        type=int,
        default=28,
        help="training worlds per category whose maps are distilled on",
    )
    ap.add_argument("--steps", type=int, default=4500)
    ap.add_argument("--batch-size", type=int, default=4)
    ap.add_argument("--crop", type=int, default=96)
    ap.add_argument(
        "--widths",
        default=",".join(map(str, StudentNet.WIDTHS)),
        help="the student's six convolution widths, comma-separated",
    )
    ap.add_argument("--out", default=str(DEFAULT_OUT))
    ap.add_argument(
        "--retrain",
        action="store_true",
        help="distil again even if --out holds a student distilled with the same settings",
    )
    ap.add_argument("--smoke", action="store_true", help="two maps, a few steps")
    ap.add_argument("--work", default=str(common.WORK))
    ap.add_argument("--results", default=str(common.RESULTS))
    args = ap.parse_args(argv)

    import dataclasses

    from navstack.config import load_config
    from navstack.errors import ConfigError
    from navstack.layers.learned import PAPER_MODEL
    from navstack.learning.checkpoint import load_checkpoint
    from navstack.learning.distill import DistillParams
    from sims.evaluation import evaluate_cases, world_case
    from sims.worlds import generate_world, split_worlds

    teacher_dir = Path(args.teacher or PAPER_MODEL)
    teacher, tcfg = load_checkpoint(teacher_dir)
    res = float(tcfg.resolution)
    try:
        widths = tuple(int(w) for w in args.widths.split(","))
        params = DistillParams(
            steps=args.steps,
            batch_size=args.batch_size,
            crop=args.crop,
            widths=widths,
            bf16=common.probe_bf16(),
        )
    except (ValueError, ConfigError) as e:
        ap.error(f"--widths {args.widths}: {e}")
    per_cat, test_limit = args.per_category, None
    if args.smoke:
        params = dataclasses.replace(params, steps=3, batch_size=1, crop=16)
        per_cat, test_limit = 1, 1
    work = Path(args.work)
    worlds = split_worlds("train", per_cat)[: 2 if args.smoke else None]
    out = Path(args.out)
    want = {
        "teacher": teacher_dir.name,
        "distill_maps": len(worlds),
        **{
            f"distill_{k}": list(v) if isinstance(v, tuple) else v
            for k, v in dataclasses.asdict(params).items()
            if k != "bf16"
        },
    }
    have = common.trained_before(out, want, retrain=args.retrain)
    if have is not None:
        print(f"{out}: distilled with these settings before; evaluating it (--retrain: again)")
        train_s = float(have.extra.get("distill_seconds", float("nan")))
        params = dataclasses.replace(params, bf16=bool(have.extra.get("distill_bf16")))
    else:
        train_s = _distill_to(
            out, teacher, teacher_dir, res, worlds, params, want, work, smoke=args.smoke
        )

    # both networks under the same layer settings: the paper network's (threshold 0.5)
    config = load_config(common.ROOT / "configs" / "learned_paper_network.yaml")
    cases = [world_case(generate_world(c, s)) for c, s in split_worlds("test")[:test_limit]]
    rows = {}
    for name, model_dir in (("teacher", teacher_dir), ("student", out)):
        r = evaluate_cases(cases, model_dir, config=config, label=name, progress=False)
        rows[name] = {
            "layer_ap": r["layer"]["ap"],
            "network_ap": r["network"]["ap"],
            "hidden_recall": r["layer"]["hidden_recall_at_threshold"],
            "layer_ece": r["layer"]["ece"],
            "forbidden_floor": r["forbidden_floor"]["learned"],
        }
    crop = next(iter(cases)).grid.trinary()[:100, :100]
    student_model, _ = load_checkpoint(out)
    rows["teacher"]["seconds"] = common.map_seconds(teacher, crop, 7)
    rows["student"]["seconds"] = common.map_seconds(student_model, crop, 7)
    t, s = rows["teacher"], rows["student"]
    speedup = t["seconds"] / s["seconds"]
    meets = (
        abs(t["layer_ap"] - s["layer_ap"]) <= 0.01
        and abs(t["hidden_recall"] - s["hidden_recall"]) <= 0.01
    )
    doc = {
        "rows": rows,
        "speedup": speedup,
        "within_one_point": meets,
        "train_seconds": train_s,
        "params": dataclasses.asdict(params),
        "maps": len(worlds),
        "test_maps": len(cases),
        "smoke": args.smoke,
    }
    lines = [
        "# A single-pass student of the bundled network",
        "",
        f"Distilled on the 8-heading segmentations of {len(worlds)} training-split maps "
        f"({params.steps} steps of {params.batch_size} crops, {train_s:.0f} s), calibrated on "
        f"the validation maps; scored on {len(cases)} test-split maps as the learned layer of "
        "configs/learned_paper_network.yaml (calibrated, fused with the map, lethal above 0.5). "
        "Time: a 100 x 100 crop of a test map, fp32, median of 7.",
        "",
        "| network | layer AP | network AP | hidden recall at 0.5 | ECE | floor forbidden | "
        "100 x 100 [s] |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for name, r in rows.items():
        lines.append(
            f"| {name} | {common.pct(r['layer_ap'])} | {common.pct(r['network_ap'])} | "
            f"{common.pct(r['hidden_recall'])} | {common.pct(r['layer_ece'])} | "
            f"{common.pct(r['forbidden_floor'])} | {r['seconds']:.4f} |"
        )
    lines += [
        "",
        f"Student against the teacher's 8-heading pass: {speedup:.1f}x faster; layer AP "
        f"{100 * (s['layer_ap'] - t['layer_ap']):+.1f} points, hidden recall "
        f"{100 * (s['hidden_recall'] - t['hidden_recall']):+.1f} points "
        + (
            "(within 1 point: meets the bar for the default)."
            if meets
            else "(not within 1 point: the teacher stays the default)."
        ),
        "",
        "command: `python experiments/distill.py"
        + (
            " --smoke"
            if args.smoke
            else f" --steps {params.steps} --batch-size {params.batch_size} --crop {params.crop}"
            f" --per-category {per_cat} --widths {','.join(map(str, params.widths))}"
        )
        + (f" --teacher {args.teacher}" if args.teacher else "")
        + "`",
    ]
    common.write_results(Path(args.results), "distill", doc, lines)
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

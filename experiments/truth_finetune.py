"""Beyond the paper: fine-tune the bundled student on the simulator's ground truth.

    python experiments/truth_finetune.py                      # about 30 minutes on 2 cores
    python experiments/truth_finetune.py --smoke --out /tmp/t/student --results /tmp/t

The paper learns from bumper events: a label only where the robot drove. The simulator knows
every cell's label (``sims.ground_truth.collision_labels``: COLLISION / FREE / IGNORE by the
wavefront rule), so a student that already answers the paper network's 8-heading maximum
(``--init``, default the bundled one) is trained further towards those labels on the maps of
training-split worlds (``navstack.learning.distill`` with ``label_targets``; IGNORE cells are
not trained on), calibrated on the validation split's maps, and saved to ``--out``. Both
networks are then scored as the learned layer of ``--config`` (default configs/learned.yaml)
on the validation and test splits: layer AP, precision and hidden-cell recall at the layer's
threshold, ECE and the reachable floor forbidden. Navigation decides whether it is worth
shipping (experiments/nav_benchmark.py on validation worlds with ``--config NAME=YAML``).

Writes experiments/results/truth_finetune.{md,json}.
"""

from __future__ import annotations

import argparse
import dataclasses
import pickle
import sys
import time
from multiprocessing import Pool
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import common

DEFAULT_OUT = common.WORK / "student_truth"
#: The learned layer's measures each row keeps (sims.evaluation.evaluate_cases).
MEASURES = ("ap", "precision_at_threshold", "hidden_recall_at_threshold", "ece")


def _case(world: tuple[str, int]):
    """(map, truth labels) of one training world (a worker's job)."""
    from sims.evaluation import world_case
    from sims.worlds import generate_world

    c = world_case(generate_world(*world))
    return c.grid, c.truth


def training_cases(worlds: list[tuple[str, int]], work: Path, workers: int) -> list:
    """[(map, truth)] of ``worlds``, cached in ``work`` by the worlds' names."""
    cache = work / f"truth_cases_{common.key(worlds=[list(w) for w in worlds])}.pkl"
    if cache.exists():
        with cache.open("rb") as f:
            return pickle.load(f)
    t0 = time.perf_counter()
    if workers > 1:
        with Pool(workers) as pool:
            cases = pool.map(_case, worlds, chunksize=4)
    else:
        cases = [_case(w) for w in worlds]
    work.mkdir(parents=True, exist_ok=True)
    tmp = cache.with_suffix(".tmp")
    with tmp.open("wb") as f:
        pickle.dump(cases, f)
    tmp.replace(cache)
    print(f"maps and truth of {len(worlds)} training worlds: {time.perf_counter() - t0:.0f} s")
    return cases


def _score(cases, model_dir: Path, config, label: str) -> dict:
    from sims.evaluation import evaluate_cases

    r = evaluate_cases(cases, model_dir, config=config, label=label, progress=False)
    row = {key: r["layer"][key] for key in MEASURES}
    row["network_ap"] = r["network"]["ap"]
    row["occupancy_ap"] = r["occupancy_only"]["ap"]
    row["floor_learned"] = r["forbidden_floor"]["learned"]
    row["floor_oracle"] = r["forbidden_floor"]["oracle"]
    return row


def main(argv: list[str] | None = None) -> int:
    from navstack.learning import BUNDLED_MODEL

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--init", default=str(BUNDLED_MODEL), help="student to start from")
    ap.add_argument("--per-category", type=int, default=56, help="training worlds per category")
    ap.add_argument("--steps", type=int, default=4500)
    ap.add_argument("--batch-size", type=int, default=4)
    ap.add_argument("--crop", type=int, default=96)
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--config", default=str(common.ROOT / "configs" / "learned.yaml"))
    ap.add_argument("--out", default=str(DEFAULT_OUT))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--retrain", action="store_true", help="train again even if --out exists")
    ap.add_argument("--smoke", action="store_true", help="two maps, a few steps")
    ap.add_argument("--work", default=str(common.WORK))
    ap.add_argument("--results", default=str(common.RESULTS))
    args = ap.parse_args(argv)

    from navstack.config import load_config
    from navstack.errors import ConfigError
    from navstack.learning.checkpoint import load_checkpoint
    from navstack.learning.distill import DistillParams, distill, label_targets
    from navstack.learning.models import StudentNet
    from sims.evaluation import world_case
    from sims.worlds import generate_world, split_worlds

    init_dir = Path(args.init)
    init, icfg = load_checkpoint(init_dir)
    if not isinstance(init, StudentNet):
        ap.error(f"--init {init_dir}: a student checkpoint is needed, got {icfg.model_type}")
    res = float(icfg.resolution)
    config = load_config(args.config)
    try:
        params = DistillParams(
            steps=args.steps,
            batch_size=args.batch_size,
            crop=args.crop,
            lr=args.lr,
            widths=init.widths,
            bf16=common.probe_bf16(),
        )
    except ConfigError as e:
        ap.error(str(e))
    per_cat, limit = args.per_category, None
    if args.smoke:
        params = dataclasses.replace(params, steps=3, batch_size=1, crop=16)
        per_cat, limit = 1, 1
    worlds = split_worlds("train", per_cat)[: 2 if args.smoke else None]
    out = Path(args.out)
    want = {
        "init": init_dir.name,
        "truth_maps": len(worlds),
        "truth_steps": params.steps,
        "truth_batch_size": params.batch_size,
        "truth_crop": params.crop,
        "truth_lr": params.lr,
    }
    have = common.trained_before(out, want, retrain=args.retrain)
    if have is not None:
        print(f"{out}: fine-tuned with these settings before; evaluating it (--retrain: again)")
        train_s = float(have.extra.get("truth_seconds", float("nan")))
    else:
        cases = training_cases(worlds, Path(args.work), args.workers)
        t0 = time.perf_counter()
        student, history = distill(
            [g for g, _ in cases],
            [label_targets(t) for _, t in cases],
            params=params,
            init=init,
        )
        train_s = time.perf_counter() - t0
        extra = {**want, "truth_bf16": params.bf16, "truth_seconds": round(train_s, 1)}
        common.save_calibrated(out, student, res, history, extra, smoke=args.smoke)

    rows: dict[str, dict[str, dict]] = {}
    for split in ("val", "test"):
        cases = [world_case(generate_world(c, s)) for c, s in split_worlds(split)[:limit]]
        rows[split] = {
            "init": _score(cases, init_dir, config, f"{split} init"),
            "fine-tuned": _score(cases, out, config, f"{split} fine-tuned"),
        }
    doc = {
        "rows": rows,
        "train_seconds": train_s,
        "params": dataclasses.asdict(params),
        "maps": len(worlds),
        "config": str(Path(args.config)),
        "smoke": args.smoke,
    }
    lines = [
        "# The bundled student fine-tuned on the simulator's ground truth",
        "",
        f"Started from `{init_dir.name}`, trained on the truth labels of {len(worlds)} "
        f"training-split maps ({params.steps} steps of {params.batch_size} crops, lr "
        f"{params.lr:g}, {train_s:.0f} s), calibrated on the validation maps; both scored as the "
        f"learned layer of `{Path(args.config).name}` (threshold, fusion with the map). Floor: "
        "the share of truly reachable floor the costmap forbids (the oracle's beside it).",
        "",
        "| split | network | occupancy AP | layer AP | precision | hidden recall | ECE | "
        "floor forbidden (oracle) |",
        "|---|---|---:|---:|---:|---:|---:|---:|",
    ]
    for split, pair in rows.items():
        for name, r in pair.items():
            lines.append(
                f"| {split} | {name} | {common.pct(r['occupancy_ap'])} | {common.pct(r['ap'])} | "
                f"{common.pct(r['precision_at_threshold'])} | "
                f"{common.pct(r['hidden_recall_at_threshold'])} | {common.pct(r['ece'])} | "
                f"{common.pct(r['floor_learned'])} ({common.pct(r['floor_oracle'])}) |"
            )
    lines += [
        "",
        "command: `python experiments/truth_finetune.py"
        + (
            " --smoke"
            if args.smoke
            else f" --per-category {per_cat} --steps {params.steps} --batch-size "
            f"{params.batch_size} --crop {params.crop} --lr {params.lr:g}"
        )
        + "`",
    ]
    common.write_results(Path(args.results), "truth_finetune", doc, lines)
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

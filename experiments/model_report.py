"""The collision model where it is used: every split, the outside check, calibration, floor lost.

    python experiments/model_report.py                        # the bundled model
    python experiments/model_report.py --model DIR --outside /tmp/outside/aws_small_house ...

Runs ``navstack evaluate``'s measures (sims.evaluation) on the validation, test and
new-environment splits and on every outside-check folder given (``truth.yaml``,
``hidden.yaml`` and the map: ``map.yaml`` when the folder has one, else ``--outside-map``),
with the model as the learned layer of ``--config`` (default configs/learned_paper_network.yaml,
the paper network's settings). Writes
experiments/results/model_report.{json,md} and a reliability diagram of the learned layer's
score on the test split (reliability.png).
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

import numpy as np

from navstack.config import load_config
from navstack.layers.learned import PAPER_MODEL
from navstack.learning.calibration import reliability
from navstack.learning.metrics import COLLISION, IGNORE
from sims.evaluation import evaluate_cases, file_case, world_case
from sims.worlds import generate_world, split_worlds

ROOT = Path(__file__).resolve().parent.parent
METHODS = (("occupancy_only", "occupancy only"), ("network", "network"), ("layer", "learned layer"))


def _row(name: str, result: dict) -> list[str]:
    occ, lay = result["occupancy_only"], result["layer"]
    f = result["forbidden_floor"]
    return [
        f"| {name} | {100 * occ['ap']:.1f} | {100 * result['network']['ap']:.1f} | "
        f"{100 * lay['ap']:.1f} | {100 * (lay['ap'] - occ['ap']):+.1f} | "
        f"{100 * lay['precision_at_threshold']:.1f} "
        f"({100 * lay['precision_1cell_at_threshold']:.1f}) | "
        f"{100 * lay['recall_at_threshold']:.1f} | {100 * lay['hidden_recall_at_threshold']:.1f} | "
        f"{_seen_recall(result)} | "
        f"{100 * lay['ece']:.1f} | {100 * f['laser_map']:.1f} / {100 * f['learned']:.1f} / "
        f"{100 * f['oracle']:.1f} |"
    ]


def _seen_recall(result: dict) -> str:
    unseen, hidden = result.get("unseen_object_collision_cells"), result["hidden_collision_cells"]
    if unseen is None:
        return "–"
    recall = result["layer"]["hidden_seen_object_recall_at_threshold"]
    return f"{100 * recall:.1f} ({100 * unseen / max(hidden, 1):.0f} %)"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--model", default=str(PAPER_MODEL))
    ap.add_argument("--config", default=str(ROOT / "configs" / "learned_paper_network.yaml"))
    ap.add_argument("--splits", nargs="+", default=["val", "test", "new"])
    ap.add_argument("--outside", nargs="*", default=[], help="outside-check output folders")
    ap.add_argument("--outside-map", nargs="*", default=[], help="their maps, same order")
    ap.add_argument("--results", default=str(ROOT / "experiments" / "results"))
    args = ap.parse_args()
    config = load_config(args.config)
    results: dict[str, dict] = {}
    cases_by = {}
    for split in args.splits:
        cases = [world_case(generate_world(c, s)) for c, s in split_worlds(split)]
        cases_by[split] = cases
        results[split] = evaluate_cases(cases, args.model, config=config, label=split)
    for i, folder in enumerate(args.outside):
        folder = Path(folder)
        own = folder / "map.yaml"
        m = own if own.is_file() else Path(args.outside_map[i])
        case = file_case(m, folder / "truth.yaml", folder / "hidden.yaml")
        case.name = folder.name
        results[folder.name] = evaluate_cases([case], args.model, config=config, label=folder.name)
    out = Path(args.results)
    out.mkdir(parents=True, exist_ok=True)
    test_layers = _layers(args.model, config, cases_by["test"]) if "test" in cases_by else None
    limits = _border_limits(test_layers) if test_layers is not None else None
    slim = {k: {kk: vv for kk, vv in v.items() if kk != "per_case"} for k, v in results.items()}
    for k, v in results.items():
        slim[k]["per_case"] = [
            {
                "name": c["name"],
                "layer_ap": c["layer"]["ap"],
                "occupancy_ap": c["occupancy_only"]["ap"],
            }
            for c in v["per_case"]
        ]
    if limits is not None:
        slim["test"]["border_limits"] = limits
    (out / "model_report.json").write_text(
        json.dumps({"model": args.model, "results": slim}, indent=1) + "\n"
    )
    t = next(iter(results.values()))["threshold"]
    lines = [
        f"# The collision model where it is used ({Path(args.model).name})",
        "",
        f"Learned layer of `{Path(args.config).name}` (lethal above {t:.2f}). AP in percent over "
        "the valid cells; precision, recall and hidden-cell recall at the lethal threshold "
        "(precision with a one-cell tolerance in brackets); the same recall on the hidden "
        "cells of objects the laser sees some part of (a table top over its legs; not a low "
        "bed or a frameless glass partition, of which the map shows nothing), with the share "
        "of the hidden cells on objects it sees nothing of (procedural worlds only); ECE of "
        "the learned layer's score; "
        "reachable floor the laser map / learned / oracle costmaps forbid the robot's centre.",
        "",
        "| maps | AP occupancy | AP network | AP layer | gain | precision | recall "
        "| hidden recall | on seen objects (unseen share) | ECE | floor forbidden % |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    for name, r in results.items():
        label = f"{name} split ({r['cases']} worlds)" if name in args.splits else f"outside: {name}"
        lines += _row(label, r)
    worst = []
    for name, r in results.items():
        for c in r["per_case"]:
            worst.append((c["layer"]["ap"] - c["occupancy_only"]["ap"], f"{name}/{c['name']}"))
    worst.sort()
    lines += [
        "",
        "Smallest per-map gains of the learned layer over occupancy only (AP points): "
        + ", ".join(f"{n} {100 * g:+.1f}" for g, n in worst[:5]),
    ]
    if limits is not None:
        lines += [
            "",
            "What bounds the hidden-cell recall (test split; hidden collision cells of objects "
            "the laser sees some part of): the network's own output exceeds 0.5 at "
            f"{100 * limits['hidden_raw_above_half']:.0f} % of them, and somewhere within one "
            f"cell of {100 * limits['hidden_raw_above_half_within_one_cell']:.0f} %; yet of the "
            "map's free cells where it exceeds 0.97, only "
            f"{100 * limits['collision_share_raw_above_0.97']:.0f} % are collision cells and "
            f"{100 * limits['within_one_cell_share_raw_above_0.97']:.0f} % lie within one cell "
            "of one: the network finds the borders to within a cell, so no calibrated score of "
            "a single cell passes 0.5 with confidence.",
        ]
    lines += [
        "",
        "command: `"
        + shlex.join(["python", "experiments/model_report.py", *sys.argv[1:]])
        + "`"
        + (
            " (the outside folders are made by `experiments/outside_check.py`, see its docstring)"
            if args.outside
            else ""
        ),
    ]
    (out / "model_report.md").write_text("\n".join(lines) + "\n")
    if test_layers is not None:
        _reliability(test_layers, out / "reliability.png")
    print("\n".join(lines))


def _layers(model: str, config, cases) -> list[tuple]:
    """(case, network probabilities, learned-layer scores) of each case, the model run as
    ``config``'s learned layer (the segmentation comes from the cache evaluate_cases filled)."""
    from navstack.config import build_costmap
    from navstack.layers.learned import LearnedLayer
    from sims.evaluation import learned_config

    cfg = learned_config(model, config)
    out = []
    for case in cases:
        lc = build_costmap(cfg, case.grid)
        layer = next(la for la in lc.layers if isinstance(la, LearnedLayer))
        out.append((case, layer.probabilities, layer.scores))
    return out


def _border_limits(layers: list[tuple]) -> dict[str, float]:
    """How the network's raw output sits on the hidden borders of seen objects, and how often
    its most confident free-map cells are collision cells (the label noise at borders)."""
    import scipy.ndimage as ndi

    from navstack.grid import OCCUPIED

    eight = np.ones((3, 3), dtype=bool)
    hid = above = near = top = top_hit = top_near = 0
    for case, probabilities, _ in layers:
        raw = np.nan_to_num(probabilities, nan=0.0)
        collision = case.truth == COLLISION
        border = collision & case.hidden
        if case.unseen is not None:
            border &= ~case.unseen
        hid += int(border.sum())
        above += int((border & (raw > 0.5)).sum())
        near += int((border & ndi.binary_dilation(raw > 0.5, structure=eight)).sum())
        sure = (raw > 0.97) & (case.truth != IGNORE) & (case.grid.trinary() != OCCUPIED)
        top += int(sure.sum())
        top_hit += int((sure & collision).sum())
        top_near += int((sure & ndi.binary_dilation(collision, structure=eight)).sum())
    return {
        "hidden_raw_above_half": above / max(hid, 1),
        "hidden_raw_above_half_within_one_cell": near / max(hid, 1),
        "collision_share_raw_above_0.97": top_hit / max(top, 1),
        "within_one_cell_share_raw_above_0.97": top_near / max(top, 1),
    }


def _reliability(layers: list[tuple], path: Path) -> None:
    """The learned layer's score on the test split: collision rate per score bin."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ys, ss, rs = [], [], []
    for case, probabilities, scores in layers:
        valid = case.truth != IGNORE
        ys.append(case.truth[valid] == COLLISION)
        ss.append(np.nan_to_num(scores[valid], nan=0.5))
        rs.append(np.nan_to_num(probabilities[valid], nan=0.5))
    y = np.concatenate(ys)
    fig, ax = plt.subplots(figsize=(5, 5))
    ax.plot([0, 1], [0, 1], ":", color="grey")
    for s, label in ((np.concatenate(rs), "network"), (np.concatenate(ss), "learned layer")):
        mean, rate, count = reliability(s, y, bins=15)
        ok = count > 0
        ax.plot(mean[ok], rate[ok], "o-", label=label)
    ax.set_xlabel("score")
    ax.set_ylabel("collision rate")
    ax.set_title("reliability on the test split")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=90)


if __name__ == "__main__":
    main()

"""What the paper-reproduction experiments share: cached datasets and models, test maps,
the network's map scores, a bf16 probe, and result writing.

Datasets and checkpoints are cached under a work folder (``out/experiments`` by default)
in directories named by a hash of the settings that made them, so a rerun computes only what
is missing and two experiments with the same settings share one model (Table I's dilated FCN
is Fig. 8's simulation-trained start).
"""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "experiments" / "results"
WORK = ROOT / "out" / "experiments"


def key(**settings) -> str:
    """A short stable name for a set of JSON-able settings."""
    return hashlib.sha256(json.dumps(settings, sort_keys=True).encode()).hexdigest()[:10]


@dataclass(frozen=True)
class Scale:
    """How much data and training one experiment uses (the paper's scale does not fit a
    2-core machine in an hour; every result file records the scale it ran at)."""

    per_category: int = 14
    examples: int = 200_000
    epochs: int = 2
    approach_free: int = 2
    seed: int = 0

    def describe(self) -> str:
        return (
            f"{5 * self.per_category} training worlds ({self.per_category} per category), "
            f"{self.examples:,} examples, {self.epochs} epoch(s)"
        )


#: The tiny scale of the CI smoke runs (seconds).
SMOKE = Scale(per_category=1, examples=1500, epochs=1)


def probe_bf16() -> bool:
    """True when bf16 autocast trains faster than fp32 on this CPU, timed here and now."""
    from navstack.learning.training import bf16_trains_faster

    return bf16_trains_faster()


def collected(
    work: Path,
    split: str,
    examples: int,
    *,
    worlds=None,
    seed: int = 0,
    approach_free: int = 2,
    label: str = "",
):
    """The dataset of ``examples`` examples collected in ``worlds`` (the split's own by
    default), collected on first use and loaded from the cache after."""
    from navstack.learning.dataset import load_dataset
    from sims.collection import collect
    from sims.driving import CollectionParams

    pairs = None if worlds is None else [[c, int(s)] for c, s in worlds]
    name = f"data_{label or split}_{key(split=split, n=examples, w=pairs, s=seed, a=approach_free)}"
    out = work / name
    if not (out / "manifest.json").exists():
        collect(
            split,
            out,
            examples,
            seed=seed,
            overwrite=True,
            worlds=worlds,
            params=CollectionParams(approach_free=approach_free),
            workers=2,
            progress=False,
        )
    return load_dataset(out)


def trained(work: Path, dataset, dataset_key: str, params, *, label: str = ""):
    """(model, config, directory) of a network trained on ``dataset`` with ``params``
    (``TrainParams``), trained on first use; ``dataset_key`` names the dataset in the cache."""
    from navstack.learning.checkpoint import load_checkpoint
    from navstack.learning.training import train_to_directory

    settings = {k: v for k, v in asdict(params).items() if k not in ("threads", "bf16")}
    out = work / f"model_{label}_{key(data=dataset_key, **settings)}"
    if not (out / "model.pkl").exists():
        train_to_directory(dataset, out, params=params, progress=False, calibrate=False)
    model, cfg = load_checkpoint(out)
    return model, cfg, out


def training_set(work: Path, scale: Scale):
    """(dataset, its cache key) of the training split at ``scale``."""
    from sims.worlds import split_worlds

    worlds = split_worlds("train", scale.per_category)
    data = collected(
        work,
        "train",
        scale.examples,
        worlds=worlds,
        seed=scale.seed,
        approach_free=scale.approach_free,
    )
    return data, key(
        train=scale.per_category, n=scale.examples, s=scale.seed, a=scale.approach_free
    )


def base_model(
    work: Path,
    scale: Scale,
    model_type: str = "dilated_fcn_lenet",
    input_size: int = 60,
    bf16: bool | None = None,
):
    """(model, config, directory) of ``model_type`` trained on the training split at
    ``scale`` with the paper's loss and schedule (fixed epochs, no early stopping)."""
    from navstack.learning.training import TrainParams

    data, data_key = training_set(work, scale)
    params = TrainParams(
        model_type=model_type,
        input_size=input_size,
        epochs=scale.epochs,
        seed=scale.seed,
        bf16=probe_bf16() if bf16 is None else bf16,
    )
    return trained(work, data, data_key, params, label=model_type)


def split_cases(split: str, limit: int | None = None) -> list:
    """[(map, truth labels)] of a split's worlds, mapped as ``navstack world`` does."""
    from sims.evaluation import world_case
    from sims.worlds import generate_world, split_worlds

    pairs = split_worlds(split)[:limit]
    return [(c.grid, c.truth) for c in (world_case(generate_world(k, s)) for k, s in pairs)]


def trained_before(out: Path, want: dict, *, retrain: bool = False):
    """The config of the checkpoint in ``out`` when its config holds every ``want`` setting
    (so it need not be trained again), else None (also with ``retrain``)."""
    from navstack.learning.checkpoint import load_checkpoint

    if retrain or not (out / "model.pkl").exists():
        return None
    _, have = load_checkpoint(out)
    return None if any(have.extra.get(k) != v for k, v in want.items()) else have


def save_calibrated(out: Path, student, resolution: float, history, extra: dict, *, smoke: bool):
    """Calibrate ``student`` on the validation split's maps (two with ``smoke``) and write it
    to ``out`` with ``extra`` in its config (and the cross-fitted calibration errors) and its
    training log (distill_log.json)."""
    from navstack.learning.checkpoint import ModelConfig, save_checkpoint
    from navstack.learning.training import calibrate_on

    val = split_cases("val", 2 if smoke else None)
    calibration, errors = calibrate_on(student, resolution, val, fitted_on="validation maps")
    config = ModelConfig.of_model(
        student,
        resolution=resolution,
        calibration=calibration,
        **extra,
        calibration_ece_cross_fit=errors,
    )
    save_checkpoint(out, student, config)
    (out / "distill_log.json").write_text(json.dumps(history, indent=1) + "\n")


def occupancy_metrics(cases) -> dict[str, float]:
    """Precision and recall at 0.5 and AP of the occupancy value as the score."""
    from navstack.learning.metrics import COLLISION, IGNORE, average_precision, precision_recall_at

    y = np.concatenate([(t[t != IGNORE] == COLLISION) for _, t in cases]).astype(np.int64)
    s = np.concatenate([g.trinary()[t != IGNORE] for g, t in cases])
    p, r = precision_recall_at(y, s, 0.5)
    return {"precision": p, "recall": r, "ap": average_precision(y, s)}


def network_metrics(model, resolution: float, cases) -> dict[str, float]:
    """The network's own probability (8 orientations, max) as the score, pooled over the
    valid cells of ``cases``: precision and recall at 0.5 (the paper's rule) and AP."""
    from navstack.learning.metrics import average_precision, precision_recall_at
    from navstack.learning.scoring import valid_cells

    y, raw, _, _ = valid_cells(model, resolution, cases)
    s = np.where(np.isnan(raw), 0.5, raw)
    p, r = precision_recall_at(y, s, 0.5)
    return {"precision": p, "recall": r, "ap": average_precision(y, s)}


def map_seconds(model, crop: np.ndarray, repeats: int) -> float:
    """Median seconds to segment ``crop`` at 8 orientations (fp32), after one warm-up."""
    import torch

    from navstack.learning.segmentation import segment

    segment(model, crop[:64, :64] if min(crop.shape) > 64 else crop, orientations=8)
    times = []
    with torch.inference_mode():
        for _ in range(repeats):
            t0 = time.perf_counter()
            segment(model, crop, orientations=8)
            times.append(time.perf_counter() - t0)
    return float(np.median(times))


def write_results(results: Path, stem: str, doc: dict, lines: list[str]) -> None:
    """``stem``.json (the numbers), ``stem``.md (the table) and, when ``doc["rows"]`` is a
    list of flat records, ``stem``.csv under ``results``."""
    import csv

    results.mkdir(parents=True, exist_ok=True)
    (results / f"{stem}.json").write_text(json.dumps(doc, indent=1) + "\n")
    (results / f"{stem}.md").write_text("\n".join(lines) + "\n")
    rows = doc.get("rows")
    if isinstance(rows, list) and rows and all(isinstance(r, dict) for r in rows):
        keys = list(dict.fromkeys(k for r in rows for k in r))
        with open(results / f"{stem}.csv", "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=keys)
            w.writeheader()
            for r in rows:
                w.writerow(
                    {k: json.dumps(v) if isinstance(v, (list, dict)) else v for k, v in r.items()}
                )


def pct(v: float | None) -> str:
    return "–" if v is None else f"{100 * v:.1f}"

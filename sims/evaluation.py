"""Segmentation quality on a world split: the paper's Table I for our worlds.

Each world's map is explored as the collection does (``explore_world(seed=world.seed)``), its
ground truth comes from the true footprints, and every valid cell (ground truth not IGNORE)
of every world is pooled: pixel-wise precision and recall at 0.5 and average precision, for
the model and for "occupancy only" (the map's trinary value as the collision score).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from navstack.learning.metrics import average_precision, precision_recall_at
from navstack.learning.segmentation import segment_map
from sims.ground_truth import IGNORE, collision_labels
from sims.mapping import explore_world
from sims.worlds import generate_world, split_worlds


@dataclass
class MethodScores:
    precision: float
    recall: float
    ap: float

    def as_dict(self) -> dict[str, float]:
        return {"precision": self.precision, "recall": self.recall, "ap": self.ap}


def _scores(labels: np.ndarray, scores: np.ndarray) -> MethodScores:
    p, r = precision_recall_at(labels, scores, 0.5)
    return MethodScores(p, r, average_precision(labels, scores))


def valid_cells(probabilities: np.ndarray, gt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(labels, scores) of the cells with a ground-truth label; unknown (NaN) scores 0.5."""
    valid = gt != IGNORE
    labels = (gt[valid] == 1).astype(np.int64)
    return labels, np.where(np.isnan(probabilities), 0.5, probabilities)[valid]


def score_map(probabilities: np.ndarray, gt: np.ndarray) -> dict[str, float]:
    """Precision and recall at 0.5 and AP of one (rows, cols) probability map."""
    return _scores(*valid_cells(probabilities, gt)).as_dict()


def evaluate_split(
    model,
    split: str,
    *,
    resolution: float = 0.05,
    orientations: int = 8,
    worlds: list[tuple[str, int]] | None = None,
    dtype: str = "float32",
    progress: bool = True,
) -> dict:
    """Pooled metrics of ``model`` and of occupancy only over the worlds of ``split``."""
    from tqdm import tqdm

    pairs = worlds if worlds is not None else split_worlds(split)
    all_labels, model_scores, occ_scores, per_world = [], [], [], []
    seg_time = 0.0
    for cat, seed in tqdm(pairs, desc=f"evaluate {split}", unit="world", disable=not progress):
        world = generate_world(cat, seed)
        grid = explore_world(world, seed=world.seed, resolution=resolution)
        gt = collision_labels(world, grid.info)
        t0 = time.perf_counter()
        seg = segment_map(grid, model, resolution, orientations=orientations, dtype=dtype)
        seg_time += time.perf_counter() - t0
        y, prob = valid_cells(seg.data, gt)
        occ = grid.trinary()[gt != IGNORE]
        all_labels.append(y)
        model_scores.append(prob)
        occ_scores.append(occ)
        per_world.append(
            {
                "world": world.name,
                "model": _scores(y, prob).as_dict(),
                "occupancy_only": _scores(y, occ).as_dict(),
            }
        )
    y = np.concatenate(all_labels)
    return {
        "split": split,
        "worlds": len(pairs),
        "valid_cells": int(y.size),
        "collision_cells": int(y.sum()),
        "model": _scores(y, np.concatenate(model_scores)).as_dict(),
        "occupancy_only": _scores(y, np.concatenate(occ_scores)).as_dict(),
        "segmentation_s": seg_time,
        "per_world": per_world,
    }


def format_scores(result: dict) -> str:
    """Table I style: precision, recall and AP in percent, model against occupancy only."""
    rows = [f"{'':22} {'prec.':>7} {'recall':>7} {'AP':>7}"]
    for key, label in (("occupancy_only", "occupancy only"), ("model", "model")):
        s = result[key]
        rows.append(
            f"{label:22} {100 * s['precision']:7.2f} {100 * s['recall']:7.2f} {100 * s['ap']:7.2f}"
        )
    m, o = result["model"], result["occupancy_only"]
    rows.append(
        f"model - occupancy only: recall {100 * (m['recall'] - o['recall']):+.1f} points, "
        f"AP {100 * (m['ap'] - o['ap']):+.1f} points ({result['worlds']} {result['split']} "
        f"worlds, {result['valid_cells']} valid cells)"
    )
    return "\n".join(rows)

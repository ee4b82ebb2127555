"""Segmentation metrics of the paper's Table I: precision, recall and average precision.

Values are fractions in [0, 1] (the paper prints percent). ``average_precision`` follows
scikit-learn's ``average_precision_score`` exactly: the step-wise sum over the distinct score
thresholds t_1 > t_2 > ... of ``(R_n - R_{n-1}) * P_n`` with R_0 = 0, where P_n and R_n are
the precision and recall of predicting "collision" for ``score >= t_n`` (no interpolation).
A cell counts as predicted collision for precision/recall when its probability is strictly
larger than 0.5, as in the paper.
"""

from __future__ import annotations

import numpy as np

from navstack.grid import GridInfo, OccupancyGrid

#: Ground-truth collision map labels (DESIGN.md 4).
COLLISION = 1
FREE = 0
IGNORE = -1

#: Score of a cell that is unknown in the map (the paper's occupancy-only baseline scores a
#: cell by its occupancy value, and an unknown cell's occupancy is 0.5).
UNKNOWN_SCORE = 0.5


def _binary(labels: np.ndarray, scores: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    y = np.asarray(labels).ravel()
    s = np.asarray(scores, dtype=np.float64).ravel()
    if y.shape != s.shape:
        raise ValueError(f"labels and scores differ in size: {y.size} vs {s.size}")
    if y.size and not np.all((y == 0) | (y == 1)):
        raise ValueError("labels must be 0 (free) or 1 (collision)")
    if np.isnan(s).any():
        raise ValueError("scores must not be NaN")
    return y.astype(bool), s


def precision_recall_curve(
    labels: np.ndarray, scores: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(precision, recall, thresholds) at each distinct score, thresholds decreasing.

    Entry n is the precision and recall of predicting collision for ``score >= thresholds[n]``
    (scikit-learn's curve in the opposite order and without its appended (1, 0) end point).
    """
    y, s = _binary(labels, scores)
    order = np.argsort(-s, kind="stable")
    s, y = s[order], y[order]
    # last index of each run of equal scores
    last = np.r_[np.flatnonzero(np.diff(s)), s.size - 1] if s.size else np.zeros(0, np.int64)
    tps = np.cumsum(y)[last].astype(np.float64)
    fps = (last + 1) - tps
    precision = tps / (tps + fps)
    with np.errstate(invalid="ignore", divide="ignore"):
        recall = tps / tps[-1] if tps.size and tps[-1] > 0 else np.full_like(tps, np.nan)
    return precision, recall, s[last]


def average_precision(labels: np.ndarray, scores: np.ndarray) -> float:
    """Average precision of ``scores`` for binary ``labels`` (1 = collision), as
    ``sklearn.metrics.average_precision_score``; NaN when there is no positive label
    (scikit-learn warns and returns 0 there)."""
    precision, recall, _ = precision_recall_curve(labels, scores)
    if recall.size == 0 or np.isnan(recall[-1]):
        return float("nan")
    return float(np.sum(np.diff(recall, prepend=0.0) * precision))


def precision_recall_at(
    labels: np.ndarray, scores: np.ndarray, threshold: float = 0.5
) -> tuple[float, float]:
    """(precision, recall) of predicting collision where ``score > threshold``; a ratio with
    a zero denominator is 0 (scikit-learn's ``zero_division`` default result)."""
    y, s = _binary(labels, scores)
    pred = s > threshold
    tp = float(np.count_nonzero(pred & y))
    n_pred, n_pos = float(np.count_nonzero(pred)), float(np.count_nonzero(y))
    return (tp / n_pred if n_pred else 0.0, tp / n_pos if n_pos else 0.0)


def evaluate_map(
    prob: np.ndarray, gt: np.ndarray, *, threshold: float = 0.5
) -> dict[str, float | int]:
    """Pixel-wise metrics of a (rows, cols) collision probability map against (rows, cols)
    int8 ground truth (COLLISION 1, FREE 0, IGNORE -1).

    Only cells with ``gt != IGNORE`` count. A NaN probability (a cell unknown in the map,
    which no method predicts) scores 0.5, the occupancy-only baseline's value for unknown:
    it ranks between free and occupied for AP and is not a collision at the 0.5 threshold.
    The occupancy-only baseline is ``evaluate_map(grid.data, gt)``. Returns precision,
    recall, ap (fractions), n_valid and n_positive.
    """
    p = np.asarray(prob, dtype=np.float64)
    g = np.asarray(gt)
    if p.shape != g.shape:
        raise ValueError(f"prob shape {p.shape} != ground truth shape {g.shape}")
    if not np.all((g == COLLISION) | (g == FREE) | (g == IGNORE)):
        raise ValueError("ground truth must hold COLLISION 1, FREE 0 or IGNORE -1 only")
    valid = g != IGNORE
    labels = (g[valid] == COLLISION).astype(np.int8)
    scores = np.where(np.isnan(p[valid]), UNKNOWN_SCORE, p[valid])
    precision, recall = precision_recall_at(labels, scores, threshold)
    return {
        "precision": precision,
        "recall": recall,
        "ap": average_precision(labels, scores),
        "n_valid": int(valid.sum()),
        "n_positive": int(labels.sum()),
    }


def truth_to_grid(labels: np.ndarray, info: GridInfo) -> OccupancyGrid:
    """Ground-truth labels as a ROS-savable map: COLLISION occupied, FREE free, IGNORE
    unknown (``collision.yaml`` of ``navstack world`` and of collected datasets)."""
    data = np.full(info.shape, np.nan, dtype=np.float32)
    data[labels == FREE] = 0.0
    data[labels == COLLISION] = 1.0
    return OccupancyGrid(info=info, data=data, meta={"kind": "ground_truth_collision"})


def grid_to_truth(grid: OccupancyGrid) -> np.ndarray:
    """(rows, cols) int8 labels of a loaded ground-truth map (inverse of truth_to_grid)."""
    out = np.full(grid.info.shape, IGNORE, dtype=np.int8)
    out[grid.free] = FREE
    out[grid.occupied] = COLLISION
    return out

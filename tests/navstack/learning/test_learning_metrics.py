"""Precision, recall and average precision as scikit-learn defines them; map evaluation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from navstack.learning.metrics import (
    COLLISION,
    FREE,
    IGNORE,
    average_precision,
    evaluate_map,
    precision_recall_at,
)


def _brute_force_ap(labels: np.ndarray, scores: np.ndarray) -> float:
    """sum_n (R_n - R_{n-1}) P_n over distinct thresholds, by thresholding at each one."""
    y = np.asarray(labels, dtype=bool)
    ap, prev_recall = 0.0, 0.0
    for t in sorted(set(np.asarray(scores).tolist()), reverse=True):
        pred = np.asarray(scores) >= t
        tp = np.sum(pred & y)
        precision, recall = tp / np.sum(pred), tp / np.sum(y)
        ap += (recall - prev_recall) * precision
        prev_recall = recall
    return float(ap)


def test_average_precision_of_the_scikit_learn_documentation_example():
    # sklearn.metrics.average_precision_score docs: 0.83...
    assert average_precision([0, 0, 1, 1], [0.1, 0.4, 0.35, 0.8]) == pytest.approx(5 / 6)


def test_average_precision_with_tied_scores_steps_once_per_distinct_threshold():
    # thresholds 0.9: P 1/2 R 1/3; 0.5: P 3/5 R 1; 0.1: P 3/6 R 1
    labels = [1, 0, 1, 1, 0, 0]
    scores = [0.9, 0.9, 0.5, 0.5, 0.5, 0.1]
    assert average_precision(labels, scores) == pytest.approx(1 / 3 * 1 / 2 + 2 / 3 * 3 / 5)


def test_average_precision_equals_a_brute_force_implementation():
    rng = np.random.default_rng(0)
    for _ in range(20):
        n = int(rng.integers(5, 60))
        labels = rng.integers(0, 2, n)
        labels[0] = 1
        scores = np.round(rng.random(n), 1)  # many ties
        assert average_precision(labels, scores) == pytest.approx(_brute_force_ap(labels, scores))


def test_average_precision_is_one_for_a_perfect_ranking_and_nan_without_positives():
    assert average_precision([0, 1, 1], [0.2, 0.7, 0.9]) == pytest.approx(1.0)
    assert math.isnan(average_precision([0, 0], [0.3, 0.6]))


def test_average_precision_depends_only_on_the_ranking():
    rng = np.random.default_rng(1)
    labels = rng.integers(0, 2, 40)
    scores = rng.random(40)
    assert average_precision(labels, scores) == pytest.approx(
        average_precision(labels, np.exp(3 * scores))
    )


def test_precision_and_recall_count_a_collision_strictly_above_the_threshold():
    labels = [1, 1, 0, 1, 0]
    scores = [0.9, 0.5, 0.6, 0.2, 0.1]  # predicted: 0.9 and 0.6
    assert precision_recall_at(labels, scores, 0.5) == (0.5, 1 / 3)


def test_precision_without_predicted_collisions_is_zero():
    assert precision_recall_at([1, 0], [0.1, 0.2]) == (0.0, 0.0)


def test_nan_scores_and_non_binary_labels_are_value_errors():
    with pytest.raises(ValueError, match="NaN"):
        average_precision([0, 1], [0.1, np.nan])
    with pytest.raises(ValueError, match="labels"):
        average_precision([0, 2], [0.1, 0.2])


def test_evaluate_map_ignores_ignore_cells_and_scores_unknown_cells_as_one_half():
    gt = np.array([[COLLISION, FREE, IGNORE], [COLLISION, FREE, FREE]], dtype=np.int8)
    prob = np.array([[0.9, 0.2, 0.99], [np.nan, np.nan, 0.7]], dtype=np.float32)
    out = evaluate_map(prob, gt)
    labels = [1, 0, 1, 0, 0]
    scores = [0.9, 0.2, 0.5, 0.5, 0.7]
    assert out["n_valid"] == 5 and out["n_positive"] == 2
    assert (out["precision"], out["recall"]) == precision_recall_at(labels, scores)
    assert out["ap"] == pytest.approx(average_precision(labels, scores))


def test_occupancy_only_baseline_is_the_occupancy_map_as_scores():
    gt = np.array([[COLLISION, COLLISION, FREE, FREE]], dtype=np.int8)
    occupancy = np.array([[1.0, np.nan, 0.0, 0.0]], dtype=np.float32)
    out = evaluate_map(occupancy, gt)
    assert (out["precision"], out["recall"]) == (1.0, 0.5)
    assert out["ap"] == pytest.approx(1.0)  # ranking 1.0 > 0.5 > 0 is perfect


def test_evaluate_map_rejects_mismatched_shapes_and_unknown_labels():
    with pytest.raises(ValueError, match="shape"):
        evaluate_map(np.zeros((2, 2)), np.zeros((2, 3), np.int8))
    with pytest.raises(ValueError, match="ground truth"):
        evaluate_map(np.zeros((1, 2)), np.array([[0, 3]], np.int8))

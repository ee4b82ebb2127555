"""The learned layer's score of a map cell: the network's calibrated output fused with the map.

One function for every consumer (the learned costmap layer, ``navstack segment``,
``navstack evaluate``), so what is measured is what the robot plans on:

1. the network's collision probability (segmentation at K orientations, per-cell max);
2. calibrated by the checkpoint's :class:`~navstack.learning.calibration.Calibration`, when it
   has one, so that the score is the collision rate of such cells on held-out maps;
3. fused with the laser map: a cell the map shows occupied scores at least
   :data:`OCCUPIED_FLOOR` and so outranks every prediction (the laser saw something there;
   predictions are capped below it); among themselves occupied cells are ordered by the
   network's own output, which knows a wall from a cell of laser noise in front of it. A cell
   unknown in the map stays NaN.
"""

from __future__ import annotations

import numpy as np

from navstack.grid import OCCUPIED, OccupancyGrid
from navstack.learning.calibration import Calibration

#: The lowest score of a cell the map shows occupied; every prediction scores below it.
OCCUPIED_FLOOR = 0.99


def fuse(
    probabilities: np.ndarray, trinary: np.ndarray, network: np.ndarray | None = None
) -> np.ndarray:
    """(rows, cols) float32 scores: ``probabilities`` (capped below :data:`OCCUPIED_FLOOR`)
    where the map is not occupied, NaN where they are NaN (unknown); where the map is
    occupied, ``OCCUPIED_FLOOR`` plus the rest of the way to 1 in proportion to ``network``
    (the network's own output; ``probabilities`` when None)."""
    p = np.asarray(probabilities, dtype=np.float32)
    out = np.minimum(p, np.float32(OCCUPIED_FLOOR - 1e-6))
    occ = np.asarray(trinary) == OCCUPIED
    net = p if network is None else np.asarray(network, dtype=np.float32)
    order = np.clip(np.nan_to_num(net[occ], nan=1.0), 0.0, 1.0)
    out[occ] = OCCUPIED_FLOOR + (1.0 - OCCUPIED_FLOOR) * order
    return out.astype(np.float32)


def layer_scores(
    probabilities: np.ndarray,
    trinary: np.ndarray,
    calibration: Calibration | None = None,
) -> np.ndarray:
    """Steps 2 and 3 on raw per-cell network probabilities (NaN = unknown)."""
    p = probabilities if calibration is None else calibration.apply(probabilities)
    return fuse(p, trinary, network=probabilities)


def score_map(
    grid: OccupancyGrid,
    model,
    model_resolution: float = 0.05,
    *,
    calibration: Calibration | None = None,
    orientations: int = 8,
    dtype: str = "float32",
    raw: bool = False,
    disk: bool = False,
) -> np.ndarray:
    """(rows, cols) float32 learned-layer scores of ``grid`` (the network's own with ``raw``),
    from the segmentation cache (:mod:`~navstack.learning.segcache`; ``disk``: also beside
    the map's file)."""
    from navstack.learning.segcache import segment_cached

    probs = segment_cached(
        grid, model, model_resolution, orientations=orientations, dtype=dtype, disk=disk
    )
    if raw:
        return probs.astype(np.float32)
    return layer_scores(probs, grid.trinary(), calibration)


def valid_cells(
    model,
    model_resolution: float,
    cases,
    *,
    orientations: int = 8,
    dtype: str = "float32",
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Pooled over ``cases`` ((map, truth labels) pairs), at the cells with a label:
    (labels 0/1, raw network probabilities (NaN = unknown), map trinary, case index)."""
    from navstack.learning.metrics import COLLISION, IGNORE
    from navstack.learning.segmentation import segment_map

    ys, raws, tris, which = [], [], [], []
    for i, (grid, truth) in enumerate(cases):
        valid = truth != IGNORE
        probs = segment_map(
            grid, model, model_resolution, orientations=orientations, dtype=dtype
        ).data
        ys.append((truth[valid] == COLLISION).astype(np.int64))
        raws.append(probs[valid])
        tris.append(grid.trinary()[valid])
        which.append(np.full(int(valid.sum()), i, dtype=np.int64))
    cat = np.concatenate
    return cat(ys), cat(raws), cat(tris), cat(which)


def fitting_cells(raw: np.ndarray, trinary: np.ndarray) -> np.ndarray:
    """(N,) bool: the cells a calibration learns from: known and not occupied in the map
    (occupied cells score 1 whatever the network says)."""
    return ~np.isnan(raw) & (trinary != OCCUPIED)


def fit_calibration(
    labels: np.ndarray,
    raw: np.ndarray,
    trinary: np.ndarray,
    groups: np.ndarray,
    *,
    fitted_on: str = "",
) -> tuple[Calibration, dict[str, float]]:
    """The calibration of the network's output on held-out maps, and why it was chosen.

    Isotonic and temperature calibration are each fitted on half of the maps (``groups``)
    and scored (expected calibration error of the layer score) on the other half, both ways;
    the method with the lower mean error is then fitted on all of them.
    """
    from navstack.learning.calibration import (
        expected_calibration_error,
        fit_isotonic,
        fit_temperature,
    )

    use = fitting_cells(raw, trinary)
    ids = np.unique(groups)
    halves = [np.isin(groups, ids[0::2]), np.isin(groups, ids[1::2])]
    fitters = {"isotonic": fit_isotonic, "temperature": fit_temperature}
    errors: dict[str, float] = {}
    for name, fit in fitters.items():
        errs = []
        for a, b in (halves, halves[::-1]):
            if not (use & a).any() or not b.any():
                continue
            cal = fit(raw[use & a], labels[use & a])
            score = layer_scores(raw[b], trinary[b], cal)
            score = np.where(np.isnan(score), 0.5, score)
            errs.append(expected_calibration_error(score, labels[b]))
        errors[name] = float(np.mean(errs)) if errs else float("inf")
    best = min(errors, key=errors.get)
    return fitters[best](raw[use], labels[use], fitted_on=fitted_on), errors


__all__ = ["fit_calibration", "fitting_cells", "fuse", "layer_scores", "score_map", "valid_cells"]

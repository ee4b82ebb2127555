"""Calibrated collision probabilities: a threshold on the learned layer's score means what it says.

The network is trained on balanced-ish patches with a weighted loss, so its softmax output is
a ranking, not a probability of collision at a map cell. A :class:`Calibration` is a monotone
map from that output to the frequency of collision observed on held-out maps: isotonic
regression (pool adjacent violators) or a temperature on the logit, fitted on the validation
split's cells and stored in the checkpoint's ``config.yml``. Monotone maps keep the ranking,
so AP does not change; the expected calibration error (:func:`expected_calibration_error`)
says how well a threshold now matches the collision rate above it. No torch here.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from navstack.errors import ConfigError

#: Probabilities are kept this far from 0 and 1 before taking logits.
_EPS = 1e-6
#: An isotonic fit is stored with at most this many knots (interpolated in between).
MAX_KNOTS = 256


@dataclass(frozen=True)
class Calibration:
    """Maps raw collision probabilities to calibrated ones; NaN (unknown) stays NaN.

    ``isotonic``: piecewise-linear through the knots ``(x, y)``, ``x`` increasing, ``y``
    non-decreasing, clamped outside; ``temperature``: ``sigmoid(logit(p) / temperature)``.
    """

    method: Literal["isotonic", "temperature"]
    x: tuple[float, ...] = ()
    y: tuple[float, ...] = ()
    temperature: float = 1.0
    #: Where it was fitted (kept for the model card).
    fitted_on: str = ""

    def __post_init__(self) -> None:
        if self.method == "isotonic":
            x, y = np.asarray(self.x, dtype=np.float64), np.asarray(self.y, dtype=np.float64)
            if len(x) < 1 or len(x) != len(y):
                raise ConfigError("calibration: isotonic needs equally many x and y knots")
            if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
                raise ConfigError("calibration: knots must be finite")
            if np.any(np.diff(x) <= 0) or np.any(np.diff(y) < 0):
                raise ConfigError("calibration: x must increase and y must not decrease")
            if y.min() < 0 or y.max() > 1:
                raise ConfigError("calibration: y must lie in [0, 1]")
        elif self.method == "temperature":
            if not (math.isfinite(self.temperature) and self.temperature > 0):
                raise ConfigError(f"calibration: temperature must be > 0, got {self.temperature!r}")
        else:
            raise ConfigError(
                f"calibration: method must be 'isotonic' or 'temperature', got {self.method!r}"
            )

    def apply(self, p: np.ndarray) -> np.ndarray:
        """Calibrated probabilities of raw ones (any shape; float32 out, NaN kept)."""
        p = np.asarray(p, dtype=np.float64)
        if self.method == "isotonic":
            out = np.interp(p, self.x, self.y)
        else:
            q = np.clip(p, _EPS, 1.0 - _EPS)
            out = 1.0 / (1.0 + np.exp(-np.log(q / (1.0 - q)) / self.temperature))
        return np.where(np.isnan(p), np.nan, out).astype(np.float32)

    def to_dict(self) -> dict[str, Any]:
        """Plain data for config.yml."""
        d: dict[str, Any] = {"method": self.method, "fitted_on": self.fitted_on}
        if self.method == "isotonic":
            d["x"] = [float(v) for v in self.x]
            d["y"] = [float(v) for v in self.y]
        else:
            d["temperature"] = float(self.temperature)
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Calibration:
        """Inverse of :meth:`to_dict`; ConfigError on a malformed entry."""
        if not isinstance(d, Mapping):
            raise ConfigError(f"calibration must be a mapping, got {d!r}")
        unknown = set(d) - {"method", "x", "y", "temperature", "fitted_on"}
        if unknown:
            raise ConfigError(f"calibration: unknown keys {sorted(unknown)}")
        try:
            return cls(
                method=d.get("method", ""),
                x=tuple(float(v) for v in d.get("x", ())),
                y=tuple(float(v) for v in d.get("y", ())),
                temperature=float(d.get("temperature", 1.0)),
                fitted_on=str(d.get("fitted_on", "")),
            )
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"calibration: {exc}") from None


def _pav(values: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Pool adjacent violators: the non-decreasing least-squares fit of ``values``."""
    level: list[float] = []
    weight: list[float] = []
    count: list[int] = []
    for v, w in zip(values.tolist(), weights.tolist(), strict=True):
        level.append(v)
        weight.append(w)
        count.append(1)
        while len(level) > 1 and level[-2] > level[-1]:
            w2 = weight[-2] + weight[-1]
            level[-2] = (level[-2] * weight[-2] + level[-1] * weight[-1]) / w2
            weight[-2] = w2
            count[-2] += count[-1]
            level.pop()
            weight.pop()
            count.pop()
    return np.repeat(level, count)


def fit_isotonic(scores: np.ndarray, labels: np.ndarray, *, fitted_on: str = "") -> Calibration:
    """Isotonic calibration of (N,) raw ``scores`` against (N,) 0/1 ``labels``."""
    s, y = _finite_pairs(scores, labels)
    order = np.argsort(s, kind="stable")
    s, y = s[order], y[order]
    # one point per distinct score (weighted by its count) keeps PAV fast on millions of cells
    uniq, start, counts = np.unique(s, return_index=True, return_counts=True)
    means = np.add.reduceat(y, start) / counts
    fit = _pav(means, counts.astype(np.float64))
    if len(uniq) > MAX_KNOTS:
        # knots at score quantiles, always including both ends and every jump of the fit
        qs = np.unique(
            np.concatenate(
                [
                    np.searchsorted(
                        np.cumsum(counts), np.linspace(0, counts.sum(), MAX_KNOTS)
                    ).clip(0, len(uniq) - 1),
                    [0, len(uniq) - 1],
                ]
            )
        )
        uniq, fit = uniq[qs], fit[qs]
    uniq, fit = thin_knots(uniq, fit)
    return Calibration("isotonic", tuple(uniq.tolist()), tuple(fit.tolist()), fitted_on=fitted_on)


def thin_knots(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The knots of a piecewise-linear function without those inside a flat run (a knot whose
    neighbours have its value): the same function under ``np.interp``, fewer lines in
    config.yml (a third of them for the bundled models' step-shaped isotonic fits)."""
    x, y = np.asarray(x), np.asarray(y)
    keep = np.ones(len(y), dtype=bool)
    if len(y) > 2:
        keep[1:-1] = ~((y[1:-1] == y[:-2]) & (y[1:-1] == y[2:]))
    return x[keep], y[keep]


def fit_temperature(scores: np.ndarray, labels: np.ndarray, *, fitted_on: str = "") -> Calibration:
    """Temperature calibration: the T > 0 minimising the log loss of sigmoid(logit(s) / T)."""
    from scipy.optimize import minimize_scalar

    s, y = _finite_pairs(scores, labels)
    q = np.clip(s, _EPS, 1 - _EPS)
    z = np.log(q / (1 - q))

    def nll(log_t: float) -> float:
        p = np.clip(1 / (1 + np.exp(-z / math.exp(log_t))), _EPS, 1 - _EPS)
        return float(-np.mean(y * np.log(p) + (1 - y) * np.log(1 - p)))

    best = minimize_scalar(nll, bounds=(-4.0, 4.0), method="bounded")
    return Calibration("temperature", temperature=float(math.exp(best.x)), fitted_on=fitted_on)


def _finite_pairs(scores: np.ndarray, labels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    s = np.asarray(scores, dtype=np.float64).ravel()
    y = np.asarray(labels, dtype=np.float64).ravel()
    if s.shape != y.shape:
        raise ValueError(f"scores {s.shape} and labels {y.shape} differ")
    keep = np.isfinite(s)
    if not keep.any():
        raise ValueError("no finite scores to calibrate on")
    return s[keep], y[keep]


def reliability(
    scores: np.ndarray, labels: np.ndarray, bins: int = 15
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(mean score, collision rate, count) per equal-width score bin over [0, 1]."""
    s, y = _finite_pairs(scores, labels)
    idx = np.minimum((s * bins).astype(np.int64), bins - 1)
    count = np.bincount(idx, minlength=bins).astype(np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.bincount(idx, weights=s, minlength=bins) / count
        rate = np.bincount(idx, weights=y, minlength=bins) / count
    return mean, rate, count


def expected_calibration_error(scores: np.ndarray, labels: np.ndarray, bins: int = 15) -> float:
    """ECE: the count-weighted mean |collision rate - mean score| over equal-width bins."""
    mean, rate, count = reliability(scores, labels, bins)
    ok = count > 0
    return float(np.sum(count[ok] * np.abs(rate[ok] - mean[ok])) / count.sum())


__all__ = [
    "Calibration",
    "expected_calibration_error",
    "fit_isotonic",
    "fit_temperature",
    "reliability",
]

"""Distillation: a single-pass student network that answers what the paper's network answers.

The dilated FCN segments a map once per heading (8 passes) and the layer keeps the maximum.
:func:`distill` trains a :class:`~navstack.learning.models.StudentNet` to output that
maximum directly from the unrotated map: the teacher's 8-heading segmentation of every
training map is the target (soft binary cross-entropy on the known cells), random crops are
the inputs, read as segmentation reads them (UNKNOWN beyond the map). The student's output is
calibrated like any network (``navstack.learning.training.calibrate_on``).

The same loop fine-tunes a student (``init``) towards any per-cell targets, e.g. a
simulator's ground-truth collision labels (:func:`label_targets`): supervision the bumper
never gives, of every cell at once.
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F

from navstack.errors import ConfigError
from navstack.grid import OccupancyGrid
from navstack.learning.metrics import COLLISION, FREE
from navstack.learning.models import StudentNet
from navstack.learning.patches import UNKNOWN


@dataclass(frozen=True)
class DistillParams:
    """Distillation settings (Adam with a cosine schedule over ``steps`` batches of crops)."""

    steps: int = 3000
    batch_size: int = 8
    #: Output cells per crop side (the input crop is this + 95).
    crop: int = 64
    lr: float = 2e-3
    seed: int = 0
    bf16: bool = False
    #: The student's six convolution widths (:class:`StudentNet`).
    widths: tuple[int, ...] = StudentNet.WIDTHS

    def __post_init__(self) -> None:
        object.__setattr__(self, "widths", tuple(self.widths))
        StudentNet(widths=self.widths)  # ConfigError naming widths when they do not fit
        for key in ("steps", "batch_size", "crop"):
            if getattr(self, key) < 1:
                raise ConfigError(f"distill.{key} must be >= 1, got {getattr(self, key)}")
        if not (math.isfinite(self.lr) and self.lr > 0):
            raise ConfigError(f"distill.lr must be a finite number > 0, got {self.lr}")


def teacher_targets(
    grids: Sequence[OccupancyGrid], teacher, resolution: float, orientations: int = 8
) -> list[np.ndarray]:
    """The teacher's raw segmentation (max over ``orientations`` headings, NaN unknown) of
    each map, on the map's own grid."""
    from navstack.learning.segmentation import segment_map

    return [
        segment_map(g, teacher, resolution, orientations=orientations).data.astype(np.float32)
        for g in grids
    ]


def label_targets(labels: np.ndarray) -> np.ndarray:
    """Collision labels (COLLISION / FREE / IGNORE, DESIGN.md 4) as :func:`distill` targets:
    1 for a collision, 0 for free, NaN (not trained on) for every other cell."""
    labels = np.asarray(labels)
    out = np.full(labels.shape, np.nan, np.float32)
    out[labels == COLLISION] = 1.0
    out[labels == FREE] = 0.0
    return out


def _framed(grid: OccupancyGrid, margin: int) -> np.ndarray:
    """The map's trinary values in an UNKNOWN frame ``margin`` cells wide (NaN -> UNKNOWN)."""
    t = grid.trinary()
    out = np.full((t.shape[0] + 2 * margin, t.shape[1] + 2 * margin), UNKNOWN, np.float32)
    out[margin:-margin, margin:-margin] = np.where(np.isnan(t), np.float32(UNKNOWN), t)
    return out


def distill(
    grids: Sequence[OccupancyGrid],
    targets: Sequence[np.ndarray],
    *,
    params: DistillParams = DistillParams(),
    init: StudentNet | None = None,
    log: Callable[[str], None] = print,
) -> tuple[StudentNet, list[dict]]:
    """A student trained on ``grids`` (all at the resolution it will work at) towards
    ``targets`` (:func:`teacher_targets` or :func:`label_targets`; NaN cells are not trained
    on); returns it (eval mode) and a log every 10 % of the steps. ``init``: a student to
    start from (a copy is trained; its widths must be ``params.widths``) instead of a fresh
    one."""
    if len(grids) != len(targets) or not grids:
        raise ValueError("distill: need one target per map, and at least one map")
    if init is not None and tuple(init.widths) != params.widths:
        raise ValueError(
            f"distill: init has widths {tuple(init.widths)}, params.widths {params.widths}"
        )
    for g, t in zip(grids, targets, strict=True):
        if t.shape != g.info.shape:
            raise ValueError(f"distill: target shape {t.shape} != map shape {g.info.shape}")
    rng = np.random.default_rng(params.seed)
    n = StudentNet.INPUT_SIZE
    c = n // 2  # output [u, v] of a crop is the pose at crop cell [u + c, v + c]
    maps = [_framed(g, c) for g in grids]
    tgts = [torch.from_numpy(np.asarray(t, np.float32)) for t in targets]
    weights = np.array([np.count_nonzero(~np.isnan(t)) for t in targets], np.float64)
    if not weights.any():
        raise ValueError("distill: every target cell is NaN (nothing to train on)")
    weights /= weights.sum()
    if init is not None:
        model = copy.deepcopy(init).float()
    else:
        with torch.random.fork_rng():
            torch.manual_seed(params.seed)
            model = StudentNet(widths=params.widths)
    opt = torch.optim.Adam(model.parameters(), lr=params.lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=params.steps)
    k, m = params.crop, params.crop + n - 1
    history, t0, total = [], time.perf_counter(), 0.0
    model.train()
    for step in range(params.steps):
        xs, ys = [], []
        for i in rng.choice(len(maps), size=params.batch_size, p=weights):
            h, w = targets[i].shape
            r = int(rng.integers(0, max(1, h - k + 1)))
            q = int(rng.integers(0, max(1, w - k + 1)))
            x = np.full((m, m), UNKNOWN, np.float32)
            src = maps[i][r : r + m, q : q + m]
            x[: src.shape[0], : src.shape[1]] = src
            y = torch.full((k, k), float("nan"))
            part = tgts[i][r : r + k, q : q + k]
            y[: part.shape[0], : part.shape[1]] = part
            xs.append(torch.from_numpy(x))
            ys.append(y)
        x = torch.stack(xs)[:, None]
        y = torch.stack(ys)
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=params.bf16):
            logits = model(x)
        logit = (logits[:, 1] - logits[:, 0]).float()
        known = ~torch.isnan(y)
        if known.any():
            loss = F.binary_cross_entropy_with_logits(logit[known], y[known])
        else:  # a batch of untrained cells only: a step with no gradient, not a NaN
            loss = logit.sum() * 0.0
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        sched.step()
        total += float(loss.detach())
        if (step + 1) % max(1, params.steps // 10) == 0 or step + 1 == params.steps:
            since = step + 1 - (history[-1]["step"] if history else 0)
            rec = {"step": step + 1, "loss": total / since, "seconds": time.perf_counter() - t0}
            total = 0.0
            history.append(rec)
            log(f"distill step {rec['step']}: loss {rec['loss']:.4f} ({rec['seconds']:.0f} s)")
        if not math.isfinite(float(loss.detach())):
            raise RuntimeError("distillation diverged (loss is not finite)")
    return model.eval(), history

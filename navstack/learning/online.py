"""Learning while operating: fine-tune the collision network on the robot's own experience.

The paper integrates new bumps by adding them 100 times to the training set and retraining
from scratch (``navstack retrain``). On the robot that is too slow to do after every bump, so
:class:`OnlineLearner` fine-tunes a copy of the current network on the experience gathered so
far (bumps as collisions, collision-free driving as free examples, on the robot's own map)
with the paper's weighted loss, ``OnlineParams.steps`` SGD steps (150) at a small learning
rate, and hands the new network over when it is ready. A heading-free network (the bundled
student) learns in its 1 x 1 head alone, with the network's own answer as the target of free
examples (:func:`fine_tune`); the learned layer refits it from the configured network on all
the experience each time, so what it believes does not drift. In ``background`` mode this
runs in a thread and the learned layer swaps the network in between two control cycles;
``sync`` mode fine-tunes in the caller, so closed-loop runs stay reproducible.

An update that yields a non-finite weight, or non-finite probabilities on its own training
patches, is discarded: the previous network stays in use, and the event is logged (logger
``navstack.online``, a warning) and counted in :attr:`OnlineLearner.discarded`. A robot never
swaps in a network that has no opinion anywhere.
"""

from __future__ import annotations

import copy
import logging
import math
import threading
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F

from navstack.errors import FieldError
from navstack.experience import CollisionExample
from navstack.grid import OccupancyGrid
from navstack.learning.patches import extract_patches
from navstack.learning.resample import resample_trinary
from navstack.limits import MAX_ONLINE_STEPS

log = logging.getLogger("navstack.online")


@dataclass(frozen=True)
class OnlineParams:
    """Fine-tuning settings (learning rate, steps and batch per update)."""

    lr: float = 0.005
    steps: int = 150
    batch_size: int = 32
    collision_weight: float = 2.0
    seed: int = 0
    #: Metres per cell the network works at (patches are cut at it); None = the map's.
    resolution: float | None = None

    def __post_init__(self) -> None:
        for key in ("lr", "collision_weight"):
            v = getattr(self, key)
            if not (math.isfinite(v) and v > 0):
                raise FieldError(key, f"must be a finite number > 0, got {v}")
        if not 1 <= self.steps <= MAX_ONLINE_STEPS:
            raise FieldError("steps", f"must be in [1, {MAX_ONLINE_STEPS}], got {self.steps}")
        if not self.batch_size >= 1:
            raise FieldError("batch_size", f"must be >= 1, got {self.batch_size}")


class DiscardedUpdate(Exception):
    """A fine-tune whose result is not finite; the message says where."""


def experience_patches(
    examples: Sequence[CollisionExample],
    grid: OccupancyGrid,
    n: int,
    resolution: float | None = None,
    *,
    heading_free: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """(N, n, n) patches and (N,) labels of experience examples on the robot's map, at the
    model's ``resolution`` (the map's own when None), as segmentation resamples it.

    A bump is oriented into the obstacle (DESIGN.md 6); a free example keeps the robot's
    heading, which is what ``CollisionExample.theta`` gives for both. ``heading_free``
    patches are the map unrotated, as a heading-free network (the student) sees it.
    """
    trinary, info = grid.trinary(), grid.info
    if resolution is not None:
        trinary, info = resample_trinary(trinary, info, resolution)
    poses = np.array(
        [[e.point[0], e.point[1], 0.0 if heading_free else e.theta] for e in examples],
        dtype=np.float64,
    )
    labels = np.array([e.label for e in examples], dtype=np.int64)
    return extract_patches(trinary, info, poses.reshape(-1, 3), n), labels


def fine_tune(
    model: torch.nn.Module,
    examples: Sequence[CollisionExample],
    grid: OccupancyGrid,
    params: OnlineParams = OnlineParams(),
) -> torch.nn.Module:
    """A fine-tuned copy of ``model`` (the original is left untouched)."""
    new = copy.deepcopy(model)
    if not examples:
        return new
    if getattr(new, "orientation_free", False):
        return _fine_tune_heading_free(new, examples, grid, params)
    x, y = experience_patches(examples, grid, int(model.input_size), params.resolution)
    xt = torch.from_numpy(x).unsqueeze(1)
    yt = torch.from_numpy(y)
    weight = torch.tensor([1.0, params.collision_weight])
    rng = np.random.default_rng(params.seed + len(examples))
    opt = torch.optim.SGD(new.parameters(), lr=params.lr)
    new.train()
    for _ in range(params.steps):
        idx = torch.from_numpy(rng.integers(0, len(x), size=min(params.batch_size, len(x))))
        logits = new(xt[idx]).reshape(len(idx), 2)
        loss = F.cross_entropy(logits, yt[idx], weight=weight)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
    new.eval()
    with torch.no_grad():
        logits = new(xt[:256]).reshape(min(len(xt), 256), 2)
    _check_finite(new, logits, len(examples))
    return new


#: Free examples a heading-free fine-tune keeps the network's own answer on (a seeded draw).
MAX_ANCHORS = 256


def _fine_tune_heading_free(
    new: torch.nn.Module,
    examples: Sequence[CollisionExample],
    grid: OccupancyGrid,
    params: OnlineParams,
) -> torch.nn.Module:
    """Fine-tune a heading-free network (it answers for a cell's worst heading) in place.

    A bump says the cell collides at some heading, so at the worst one: a collision example.
    A free example says only that the heading driven was free, so it cannot lower the worst
    heading's answer: there the network's own current answer is the target, which anchors
    what the bumps must not move. Only the 1 x 1 head learns, on features computed once per
    patch (a step through the whole student costs ~1.6 GFLOP per patch).
    """
    rng = np.random.default_rng(params.seed + len(examples))
    bumps = [e for e in examples if e.label == 1]
    free = [e for e in examples if e.label != 1]
    if not bumps:
        return new
    if len(free) > MAX_ANCHORS:
        free = [free[i] for i in np.sort(rng.choice(len(free), MAX_ANCHORS, replace=False))]
    x, _ = experience_patches(
        bumps + free, grid, int(new.input_size), params.resolution, heading_free=True
    )
    xt = torch.from_numpy(x).unsqueeze(1)
    new.eval()
    with torch.no_grad():
        feats = torch.cat([new.features(xt[s : s + 64]) for s in range(0, len(xt), 64)])
        target = torch.softmax(new.head_logits(feats).reshape(len(feats), 2), dim=1)
    target[: len(bumps)] = torch.tensor([0.0, 1.0])
    weight = torch.ones(len(xt))
    weight[: len(bumps)] = params.collision_weight
    opt = torch.optim.SGD(new.head_parameters(), lr=params.lr)
    for _ in range(params.steps):
        idx = torch.from_numpy(rng.integers(0, len(xt), size=min(params.batch_size, len(xt))))
        logp = F.log_softmax(new.head_logits(feats[idx]).reshape(len(idx), 2), dim=1)
        loss = -((target[idx] * logp).sum(dim=1) * weight[idx]).sum() / weight[idx].sum()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
    with torch.no_grad():  # only the head changed: its answer on the kept features
        logits = new.head_logits(feats[:256]).reshape(min(len(feats), 256), 2)
    _check_finite(new, logits, len(examples))
    return new


def _check_finite(model: torch.nn.Module, logits: torch.Tensor, n: int) -> None:
    """DiscardedUpdate unless every weight of ``model`` and the probabilities of its
    ``logits`` (on its training patches) are finite."""
    for name, t in model.state_dict().items():
        if t.is_floating_point() and not bool(torch.isfinite(t).all()):
            raise DiscardedUpdate(f"non-finite weight in {name} after fine-tuning on {n} examples")
    if not bool(torch.isfinite(torch.softmax(logits.float(), dim=-1)).all()):
        raise DiscardedUpdate(f"non-finite probabilities after fine-tuning on {n} examples")


class OnlineLearner:
    """Fine-tunes on submitted experience, in a background thread or in the caller."""

    def __init__(self, *, params: OnlineParams = OnlineParams(), mode: str = "background") -> None:
        if mode not in ("background", "sync"):
            raise ValueError(f"online mode must be 'background' or 'sync', got {mode!r}")
        self.params = params
        self.mode = mode
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self._ready: torch.nn.Module | None = None
        self._pending: tuple | None = None
        self.updates = 0
        #: Fine-tunes thrown away because their result was not finite (see the log).
        self.discarded = 0

    def submit(
        self, model: torch.nn.Module, examples: Sequence[CollisionExample], grid: OccupancyGrid
    ) -> None:
        """Fine-tune ``model`` on ``examples``; a newer submission replaces a queued one."""
        job = (model, list(examples), grid)
        if self.mode == "sync":
            self._finish(self._tune(job))
            return
        with self._lock:
            if self._thread is not None and self._thread.is_alive():
                self._pending = job
                return
            self._start(job)

    def _start(self, job: tuple) -> None:
        def work() -> None:
            current = job
            while current is not None:
                result = self._tune(current)
                with self._lock:
                    self._finish_locked(result)
                    current, self._pending = self._pending, None
                    if current is None:
                        # under the lock: a submit from now on starts a new thread instead
                        # of queueing behind this one, which is about to end
                        self._thread = None

        self._thread = threading.Thread(target=work, name="navstack-online-learner", daemon=True)
        self._thread.start()

    def _tune(self, job: tuple) -> torch.nn.Module | None:
        """The fine-tuned network, or None (logged) when the update is discarded."""
        try:
            return fine_tune(*job, self.params)
        except DiscardedUpdate as e:
            with self._lock:
                self.discarded += 1
            log.warning("online update discarded, previous network kept: %s", e)
            return None

    def _finish(self, model: torch.nn.Module | None) -> None:
        with self._lock:
            self._finish_locked(model)

    def _finish_locked(self, model: torch.nn.Module | None) -> None:
        if model is None:
            return
        self._ready = model
        self.updates += 1

    def poll(self) -> torch.nn.Module | None:
        """The newest fine-tuned network, once (None when nothing new is ready)."""
        with self._lock:
            model, self._ready = self._ready, None
        return model

    def wait(self, timeout: float | None = None) -> None:
        """Block until background work is done (for shutdown and tests)."""
        with self._lock:
            t = self._thread
        if t is not None:
            t.join(timeout)

"""Training the collision classifier on bump examples, the paper's way (section IV-B).

Weighted cross-entropy (collision weight 2), plain SGD, learning rate 0.025 halved after each
epoch, 10 epochs, mini-batches of 32, nothing augmented. The network is trained on patches
(one output per patch) and, being fully convolutional, segments whole maps afterwards.
bf16 autocast on the CPU (``TrainParams.bf16``) is several times faster on AMX machines and
far slower on cores without bf16 hardware, so by default (``None``) a few timed training steps
in this process pick it (:func:`bf16_trains_faster`); the weights stay fp32 and the accuracy
is checked on the validation set like any other run.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from navstack.errors import ConfigError
from navstack.learning.checkpoint import ModelConfig, save_checkpoint
from navstack.learning.dataset import CollisionDataset
from navstack.learning.metrics import average_precision, precision_recall_at
from navstack.learning.models import build_model, canonical_model_type, check_input_size


@dataclass(frozen=True)
class TrainParams:
    """Training settings; defaults are the paper's."""

    input_size: int = 60
    model_type: str = "dilated_fcn_lenet"
    epochs: int = 10
    batch_size: int = 32
    lr: float = 0.025
    lr_decay: float = 0.5
    collision_weight: float = 2.0
    momentum: float = 0.0
    seed: int = 0
    #: bf16 autocast: True, False, or None = whichever a probe here and now finds faster.
    bf16: bool | None = None
    threads: int = 0
    #: Early stopping: end when validation AP has not improved for this many epochs and keep
    #: the best epoch's weights (0 = train every epoch, the paper's way).
    patience: int = 0

    def __post_init__(self) -> None:
        for key in ("epochs", "batch_size"):
            if getattr(self, key) < 1:
                raise ConfigError(f"train.{key} must be >= 1, got {getattr(self, key)}")
        if self.patience < 0:
            raise ConfigError(f"train.patience must be >= 0, got {self.patience}")
        if not self.lr > 0 or not 0 < self.lr_decay <= 1:
            raise ConfigError(
                "train.lr must be > 0 and train.lr_decay in (0, 1], "
                f"got lr={self.lr!r}, lr_decay={self.lr_decay!r}"
            )
        try:
            check_input_size(self.input_size)
            canonical_model_type(self.model_type)
        except ConfigError as e:
            raise ConfigError(f"train.{e}") from None


def bf16_trains_faster(
    model_type: str = "dilated_fcn_lenet", input_size: int = 60, steps: int = 5
) -> bool:
    """True when bf16 autocast trains ``model_type`` faster than fp32 on this CPU (by 20 %),
    timed on a few batches of 32 here and now. The bf16 steps stop early once they have taken
    twice the fp32 time, so a CPU without bf16 hardware costs only a moment."""
    model = build_model(model_type, input_size)
    opt = torch.optim.SGD(model.parameters(), lr=1e-3)
    x = torch.rand(32, 1, input_size, input_size)

    def seconds_per_step(bf16: bool, budget: float) -> float:
        done, t0 = 0, time.perf_counter()
        for i in range(steps + 1):  # the first step warms up
            if i == 1:
                t0 = time.perf_counter()
            with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
                loss = model(x).float().mean()
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            done = i
            if i and time.perf_counter() - t0 > budget:
                break
        return (time.perf_counter() - t0) / max(done, 1)

    with torch.random.fork_rng():
        fp32 = seconds_per_step(False, math.inf)
        return seconds_per_step(True, 2 * steps * fp32) < fp32 / 1.2


def resolve_bf16(params: TrainParams) -> TrainParams:
    """``params`` with ``bf16`` decided (probed when it is None)."""
    if params.bf16 is not None:
        return params
    return replace(params, bf16=bf16_trains_faster(params.model_type, params.input_size))


def _codes(ds: CollisionDataset, n: int, chunk: int = 8192) -> np.ndarray:
    """(N, n, n) uint8 trinary codes (0 free, 1 unknown, 2 occupied): a quarter of float32."""
    out = np.empty((len(ds), n, n), dtype=np.uint8)
    for i in range(0, len(ds), chunk):
        idx = np.arange(i, min(i + chunk, len(ds)))
        out[idx] = np.rint(ds.patches(n, idx) * 2.0).astype(np.uint8)
    return out


def _batch(codes: np.ndarray, idx: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(codes[idx].astype(np.float32) * 0.5).unsqueeze(1)


def predict_patches(
    model: torch.nn.Module, codes: np.ndarray, *, bf16: bool = False, batch: int = 1024
) -> np.ndarray:
    """(N,) collision probabilities of the patch classifier on uint8-coded patches."""
    model.eval()
    out = np.empty(len(codes), dtype=np.float32)
    with torch.inference_mode(), torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
        for i in range(0, len(codes), batch):
            idx = np.arange(i, min(i + batch, len(codes)))
            logits = model(_batch(codes, idx)).float().reshape(len(idx), 2)
            out[idx] = torch.softmax(logits, dim=1)[:, 1].numpy()
    return out


def train(
    train_set: CollisionDataset,
    *,
    params: TrainParams = TrainParams(),
    val_set: CollisionDataset | None = None,
    progress: bool = True,
    log: Callable[[str], None] = print,
) -> tuple[torch.nn.Module, list[dict]]:
    """Train a fresh network; returns it and one log record per epoch (loss, validation AP)."""
    if params.threads:
        torch.set_num_threads(params.threads)
    params = resolve_bf16(params)
    with torch.random.fork_rng():  # seeds the initial weights without touching the caller's RNG
        torch.manual_seed(params.seed)
        return _train(train_set, params=params, val_set=val_set, progress=progress, log=log)


def _train(
    train_set: CollisionDataset,
    *,
    params: TrainParams,
    val_set: CollisionDataset | None,
    progress: bool,
    log: Callable[[str], None],
) -> tuple[torch.nn.Module, list[dict]]:
    from tqdm import tqdm

    rng = np.random.default_rng(params.seed)
    n = params.input_size
    model = build_model(params.model_type, n)
    opt = torch.optim.SGD(model.parameters(), lr=params.lr, momentum=params.momentum)
    weight = torch.tensor([1.0, params.collision_weight])
    codes = _codes(train_set, n)
    labels = torch.from_numpy(train_set.labels.astype(np.int64))
    val_codes = _codes(val_set, n) if val_set is not None and len(val_set) else None
    val_maps = _validation_maps(val_set)
    resolution = next(iter(train_set.maps.values())).info.resolution if train_set.maps else 0.05
    history: list[dict] = []
    best: tuple[float, int, dict] | None = None  # (AP, epoch, weights)
    for epoch in range(params.epochs):
        lr = params.lr * params.lr_decay**epoch
        for g in opt.param_groups:
            g["lr"] = lr
        model.train()
        order = rng.permutation(len(codes))
        total, seen, t0 = 0.0, 0, time.perf_counter()
        batches = range(0, len(order), params.batch_size)
        bar = tqdm(
            batches,
            desc=f"epoch {epoch + 1}/{params.epochs}",
            disable=not progress,
            unit="batch",
            leave=False,
        )
        for i in bar:
            idx = order[i : i + params.batch_size]
            x = _batch(codes, idx)
            with torch.autocast("cpu", dtype=torch.bfloat16, enabled=params.bf16):
                logits = model(x)
            logits = logits.float().reshape(len(idx), 2)
            loss = F.cross_entropy(logits, labels[idx], weight=weight)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(idx)
            seen += len(idx)
        rec = {
            "epoch": epoch + 1,
            "lr": lr,
            "train_loss": total / max(seen, 1),
            "patches_per_s": seen / max(time.perf_counter() - t0, 1e-9),
        }
        if val_codes is not None:
            scores = predict_patches(model, val_codes, bf16=params.bf16)
            vl = val_set.labels
            rec["val_ap"] = average_precision(vl, scores)
            prec, rec_ = precision_recall_at(vl, scores, 0.5)
            rec["val_precision"], rec["val_recall"] = prec, rec_
            p = np.clip(scores, 1e-7, 1 - 1e-7)
            w = np.where(vl == 1, params.collision_weight, 1.0)
            ce = -(vl * np.log(p) + (1 - vl) * np.log(1 - p))
            rec["val_loss"] = float(np.sum(w * ce) / np.sum(w))
        if val_maps:
            rec["val_map_ap"] = _map_ap(model, val_maps, resolution, params.bf16)
        history.append(rec)
        log(
            f"epoch {epoch + 1}: loss {rec['train_loss']:.4f}"
            + (f", val AP {rec['val_ap']:.4f}" if "val_ap" in rec else "")
            + (f", val map AP {rec['val_map_ap']:.4f}" if "val_map_ap" in rec else "")
            + f" ({rec['patches_per_s']:.0f} patches/s)"
        )
        if not math.isfinite(rec["train_loss"]):
            raise RuntimeError("training diverged (loss is not finite)")
        score = rec.get("val_map_ap", rec.get("val_ap"))
        if params.patience and score is not None:
            if best is None or score > best[0]:
                best = (score, epoch, {k: v.clone() for k, v in model.state_dict().items()})
            elif epoch - best[1] >= params.patience:
                log(f"early stop: validation AP best at epoch {best[1] + 1}")
                break
    if best is not None:
        model.load_state_dict(best[2])
        history[best[1]]["kept"] = True
    return model, history


def _validation_maps(val_set: CollisionDataset | None) -> list:
    """(map, truth) of the validation worlds that have a ground-truth map."""
    if val_set is None:
        return []
    return [(val_set.maps[n], val_set.truths[n]) for n in val_set.names if n in val_set.truths]


def _map_ap(model: torch.nn.Module, cases: list, resolution: float, bf16: bool) -> float:
    """AP of the learned layer's (uncalibrated) score over the cells of validation maps:
    what the robot plans on, not the patch classifier's view."""
    from navstack.learning.scoring import layer_scores, valid_cells

    y, raw, tri, _ = valid_cells(model, resolution, cases, dtype="bf16" if bf16 else "float32")
    score = layer_scores(raw, tri)
    return average_precision(y, np.where(np.isnan(score), 0.5, score))


def plot_history(history: list[dict], path: str | Path) -> None:
    """Loss and validation AP per epoch, as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ep = [h["epoch"] for h in history]
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    a.plot(ep, [h["train_loss"] for h in history], "o-", label="train")
    if "val_loss" in history[0]:
        a.plot(ep, [h["val_loss"] for h in history], "o-", label="validation")
    a.set_xlabel("epoch")
    a.set_ylabel("weighted cross-entropy")
    a.legend()
    if "val_ap" in history[0]:
        b.plot(ep, [h["val_ap"] for h in history], "o-", color="#2ca02c", label="patches")
        b.set_ylabel("validation AP")
    if "val_map_ap" in history[0]:
        b.plot(ep, [h["val_map_ap"] for h in history], "o-", color="#9467bd", label="map cells")
        b.legend()
    b.set_xlabel("epoch")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def train_to_directory(
    train_set: CollisionDataset,
    out: str | Path,
    *,
    params: TrainParams = TrainParams(),
    val_set: CollisionDataset | None = None,
    resolution: float | None = None,
    progress: bool = True,
    extra: dict | None = None,
    calibrate: bool = True,
) -> Path:
    """Train and write a checkpoint directory: config.yml, model.pkl, train_log.json, curves.

    The checkpoint records the resolution of the dataset's maps, which the network learned at
    (``resolution`` must agree when given; it is the fallback for a dataset without maps).
    With ``calibrate`` and a validation set whose worlds have ground-truth maps, the
    network's output is calibrated on them (:func:`calibrate_on`) and the calibration stored.
    """
    out = Path(out)
    resolutions = {round(g.info.resolution, 9) for g in train_set.maps.values()}
    if len(resolutions) > 1:
        raise ConfigError(f"train: the dataset mixes map resolutions {sorted(resolutions)}")
    if resolutions:
        found = resolutions.pop()
        if resolution is not None and abs(resolution - found) > 1e-9:
            raise ConfigError(
                f"train: resolution {resolution} differs from the dataset maps' {found}"
            )
        resolution = found
    resolution = 0.05 if resolution is None else resolution
    out.mkdir(parents=True, exist_ok=True)
    params = resolve_bf16(params)
    model, history = train(train_set, params=params, val_set=val_set, progress=progress)
    keys = {
        **{
            f"train_{k}": v
            for k, v in asdict(params).items()
            if k not in ("input_size", "model_type")
        },
        "train_examples": len(train_set),
        "train_positives": int(train_set.labels.sum()),
        **(extra or {}),
    }
    calibration = None
    cases = _validation_maps(val_set)
    if calibrate and cases:
        calibration, errors = calibrate_on(model, resolution, cases, fitted_on="validation maps")
        keys["calibration_ece_cross_fit"] = errors
    config = ModelConfig.of_model(model, resolution=resolution, calibration=calibration, **keys)
    save_checkpoint(out, model, config)
    (out / "train_log.json").write_text(json.dumps(history, indent=1) + "\n")
    plot_history(history, out / "training_curves.png")
    return out


def calibrate_on(
    model: torch.nn.Module,
    resolution: float,
    cases: list,
    *,
    fitted_on: str = "",
    orientations: int = 8,
):
    """(Calibration, cross-fitted errors) of ``model`` on (map, truth) ``cases``: see
    :func:`navstack.learning.scoring.fit_calibration`."""
    from navstack.learning.scoring import fit_calibration, valid_cells

    y, raw, tri, groups = valid_cells(model, resolution, cases, orientations=orientations)
    return fit_calibration(y, raw, tri, groups, fitted_on=fitted_on)

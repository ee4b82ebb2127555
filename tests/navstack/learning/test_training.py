"""Training: the paper's schedule on a tiny synthetic task, the checkpoint directory it writes."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
import yaml

from navstack.errors import ConfigError
from navstack.grid import GridInfo, OccupancyGrid
from navstack.learning.checkpoint import load_checkpoint
from navstack.learning.dataset import CollisionDataset
from navstack.learning.metrics import average_precision
from navstack.learning.training import TrainParams, train, train_to_directory

N = 20
#: Fast settings for the tiny task: 2 epochs, momentum so ~40 SGD steps are enough to learn.
FAST = TrainParams(input_size=N, epochs=2, lr=0.1, momentum=0.9, bf16=False, seed=0)

_STEPS = np.array([[0, 1], [1, 0], [0, -1], [-1, 0]])  # [row, col] one cell ahead, k * 90 deg


def ahead_dataset(seed: int, examples: int = 600, size: int = 40) -> CollisionDataset:
    """Poses at free cells of a sparse random map, heading k * 90 deg; collision = the cell
    one ahead is occupied. About half the examples are collisions."""
    rng = np.random.default_rng(seed)
    info = GridInfo(0.05, size, size, 0.0, 0.0, 0.0)
    occ = rng.random((size, size)) < 0.05
    grid = OccupancyGrid(info, occ.astype(np.float32))
    k = rng.integers(0, 4, examples)
    step = _STEPS[k]
    free = np.argwhere(~occ[1:-1, 1:-1]) + 1
    cand = free[rng.integers(0, len(free), (examples, 50))]  # 50 candidates per example
    ahead = occ[cand[..., 0] + step[:, None, 0], cand[..., 1] + step[:, None, 1]]
    want = rng.random(examples) < 0.5
    cells = cand[np.arange(examples), np.argmax(ahead == want[:, None], axis=1)]
    labels = occ[cells[:, 0] + step[:, 0], cells[:, 1] + step[:, 1]].astype(np.int64)
    poses = np.column_stack([info.cell_to_world(cells), k * np.pi / 2])
    return CollisionDataset(
        maps={"synth": grid}, world=np.zeros(examples, np.int64), poses=poses, labels=labels
    )


@pytest.fixture(scope="module")
def data() -> tuple[CollisionDataset, CollisionDataset]:
    return ahead_dataset(0), ahead_dataset(1, examples=200)


@pytest.fixture(scope="module")
def trained(data):
    train_set, val_set = data
    return train(train_set, params=FAST, val_set=val_set, progress=False, log=lambda s: None)


@pytest.fixture(scope="module")
def ckpt(data, tmp_path_factory):
    train_set, val_set = data
    out = tmp_path_factory.mktemp("ckpt") / "model"
    params = TrainParams(input_size=N, epochs=1, bf16=False)
    return train_to_directory(train_set, out, params=params, val_set=val_set, progress=False)


def test_the_synthetic_task_labels_the_cell_ahead_of_the_pose(data):
    train_set, _ = data
    patches = train_set.patches(N)
    c = N // 2
    assert np.array_equal(patches[:, c + 1, c] == 1.0, train_set.labels == 1)
    assert 0.3 < train_set.labels.mean() < 0.7


def test_training_lowers_the_loss_and_learns_the_task(trained):
    _, history = trained
    assert history[1]["train_loss"] < history[0]["train_loss"]
    assert history[1]["val_loss"] < history[0]["val_loss"] < np.log(2.0)
    assert history[1]["val_ap"] > 0.8


def test_each_epoch_logs_loss_and_validation_ap_precision_and_recall(trained):
    _, history = trained
    assert [h["epoch"] for h in history] == [1, 2]
    for h in history:
        assert {"train_loss", "val_loss", "val_ap", "val_precision", "val_recall", "lr"} <= set(h)
        assert 0.0 <= h["val_ap"] <= 1.0
        assert 0.0 <= h["val_precision"] <= 1.0 and 0.0 <= h["val_recall"] <= 1.0


def test_the_learning_rate_halves_every_epoch(data):
    params = TrainParams(input_size=N, epochs=3, lr=0.04, bf16=False)
    _, history = train(data[0].subset(np.arange(64)), params=params, progress=False, log=str)
    assert [h["lr"] for h in history] == [0.04, 0.02, 0.01]
    assert "val_ap" not in history[0]


def test_training_logs_one_line_per_epoch(data):
    lines: list[str] = []
    params = TrainParams(input_size=N, epochs=2, bf16=False)
    train(
        data[0].subset(np.arange(64)),
        params=params,
        val_set=data[1],
        progress=False,
        log=lines.append,
    )
    assert len(lines) == 2
    assert lines[0].startswith("epoch 1: loss ") and "val AP" in lines[0]


def test_the_same_seed_gives_identical_weights_and_another_seed_does_not(data):
    subset = data[0].subset(np.arange(96))
    params = TrainParams(input_size=N, epochs=1, bf16=False, seed=3)
    a, _ = train(subset, params=params, progress=False, log=str)
    b, _ = train(subset, params=params, progress=False, log=str)
    c, _ = train(
        subset,
        params=TrainParams(input_size=N, epochs=1, bf16=False, seed=4),
        progress=False,
        log=str,
    )
    for k, v in a.state_dict().items():
        assert torch.equal(v, b.state_dict()[k]), k
    assert not all(torch.equal(v, c.state_dict()[k]) for k, v in a.state_dict().items())


def test_train_to_directory_writes_the_config_with_model_and_training_keys(ckpt, data):
    doc = yaml.safe_load((ckpt / "config.yml").read_text())
    assert (doc["input_size"], doc["model_type"], doc["resolution"]) == (
        N,
        "dilated_fcn_lenet",
        0.05,  # the resolution of the dataset's maps
    )
    assert doc["train_epochs"] == 1 and doc["train_lr"] == 0.025 and doc["train_batch_size"] == 32
    assert doc["train_collision_weight"] == 2.0 and doc["train_seed"] == 0
    assert doc["train_examples"] == len(data[0])
    assert doc["train_positives"] == int(data[0].labels.sum())
    assert "train_input_size" not in doc and "train_model_type" not in doc


def test_train_to_directory_writes_a_loadable_model_log_and_curves(ckpt):
    model, cfg = load_checkpoint(ckpt)
    assert (model.input_size, cfg.resolution) == (N, 0.05)
    assert cfg.extra["train_epochs"] == 1
    log = json.loads((ckpt / "train_log.json").read_text())
    assert len(log) == 1 and {"epoch", "lr", "train_loss", "val_ap"} <= set(log[0])
    png = (ckpt / "training_curves.png").read_bytes()
    assert png.startswith(b"\x89PNG")


@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("epochs", 0),
        ("batch_size", 0),
        ("lr", 0.0),
        ("lr", -0.1),
        ("lr_decay", 0.0),
        ("lr_decay", 1.5),
        ("input_size", 18),
        ("input_size", 8),
        ("model_type", "resnet"),
    ],
)
def test_bad_training_params_are_config_errors_naming_the_key(key, value):
    with pytest.raises(ConfigError, match=rf"train\.{key}"):
        TrainParams(**{key: value})


def test_a_resolution_that_contradicts_the_maps_is_refused(data, tmp_path):
    with pytest.raises(ConfigError, match="differs from the dataset maps"):
        train_to_directory(data[0], tmp_path / "m", resolution=0.1, progress=False)


def _with_truth(ds: CollisionDataset) -> CollisionDataset:
    """``ds`` with a ground-truth map for its world: occupied cells next to free ones are
    COLLISION, free cells FREE, the rest IGNORE."""
    from scipy.ndimage import binary_dilation

    ds = ds.subset(np.arange(len(ds)))  # a copy: the fixture's dataset stays as it is
    grid = ds.maps["synth"]
    occ = grid.data > 0.5
    truth = np.full(occ.shape, -1, dtype=np.int8)
    truth[~occ] = 0
    truth[occ & binary_dilation(~occ)] = 1
    ds.truths["synth"] = truth
    return ds


def test_early_stopping_ends_when_validation_ap_stops_rising(data):
    train_set, val_set = data
    params = TrainParams(input_size=N, epochs=6, lr=1e-12, bf16=False, patience=2)
    _, history = train(train_set, params=params, val_set=val_set, progress=False, log=print)
    # a learning rate too small to change anything: epoch 1 stays best, 2 more epochs, stop
    assert [h["epoch"] for h in history] == [1, 2, 3]
    assert [h.get("kept", False) for h in history] == [True, False, False]


def test_the_best_epoch_s_weights_are_the_ones_returned(data):
    train_set, val_set = data
    params = TrainParams(input_size=N, epochs=3, lr=0.1, momentum=0.9, bf16=False, patience=3)
    model, history = train(train_set, params=params, val_set=val_set, progress=False, log=print)
    kept = next(h for h in history if h.get("kept"))
    assert kept["val_ap"] == max(h["val_ap"] for h in history)
    from navstack.learning.training import _codes, predict_patches

    scores = predict_patches(model, _codes(val_set, N))
    assert average_precision(val_set.labels, scores) == pytest.approx(kept["val_ap"], abs=1e-6)


def test_validation_on_ground_truth_maps_is_logged_and_calibrates_the_checkpoint(data, tmp_path):
    train_set, val_set = data
    val_set = _with_truth(val_set)
    out = train_to_directory(
        train_set, tmp_path / "m", params=FAST, val_set=val_set, progress=False
    )
    log = json.loads((out / "train_log.json").read_text())
    assert all(0.0 <= h["val_map_ap"] <= 1.0 for h in log)
    _, cfg = load_checkpoint(out)
    assert cfg.calibration is not None and cfg.calibration.fitted_on == "validation maps"
    assert set(cfg.extra["calibration_ece_cross_fit"]) == {"isotonic", "temperature"}


def test_without_ground_truth_maps_nothing_is_calibrated(data, tmp_path):
    train_set, val_set = data
    out = train_to_directory(
        train_set, tmp_path / "m", params=FAST, val_set=val_set, progress=False
    )
    assert load_checkpoint(out)[1].calibration is None


def test_bf16_is_decided_by_a_probe_unless_set(monkeypatch):
    import navstack.learning.training as training

    calls = []

    def probe(model_type, input_size, steps=5):
        calls.append((model_type, input_size))
        return False

    monkeypatch.setattr(training, "bf16_trains_faster", probe)
    assert training.resolve_bf16(TrainParams(input_size=N)).bf16 is False
    assert calls == [("dilated_fcn_lenet", N)]
    assert training.resolve_bf16(TrainParams(input_size=N, bf16=True)).bf16 is True
    assert len(calls) == 1  # a setting is never second-guessed


def test_the_bf16_probe_answers_in_moments():
    import time

    from navstack.learning.training import bf16_trains_faster

    t0 = time.perf_counter()
    assert bf16_trains_faster(input_size=N, steps=2) in (True, False)
    assert time.perf_counter() - t0 < 30

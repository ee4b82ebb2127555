"""The single-pass student network and its distillation from the paper's network."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from navstack.errors import CheckpointError, ConfigError
from navstack.grid import GridInfo, OccupancyGrid
from navstack.learning.checkpoint import ModelConfig, load_checkpoint, save_checkpoint
from navstack.learning.distill import DistillParams, distill, label_targets, teacher_targets
from navstack.learning.models import (
    StudentNet,
    build_model,
    canonical_model_type,
    conv_flops,
)
from navstack.learning.segmentation import segment, segment_orientations


def _centre_student(p_free: float, p_occupied: float) -> StudentNet:
    """A student whose collision probability is a function of the pose's own cell only."""
    model = StudentNet()
    for p in model.parameters():
        torch.nn.init.zeros_(p)
    b = math.log(p_free / (1 - p_free))
    a = math.log(p_occupied / (1 - p_occupied)) - b
    with torch.no_grad():
        for conv in model.convs:
            conv.weight[0, 0, 1, 1] = 1.0  # the centre tap passes channel 0 on
        model.head.weight[0, 0, 0, 0] = 1.0
        model.out.weight[1, 0, 0, 0] = a
        model.out.bias[1] = b
    return model.eval()


def _maps(count: int = 2, seed: int = 0) -> list[OccupancyGrid]:
    rng = np.random.default_rng(seed)
    vals = np.array([0.0, 1.0, np.nan], np.float32)
    return [
        OccupancyGrid(GridInfo(0.05, 36, 30), rng.choice(vals, (30, 36), p=[0.7, 0.25, 0.05]))
        for _ in range(count)
    ]


def test_the_student_has_one_input_size_and_answers_for_its_centre_cell():
    assert canonical_model_type("Student") == "student" == build_model("student", 96).model_type
    with pytest.raises(ConfigError, match="input_size"):
        build_model("student", 60)
    with torch.no_grad():
        assert StudentNet()(torch.zeros(1, 1, 96, 101)).shape == (1, 2, 1, 6)
    t = np.zeros((30, 40), np.float32)
    t[7, 11] = t[20, 3] = 1.0
    probs = segment(_centre_student(0.2, 0.9), t, orientations=8)
    expected = np.where(t == 1.0, 0.9, 0.2)
    np.testing.assert_allclose(probs, expected, atol=1e-5)  # output [u, v] is cell [u+48, v+48]


def test_one_pass_stands_for_every_heading():
    model = _centre_student(0.3, 0.7)
    t = _maps(1)[0].trinary()
    per = segment_orientations(model, t, orientations=8)
    assert per.shape == (8, *t.shape)
    for k in range(1, 8):
        np.testing.assert_array_equal(per[k], per[0])


def test_the_student_costs_a_small_share_of_the_teachers_flops():
    teacher, student = build_model("dilated_fcn_lenet", 60), StudentNet()
    per_cell_teacher = 8 * conv_flops(teacher, 159, 159) / 100**2
    per_cell_student = conv_flops(student, 195, 195) / 100**2
    assert per_cell_student * 10 < per_cell_teacher  # issue 10: the student >= 10x faster


def test_a_student_of_other_widths_loads_back_with_them(tmp_path):
    model = StudentNet(widths=(4, 4, 6, 6, 6, 5))
    save_checkpoint(tmp_path / "s", model, ModelConfig.of_model(model, resolution=0.05))
    back, _ = load_checkpoint(tmp_path / "s")
    assert back.widths == (4, 4, 6, 6, 6, 5)
    t = _maps(1)[0].trinary()
    np.testing.assert_array_equal(segment(back, t), segment(model, t))


def test_bad_student_widths_are_refused_by_name(tmp_path):
    for bad in ((4, 4), (4, 4, 6, 6, 6, 0), (4, 4, 6, 6, 6, 2.5)):
        with pytest.raises(ConfigError, match="widths"):
            StudentNet(widths=bad)
    with pytest.raises(ConfigError, match="widths"):
        DistillParams(widths=(8, 8))
    # a checkpoint whose layers do not chain (convs.1 reads 5 channels, convs.0 gives 4)
    model = StudentNet(widths=(4, 4, 6, 6, 6, 5))
    save_checkpoint(tmp_path / "s", model, ModelConfig.of_model(model, resolution=0.05))
    state = torch.load(tmp_path / "s" / "model.pkl", weights_only=True)
    state["convs.1.weight"] = torch.zeros(4, 5, 3, 3)
    torch.save(state, tmp_path / "s" / "model.pkl")
    with pytest.raises(CheckpointError, match=r"model\.pkl.*convs\.1\.weight.*shape"):
        load_checkpoint(tmp_path / "s")


def test_a_student_checkpoint_loads_back_with_its_type(tmp_path):
    model = _centre_student(0.2, 0.8)
    save_checkpoint(tmp_path / "s", model, ModelConfig.of_model(model, resolution=0.05))
    back, cfg = load_checkpoint(tmp_path / "s")
    assert isinstance(back, StudentNet) and cfg.model_type == "student"
    t = _maps(1)[0].trinary()
    np.testing.assert_array_equal(segment(back, t), segment(model, t))


def test_distillation_learns_a_teacher_that_depends_on_the_cell_itself():
    grids = _maps(2)
    teacher = _centre_student(0.1, 0.9)  # any network can teach; this one is easy to check
    targets = teacher_targets(grids, teacher, 0.05)
    params = DistillParams(
        steps=300, batch_size=2, crop=24, lr=5e-3, widths=(24, 24, 32, 32, 32, 32)
    )
    student, history = distill(grids, targets, params=params, log=lambda _: None)
    assert history[-1]["loss"] < history[0]["loss"]
    err = [
        np.nanmean(np.abs(segment(student, g.trinary()) - t))
        for g, t in zip(grids, targets, strict=True)
    ]
    assert max(err) < 0.15


def test_labels_become_targets_with_ignored_cells_untrained():
    labels = np.array([[1, 0, -1], [0, 1, 1]], np.int8)
    t = label_targets(labels)
    assert t.dtype == np.float32
    np.testing.assert_array_equal(t, [[1.0, 0.0, np.nan], [0.0, 1.0, 1.0]])


def test_fine_tuning_starts_from_the_given_student_and_leaves_it_alone():
    grids = _maps(2)
    start = _centre_student(0.1, 0.9)
    before = {k: v.clone() for k, v in start.state_dict().items()}
    # labels that say the opposite of the start: occupied cells free, free cells collide
    labels = [np.where(g.trinary() == 1.0, 0, np.where(g.trinary() == 0.0, 1, -1)) for g in grids]
    targets = [label_targets(lab) for lab in labels]
    params = DistillParams(steps=60, batch_size=2, crop=24, lr=5e-3)
    tuned, history = distill(grids, targets, params=params, init=start, log=lambda _: None)
    for k, v in start.state_dict().items():
        torch.testing.assert_close(v, before[k])  # the start is copied, not trained
    first_loss = history[0]["loss"]
    # it started from the start's answers (a wrong student's loss is far above a fresh one's
    # ~0.69) and moved towards the labels
    assert first_loss > 0.8 and history[-1]["loss"] < first_loss
    t = grids[0].trinary()
    p = segment(tuned, t)
    assert np.nanmean(p[t == 0.0]) > np.nanmean(segment(start, t)[t == 0.0])
    with pytest.raises(ValueError, match="init has widths"):
        distill(grids, targets, params=DistillParams(widths=(4, 4, 6, 6, 6, 5)), init=start)


def test_a_batch_of_untrained_cells_only_is_a_step_without_a_gradient_not_a_divergence():
    grids = _maps(1)
    target = np.full(grids[0].info.shape, np.nan, np.float32)
    with pytest.raises(ValueError, match="every target cell is NaN"):
        distill(grids, [target])
    target[0, 0] = 1.0  # one trained cell: nearly every 8 x 8 crop has none
    params = DistillParams(steps=10, batch_size=1, crop=8, widths=(4, 4, 6, 6, 6, 5))
    _, history = distill(grids, [target], params=params, log=lambda _: None)
    assert history[-1]["step"] == 10 and np.isfinite([h["loss"] for h in history]).all()


def test_distillation_refuses_mismatched_targets_and_bad_settings():
    grids = _maps(1)
    with pytest.raises(ValueError, match="target shape"):
        distill(grids, [np.zeros((3, 3), np.float32)])
    with pytest.raises(ConfigError, match="distill.steps"):
        DistillParams(steps=0)
    with pytest.raises(ConfigError, match="distill.lr"):
        DistillParams(lr=float("nan"))


@pytest.mark.parametrize(
    ("name", "model_type"),
    [("learned.yaml", "student"), ("learned_paper_network.yaml", "dilated_fcn_lenet")],
)
def test_the_shipped_configs_build_a_learned_layer_that_runs_their_network_once(name, model_type):
    from pathlib import Path

    from navstack.config import build_costmap, load_config
    from navstack.layers.learned import LearnedLayer

    root = Path(__file__).resolve().parents[3]
    config = load_config(root / "configs" / name)  # the student is the default
    lc = build_costmap(config, _maps(1)[0])
    lc.update()
    (layer,) = [la for la in lc.layers if isinstance(la, LearnedLayer)]
    assert layer.model.model_type == model_type and layer.segmentations == 1
    known = ~np.isnan(layer.probabilities)
    assert (
        known.any()
        and ((layer.probabilities[known] >= 0) & (layer.probabilities[known] <= 1)).all()
    )

"""Online learning: fine-tuning on the robot's experience and handing the network over."""

from __future__ import annotations

import threading

import numpy as np
import pytest
import torch
from learning_helpers import seeded_model

import navstack.learning.online as online
from navstack.errors import CheckpointError, FieldError
from navstack.experience import CollisionExample
from navstack.grid import GridInfo, OccupancyGrid
from navstack.layers.learned import LearnedLayer, LearnedParams
from navstack.learning.online import OnlineLearner, OnlineParams, experience_patches, fine_tune
from navstack.learning.segmentation import classify_patches
from navstack.memory import LayerMemory, Memory, load_memory, save_memory

N = 20
FAST = OnlineParams(steps=40)


def room() -> OccupancyGrid:
    """30 x 34 free room at 0.05 m with walls and a block (rows 10:14, cols 8:20)."""
    data = np.zeros((30, 34), dtype=np.float32)
    data[:, 0] = data[:, -1] = data[0, :] = data[-1, :] = 1.0
    data[10:14, 8:20] = 1.0
    return OccupancyGrid(GridInfo(0.05, 34, 30, 0.0, 0.0, 0.0), data)


def bump(x: float, t: float = 0.0) -> CollisionExample:
    """A bump just below the block's lower edge (y = 0.5 m), heading +y into it."""
    return CollisionExample(time=t, pose=(x, 0.3, np.pi / 2), point=(x, 0.49), direction=(0, 1))


def free(x: float, y: float, t: float = 0.0) -> CollisionExample:
    """A free example heading +x through open space."""
    return CollisionExample(time=t, pose=(x, y, 0.0), point=(x, y), direction=(1, 0), label=0)


def experience() -> list[CollisionExample]:
    bumps = [bump(x, t) for t, x in enumerate(np.linspace(0.45, 0.95, 6))]
    frees = [free(x, y) for x in (0.3, 0.8, 1.3) for y in (0.9, 1.2)]
    return bumps + frees


def _same(a: torch.nn.Module, b: torch.nn.Module) -> bool:
    return all(torch.equal(v, b.state_dict()[k]) for k, v in a.state_dict().items())


def test_experience_patches_are_oriented_into_the_obstacle():
    ex = [bump(0.6), free(0.8, 1.2)]
    patches, labels = experience_patches(ex, room(), N)
    c = N // 2
    assert patches.shape == (2, N, N) and labels.tolist() == [1, 0]
    assert patches[0, c, c] == 0.0 and patches[0, c + 1, c] == 1.0  # the block one cell ahead
    assert patches[1, c, c] == 0.0 and patches[1, c + 1, c] == 0.0


def test_fine_tune_returns_a_copy_and_leaves_the_original_untouched():
    model = seeded_model("dilated_fcn_lenet", N, seed=0)
    before = {k: v.clone() for k, v in model.state_dict().items()}
    new = fine_tune(model, experience(), room(), FAST)
    assert new is not model
    assert all(torch.equal(v, before[k]) for k, v in model.state_dict().items())
    assert not _same(new, model)
    assert not new.training


def test_fine_tune_raises_the_collision_probability_at_the_bumps():
    model = seeded_model("dilated_fcn_lenet", N, seed=0)
    ex = experience()
    patches, labels = experience_patches(ex, room(), N)
    new = fine_tune(model, ex, room(), OnlineParams())
    bumps = labels == 1
    p0, p1 = classify_patches(model, patches), classify_patches(new, patches)
    assert p1[bumps].mean() > p0[bumps].mean() + 0.1
    assert p1[bumps].min() > 0.5


def test_fine_tune_without_experience_is_an_unchanged_copy():
    model = seeded_model("dilated_fcn_lenet", N, seed=0)
    new = fine_tune(model, [], room(), FAST)
    assert new is not model and _same(new, model)


def _student_probs(model: torch.nn.Module, patches: np.ndarray) -> np.ndarray:
    with torch.no_grad():
        logits = model(torch.from_numpy(patches).unsqueeze(1)).reshape(len(patches), 2)
    return torch.softmax(logits, dim=1)[:, 1].numpy()


def hall() -> OccupancyGrid:
    """8 x 8 m hall at 0.05 m: walls and, near one corner, the room's block (rows 10:14,
    cols 8:20); a 96-cell student patch far from it sees open floor."""
    data = np.zeros((160, 160), dtype=np.float32)
    data[:, 0] = data[:, -1] = data[0, :] = data[-1, :] = 1.0
    data[10:14, 8:20] = 1.0
    return OccupancyGrid(GridInfo(0.05, 160, 160, 0.0, 0.0, 0.0), data)


def test_a_heading_free_network_learns_bumps_at_the_cell_unrotated_and_only_in_its_head():
    model = seeded_model("student", 96, seed=1)  # the student answers for the worst heading
    bumps_ = [bump(x, t) for t, x in enumerate(np.linspace(0.45, 0.95, 6))]
    ex = bumps_ + [free(x, y) for x in (5.0, 5.5, 6.0) for y in (5.0, 6.0)]
    patches, labels = experience_patches(ex, hall(), 96, heading_free=True)
    # unrotated: the bump heading +y sees the block where a heading-0 patch of its cell does
    zero = [CollisionExample(0.0, e.pose, e.point, (1.0, 0.0), e.label) for e in ex]
    assert np.array_equal(patches, experience_patches(zero, hall(), 96)[0])
    new = fine_tune(model, ex, hall(), OnlineParams())
    bumps = labels == 1
    p0, p1 = _student_probs(model, patches), _student_probs(new, patches)
    assert p1[bumps].mean() > p0[bumps].mean() + 0.1
    # a free example only proves one heading: the network keeps its own answer there
    assert np.abs(p1[~bumps] - p0[~bumps]).max() < np.abs(p1[bumps] - p0[bumps]).min()
    changed = {k for k, v in new.state_dict().items() if not torch.equal(v, model.state_dict()[k])}
    assert changed and all(k.startswith(("head.", "out.")) for k in changed)
    again = fine_tune(model, ex, hall(), OnlineParams())
    assert _same(again, new)  # seeded: the same experience gives the same network


def test_a_heading_free_network_without_a_bump_is_an_unchanged_copy():
    model = seeded_model("student", 96, seed=1)
    new = fine_tune(model, [e for e in experience() if e.label == 0], room(), FAST)
    assert new is not model and _same(new, model)


def test_sync_learner_hands_over_a_model_at_once_and_only_once():
    learner = OnlineLearner(params=FAST, mode="sync")
    assert learner.poll() is None
    learner.submit(seeded_model("dilated_fcn_lenet", N), experience(), room())
    assert isinstance(learner.poll(), torch.nn.Module)
    assert learner.poll() is None and learner.updates == 1


def test_background_learner_delivers_the_same_model_as_sync_after_wait():
    model, ex, grid = seeded_model("dilated_fcn_lenet", N), experience(), room()
    sync = OnlineLearner(params=FAST, mode="sync")
    sync.submit(model, ex, grid)
    background = OnlineLearner(params=FAST, mode="background")
    background.submit(model, ex, grid)
    background.wait(timeout=60)
    got = background.poll()
    assert got is not None and background.updates == 1
    assert _same(got, sync.poll())


def test_a_newer_submission_replaces_the_queued_one(monkeypatch):
    gate, calls = threading.Event(), []

    def gated(model, examples, grid, params):
        calls.append(len(examples))
        if len(calls) == 1:
            gate.wait(timeout=60)  # hold the first job until the others are submitted
        return f"tuned on {len(examples)}"

    monkeypatch.setattr(online, "fine_tune", gated)
    learner = OnlineLearner(params=FAST, mode="background")
    ex, model, grid = experience(), object(), room()
    for k in (1, 2, 3):
        learner.submit(model, ex[:k], grid)
    gate.set()
    learner.wait(timeout=60)
    assert calls == [1, 3]
    assert learner.poll() == "tuned on 3" and learner.updates == 2


def test_a_submission_after_the_work_is_done_starts_again(monkeypatch):
    monkeypatch.setattr(online, "fine_tune", lambda m, e, g, p: len(e))
    learner = OnlineLearner(mode="background")
    learner.submit(None, [1], None)
    learner.wait(timeout=60)
    learner.submit(None, [1, 2], None)
    learner.wait(timeout=60)
    assert learner.poll() == 2 and learner.updates == 2


def test_an_unknown_mode_is_refused():
    with pytest.raises(ValueError, match="background"):
        OnlineLearner(mode="later")


# -- the learned layer learning online ----------------------------------------------------------


def _online_layer(mode: str) -> LearnedLayer:
    params = LearnedParams(online=True, online_mode=mode, online_steps=40, orientations=4)
    layer = LearnedLayer(params, model=seeded_model("dilated_fcn_lenet", N))
    layer.on_map(room())
    return layer


def _show(layer: LearnedLayer, seen: list, example) -> None:
    """What the navigator does with a new example: store it, then show it to the layer."""
    seen.append(example)
    layer.on_experience(example, seen)


def test_a_sync_online_layer_swaps_its_model_and_resegments_after_a_bump():
    layer, seen = _online_layer("sync"), []
    first, probs = layer.model, layer.probabilities.copy()
    _show(layer, seen, free(0.8, 1.2))
    assert layer.model is first and layer.segmentations == 1
    _show(layer, seen, bump(0.6))
    assert layer.model is not first and layer.segmentations == 2
    assert layer.learner.updates == 1
    assert not np.array_equal(layer.probabilities, probs, equal_nan=True)


def test_a_background_online_layer_swaps_the_model_at_the_next_cycle():
    layer = _online_layer("background")
    first = layer.model
    _show(layer, [], bump(0.6))
    layer.learner.wait(timeout=60)
    layer.on_pose((1.0, 1.0, 0.0), (0.0, 0.0), 1.0)
    assert layer.model is not first and layer.segmentations == 2
    assert layer.poll_model() is False


def test_an_offline_layer_ignores_experience():
    layer = LearnedLayer(LearnedParams(orientations=4), model=seeded_model("dilated_fcn_lenet", N))
    layer.on_map(room())
    assert not layer.consumes_experience
    _show(layer, [], bump(0.6))
    assert layer.learner is None and layer.poll_model() is False
    assert layer.segmentations == 1 and layer.state() is None


def test_an_online_layer_remembers_nothing_until_it_has_learned():
    layer = _online_layer("sync")
    assert layer.consumes_experience
    assert layer.state() is None
    _show(layer, [], free(0.8, 1.2))
    assert layer.state() is None


def test_the_fine_tuned_network_is_remembered_and_restored_in_a_new_layer(tmp_path):
    layer = _online_layer("background")
    _show(layer, [], bump(0.6))
    state = layer.state()  # waits for the fine-tune and swaps it in first
    assert layer.segmentations == 2
    path = save_memory(tmp_path / "m.npz", Memory({"l": LayerMemory("learned", state)}))
    fresh = _online_layer("sync")
    fresh.restore(load_memory(path).layers["l"].state)
    np.testing.assert_array_equal(fresh.probabilities, layer.probabilities)
    pairs = zip(layer.model.state_dict().items(), fresh.model.state_dict().values(), strict=True)
    for (name, a), b in pairs:
        assert torch.equal(a, b), name
    assert fresh.state() is not None  # a restored network stays the layer's memory


def test_a_remembered_network_of_another_shape_is_refused_by_name():
    layer = _online_layer("sync")
    _show(layer, [], bump(0.6))
    state = layer.state()
    state["weights"]["fc3.weight"] = state["weights"]["fc3.weight"][:1]
    with pytest.raises(CheckpointError, match="fc3.weight"):
        _online_layer("sync").restore(state)


def _student_layer(**params) -> LearnedLayer:
    p = LearnedParams(online=True, online_mode="sync", online_steps=40, orientations=4, **params)
    layer = LearnedLayer(p, model=seeded_model("student", 96, seed=1))
    layer.on_map(hall())
    return layer


def test_a_student_is_refitted_from_the_configured_network_on_all_the_experience():
    layer, seen = _student_layer(), []
    configured = layer.model
    for e in [bump(0.5), free(5.0, 5.0), bump(0.8), free(6.0, 6.0), bump(0.9)]:
        _show(layer, seen, e)
    assert layer.model is not configured and layer.learner.updates == 3
    # not three fine-tunes chained (whose anchors would follow the network they tune): one
    # from the configured network on everything seen
    want = fine_tune(configured, seen, hall(), layer.learner.params)
    assert _same(layer.model, want)


def test_a_student_with_a_frozen_head_is_refused_naming_online():
    model = seeded_model("student", 96, seed=1)
    for p in model.head_parameters():
        p.requires_grad_(False)
    with pytest.raises(FieldError, match=r"^online model: a StudentNet has no trainable"):
        LearnedLayer(LearnedParams(online=True), model=model)


def test_a_remembered_network_of_another_type_is_refused_naming_both():
    paper = _online_layer("sync")
    _show(paper, [], bump(0.6))
    state = paper.state()
    with pytest.raises(ValueError, match=r"memory holds a dilated_fcn_lenet .* runs a student"):
        _student_layer().restore(state)


def test_a_fine_tuned_bundled_student_restored_before_any_map_scores_as_it_did():
    a = LearnedLayer(LearnedParams(online=True, online_mode="sync", online_steps=20))
    a.on_map(hall())
    _show(a, [free(5.0, 5.0)], bump(0.6))
    b = LearnedLayer(LearnedParams(online=True, online_mode="sync", online_steps=20))
    b.restore(a.state())  # before its first map: the checkpoint's calibration still applies
    b.on_map(hall())
    assert np.array_equal(b.scores, a.scores, equal_nan=True)

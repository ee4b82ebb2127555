"""Learned-collision layer: probabilities to costs, segmentation of the map, windows, config."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import torch

import navstack.learning.segmentation as segmentation
from navstack.config import build_costmap, config_from_dict
from navstack.costmap import (
    FREE_SPACE,
    INSCRIBED_INFLATED_OBSTACLE,
    LETHAL_OBSTACLE,
    NO_INFORMATION,
    Bounds,
    CellWindow,
    LayeredCostmap,
    bounds_to_window,
    layer_class,
    layer_registry,
)
from navstack.errors import CheckpointError, ConfigError, FieldError
from navstack.geometry import disc_cells
from navstack.grid import GridInfo, OccupancyGrid
from navstack.layers.learned import LearnedLayer, LearnedParams, scores_to_costs
from navstack.layers.static import StaticLayer, StaticParams
from navstack.learning.checkpoint import ModelConfig, save_checkpoint
from navstack.learning.models import CollisionNet, build_model
from navstack.learning.scoring import OCCUPIED_FLOOR
from navstack.learning.segmentation import influence_radius, segment_map
from navstack.schema import parse_yaml

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
N = 20


def _blank(n: int = N) -> CollisionNet:
    with torch.device("meta"):
        model = build_model("dilated_fcn_lenet", n)
    return model.to_empty(device="cpu")


def random_model(seed: int = 0, n: int = N) -> CollisionNet:
    """He-normal weights from a seeded numpy Generator (torch's global RNG untouched)."""
    rng = np.random.default_rng(seed)
    model = _blank(n)
    state = {}
    for name, t in model.state_dict().items():
        scale = math.sqrt(2.0 / np.prod(t.shape[1:])) if t.dim() > 1 else 0.1
        state[name] = torch.from_numpy(rng.normal(0.0, scale, tuple(t.shape)).astype(np.float32))
    model.load_state_dict(state)
    return model.eval()


def centre_model(p_free: float, p_occupied: float, n: int = N) -> CollisionNet:
    """A network whose collision probability is a known function of the pose's own cell:
    ``p_free`` on a FREE cell, ``p_occupied`` on an OCCUPIED one (any heading)."""
    model = _blank(n)
    for p in model.parameters():
        torch.nn.init.zeros_(p)
    b = math.log(p_free / (1 - p_free))
    a = math.log(p_occupied / (1 - p_occupied)) - b
    with torch.no_grad():
        model.conv1.weight[0, 0, 2, 2] = 1.0  # offset 2
        model.conv2.weight[0, 0, 4, 4] = 1.0  # dilation 2: offset 8, so the patch centre n // 2
        model.fc1.weight[0, 0, 0, 0] = 1.0
        model.fc2.weight[0, 0, 0, 0] = 1.0
        model.fc3.weight[1, 0, 0, 0] = a
        model.fc3.bias[1] = b
    return model.eval()


def room(rows: int = 30, cols: int = 34) -> OccupancyGrid:
    """Free room, walls, a block, an unknown strip and a cell between the thresholds."""
    data = np.zeros((rows, cols), dtype=np.float32)
    data[:, 0] = data[:, -1] = data[0, :] = 1.0
    data[10:14, 8:20] = 1.0
    data[-4:, :] = np.nan
    data[5, 5] = 0.4  # neither free nor occupied: unknown to the network
    return OccupancyGrid(GridInfo(0.05, cols, rows, -0.3, 0.2, 0.0), data)


def cluttered(seed: int = 0, rows: int = 70, cols: int = 80) -> OccupancyGrid:
    rng = np.random.default_rng(seed)
    data = rng.choice(np.array([0.0, 1.0, np.nan], np.float32), (rows, cols), p=[0.75, 0.2, 0.05])
    return OccupancyGrid(GridInfo(0.05, cols, rows, 1.0, -2.0, 0.0), data)


def _layer(model: CollisionNet, **params) -> LearnedLayer:
    return LearnedLayer(LearnedParams(**params), model=model)


def _checkpoint(directory: Path, model: CollisionNet) -> Path:
    return save_checkpoint(directory, model, ModelConfig.of_model(model, resolution=0.05))


# -- probabilities to costs --------------------------------------------------------------------


def test_scores_above_the_threshold_are_lethal_and_nan_has_no_information():
    p = np.array([[0.0, 0.25, 0.5, 0.51, 1.0, np.nan]], dtype=np.float32)
    costs = scores_to_costs(p, 0.5)
    assert costs.tolist() == [[FREE_SPACE, 0, 0, LETHAL_OBSTACLE, LETHAL_OBSTACLE, NO_INFORMATION]]


def test_graded_costs_grow_with_the_score_below_the_threshold():
    p = np.array([[0.0, 0.05, 0.25, 0.5, 0.51, np.nan]], dtype=np.float32)
    costs = scores_to_costs(p, 0.5, graded=True, graded_min=0.1, graded_cost=200)
    assert costs.dtype == np.uint8
    assert costs.tolist() == [[0, 0, 100, 200, LETHAL_OBSTACLE, NO_INFORMATION]]


def test_a_graded_prediction_costs_every_centre_that_would_put_the_body_on_it():
    s = np.zeros((21, 21), dtype=np.float32)
    s[10, 10] = 0.4
    costs = scores_to_costs(s, 0.8, graded=True, graded_cost=200, radius_cells=4.0)
    rr, cc = np.nonzero(costs)
    assert np.all(np.hypot(rr - 10, cc - 10) <= 4.0 + 1e-9)
    assert len(rr) == 49  # the cells of a radius-4 disc
    assert set(costs[rr, cc].tolist()) == {100}  # never lethal: a prediction is not a wall


# -- segmentation by the layer ---------------------------------------------------------------------


def test_the_layer_marks_its_models_probabilities_as_costs_cell_by_cell():
    grid = room()
    layer = _layer(centre_model(0.3, 0.9), orientations=4, graded=True)
    layer.on_map(grid)
    known = ~np.isnan(layer.probabilities)
    occupied, free = grid.trinary() == 1.0, grid.trinary() == 0.0
    np.testing.assert_allclose(layer.probabilities[occupied], 0.9, atol=1e-5)
    np.testing.assert_allclose(layer.probabilities[free], 0.3, atol=1e-5)
    assert np.array_equal(known, occupied | free)
    assert (layer.costs[occupied] == LETHAL_OBSTACLE).all()
    # alone (no costmap, no radius), a graded cell costs its own score
    assert (layer.costs[free] == round(200 * 0.3 / 0.5)).all()
    assert (layer.costs[~known] == NO_INFORMATION).all()


def test_without_grading_the_cells_below_the_threshold_are_free():
    layer = _layer(centre_model(0.3, 0.9), orientations=4)
    layer.on_map(room())
    assert set(np.unique(layer.costs).tolist()) == {FREE_SPACE, LETHAL_OBSTACLE, NO_INFORMATION}


@pytest.mark.parametrize("track_unknown", [True, False])
def test_unknown_cells_keep_what_the_static_layer_says(track_unknown):
    grid = room()
    learned = _layer(centre_model(0.8, 0.9), orientations=4)  # every known cell lethal
    static = StaticLayer(StaticParams(track_unknown_space=track_unknown))
    costmap = LayeredCostmap(grid.info, [static, learned], occupancy=grid)
    costmap.update()
    unknown = grid.trinary() == 0.5
    assert (costmap.costs[~unknown] == LETHAL_OBSTACLE).all()
    want = NO_INFORMATION if track_unknown else FREE_SPACE
    assert (costmap.costs[unknown] == want).all()


def test_the_layer_equals_segment_map_at_eight_orientations():
    grid, model = cluttered(), random_model(1)
    layer = _layer(model)
    layer.on_map(grid)
    want = segment_map(grid, model, 0.05, orientations=8).data
    np.testing.assert_allclose(layer.probabilities, want, atol=1e-6)
    assert layer.segmentations == 1


def test_a_changed_map_is_resegmented_only_in_the_window_and_equals_a_full_segmentation(
    monkeypatch,
):
    grid, model = cluttered(), random_model(2)
    layer = _layer(model)
    layer.on_map(grid)
    layer.update_bounds((0.0, 0.0, 0.0), Bounds.empty())  # forget the first full touch
    windows = []
    real = segmentation.segment_orientations

    def spy(model, trinary, **kw):
        windows.append(kw.get("window"))
        return real(model, trinary, **kw)

    monkeypatch.setattr(segmentation, "segment_orientations", spy)
    data = grid.data.copy()
    data[30:34, 40:43] = 1.0 - np.nan_to_num(data[30:34, 40:43], nan=1.0)
    changed = OccupancyGrid(grid.info, data)
    layer.on_map(changed)

    r = influence_radius(N, 8)
    assert windows == [CellWindow(30 - r, 34 + r, 40 - r, 43 + r)]
    assert layer.segmentations == 2
    full = segment_map(changed, model, 0.05, orientations=8).data
    np.testing.assert_allclose(layer.probabilities, full, atol=1e-5)
    touched = bounds_to_window(grid.info, layer.update_bounds((0, 0, 0), Bounds.empty()))
    assert touched == windows[0]


def test_a_second_change_in_the_same_place_updates_each_heading_s_own_influence(monkeypatch):
    """The first change keeps every heading of its window; the next one there re-segments
    per heading only what reads it (segment_changed), and still equals a full segmentation."""
    grid, model = cluttered(), random_model(4)
    layer = _layer(model)
    layer.on_map(grid)
    calls = []
    real = segmentation.segment_changed

    def spy(*a, **kw):
        calls.append(a[2])
        return real(*a, **kw)

    monkeypatch.setattr(segmentation, "segment_changed", spy)
    data = grid.data.copy()
    for step, value in enumerate((1.0, 0.0, np.nan)):
        data[31:33, 40:42] = value  # a box moved in, away, then unseen
        changed = OccupancyGrid(grid.info, data.copy())
        layer.on_map(changed)
        assert len(calls) == step  # the first change fills the planes, the others use them
        full = segment_map(changed, model, 0.05, orientations=8).data
        np.testing.assert_allclose(layer.probabilities, full, atol=1e-5)
    assert calls == [CellWindow(31, 33, 40, 42)] * 2
    layer.set_model(random_model(5))  # a new network: the planes are dropped
    assert layer._planes is None


def test_the_same_map_again_is_not_resegmented():
    layer = _layer(random_model(0))
    grid = cluttered()
    layer.on_map(grid)
    layer.on_map(OccupancyGrid(grid.info, grid.data.copy()))
    assert layer.segmentations == 1


def test_a_map_on_a_new_grid_is_segmented_whole():
    layer = _layer(random_model(0))
    layer.on_map(cluttered(rows=40, cols=40))
    bigger = cluttered(seed=1, rows=50, cols=45)
    layer.on_map(bigger)
    assert layer.probabilities.shape == (50, 45)
    np.testing.assert_allclose(
        layer.probabilities, segment_map(bigger, layer.model, 0.05).data, atol=1e-6
    )


def test_set_model_resegments_the_map_with_the_new_network():
    grid = room()
    layer = _layer(centre_model(0.3, 0.9), orientations=4)
    layer.on_map(grid)
    layer.update_bounds((0.0, 0.0, 0.0), Bounds.empty())
    layer.set_model(centre_model(0.6, 0.9))
    free = grid.trinary() == 0.0
    assert layer.segmentations == 2
    np.testing.assert_allclose(layer.probabilities[free], 0.6, atol=1e-5)
    assert (layer.costs[free] == LETHAL_OBSTACLE).all()
    assert layer.update_bounds((0, 0, 0), Bounds.empty()) == Bounds.of_info(grid.info)


def test_set_model_before_a_map_only_swaps_the_network():
    layer = _layer(centre_model(0.3, 0.9))
    new = centre_model(0.6, 0.9)
    layer.set_model(new)
    assert layer.model is new and layer.segmentations == 0 and layer.costs is None


# -- checkpoints, config, registry -------------------------------------------------------------


def test_the_layer_loads_its_model_from_the_checkpoint_directory(tmp_path):
    ckpt = _checkpoint(tmp_path / "ckpt", random_model(3))
    layer = LearnedLayer(LearnedParams(model=str(ckpt)))
    assert layer.model.input_size == N
    for k, v in random_model(3).state_dict().items():
        assert torch.equal(layer.model.state_dict()[k], v)


def test_the_default_model_is_the_student_online_too_and_only_torch_networks_learn(tmp_path):
    from navstack.layers.learned import model_folder
    from navstack.learning import BUNDLED_MODEL, PAPER_MODEL
    from navstack.learning.models import StudentNet
    from navstack.learning.numpy_student import load as load_numpy_student

    assert model_folder(LearnedParams()) == BUNDLED_MODEL
    assert model_folder(LearnedParams(online=True)) == BUNDLED_MODEL
    assert model_folder(LearnedParams(model="x", online=True)) == Path("x")
    assert isinstance(LearnedLayer(LearnedParams()).model, StudentNet)
    online = LearnedLayer(LearnedParams(online=True, online_mode="sync"))
    assert isinstance(online.model, StudentNet)
    paper = LearnedLayer(LearnedParams(model=str(PAPER_MODEL), online=True))
    assert paper.model.model_type == "dilated_fcn_lenet"
    # the numpy runtime only runs the student: refused (naming the key) as a network or swap
    fixed, _ = load_numpy_student(BUNDLED_MODEL)
    with pytest.raises(FieldError, match=r"^online model: a NumpyStudent has no trainable"):
        LearnedLayer(LearnedParams(online=True), model=fixed)
    with pytest.raises(FieldError, match=r"^online set_model: a NumpyStudent"):
        online.set_model(fixed)
    online.set_model(StudentNet())  # a torch student is fine


def test_a_bad_model_path_is_a_checkpoint_error_naming_the_file(tmp_path):
    missing = tmp_path / "no_such_model"
    layer = LearnedLayer(LearnedParams(model=str(missing)))
    with pytest.raises(CheckpointError, match="no_such_model"):
        layer.on_map(room())
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "config.yml").write_text("input_size: 20\nmodel_type: dilated_fcn_lenet\n")
    (broken / "model.pkl").write_bytes(b"not a torch file")
    with pytest.raises(CheckpointError, match=r"broken[/\\]model\.pkl"):
        _ = LearnedLayer(LearnedParams(model=str(broken))).model


def _learned_config(model: str | None) -> dict:
    data = parse_yaml((CONFIGS / "learned.yaml").read_text(), "learned.yaml")
    for plugin in data["costmap"]["plugins"]:
        if plugin["type"] == "learned":
            plugin["model"] = model
    return data


def test_the_learned_config_builds_the_costmap_with_the_layer_in_order(tmp_path):
    ckpt = _checkpoint(tmp_path / "ckpt", random_model(4))
    config = config_from_dict(_learned_config(str(ckpt)), "learned.yaml")
    grid = room()
    costmap = build_costmap(config, grid)
    assert [layer.type_name for layer in costmap.layers] == [
        "static",
        "learned",
        "bumper",
        "inflation",
    ]
    learned = costmap.layer("learned_layer")
    assert isinstance(learned, LearnedLayer)
    assert (learned.params.threshold, learned.params.orientations) == (0.65, 8)
    assert learned.params.relax_levels == (0.75, 0.9)
    params = learned.params
    assert params.graded and params.clear_swept and params.confirm_radius > 0
    assert learned.probabilities.shape == grid.info.shape and learned.segmentations == 1
    costmap.update()
    assert (costmap.costs[learned.costs == LETHAL_OBSTACLE] >= LETHAL_OBSTACLE).all()


def test_the_learned_config_with_a_bad_model_fails_when_the_costmap_is_built(tmp_path):
    config = config_from_dict(_learned_config(str(tmp_path / "gone")), "learned.yaml")
    with pytest.raises(CheckpointError, match="gone"):
        build_costmap(config, room())


@pytest.mark.parametrize(
    ("key", "value"),
    [("threshold", 0.0), ("threshold", 1.5), ("orientations", 0), ("online_mode", "later")],
)
def test_bad_learned_parameters_are_config_errors(key, value):
    data = _learned_config(None)
    data["costmap"]["plugins"][1][key] = value
    with pytest.raises(ConfigError, match=key):
        config_from_dict(data, "learned.yaml")


def test_the_learned_layer_is_registered_as_an_entry_point():
    assert layer_registry()["learned"].value == "navstack.layers.learned:LearnedLayer"
    assert layer_class("learned") is LearnedLayer


# -- what the robot has proved, and active confirmation ------------------------------------


def _in_costmap(model, **params) -> tuple[LayeredCostmap, LearnedLayer]:
    grid = room()
    layer = _layer(model, orientations=4, **params)
    lc = LayeredCostmap(grid.info, [StaticLayer(), layer], robot_radius=0.3, occupancy=grid)
    lc.update()
    return lc, layer


def test_cells_the_body_has_swept_are_free_from_then_on():
    lc, layer = _in_costmap(centre_model(0.8, 0.9), clear_swept=True, swept_radius=0.24)
    free = room().trinary() == 0.0
    r, c = np.argwhere(free)[len(np.argwhere(free)) // 2]
    xy = room().info.cell_to_world(np.array([r, c]))
    assert layer.costs[r, c] == LETHAL_OBSTACLE
    layer.on_pose((float(xy[0]), float(xy[1]), 0.0), (0.2, 0.0), 1.0)
    lc.update()
    assert layer.scores[r, c] == 0.0 and lc.costs[r, c] == FREE_SPACE
    swept = {tuple(rc) for rc in np.argwhere(layer.scores == 0.0)}
    disc = {tuple(rc) for rc in disc_cells(room().info, xy, 0.24) if free[tuple(rc)]}
    assert swept == disc and len(disc) > 20  # every free cell under the body, nothing else
    # occupied map cells are never cleared: the laser saw something there
    assert (layer.scores[room().trinary() == 1.0] >= OCCUPIED_FLOOR).all()


def test_swept_cells_are_remembered_and_restored():
    _, layer = _in_costmap(centre_model(0.8, 0.9), clear_swept=True)
    layer.on_pose((0.9, 0.9, 0.0), (0.2, 0.0), 1.0)
    state = layer.state()
    assert state is not None and state["proven_free"].sum() > 0
    _, fresh = _in_costmap(centre_model(0.8, 0.9), clear_swept=True)
    fresh.restore(state)
    np.testing.assert_array_equal(fresh.scores, layer.scores)
    np.testing.assert_array_equal(fresh.costs, layer.costs)


def test_without_clearing_the_body_proves_nothing():
    _, layer = _in_costmap(centre_model(0.8, 0.9))
    before = layer.costs.copy()
    layer.on_pose((0.9, 0.9, 0.0), (0.2, 0.0), 1.0)
    np.testing.assert_array_equal(layer.costs, before)
    assert layer.state() is None


def test_the_robot_slows_down_near_unproven_predictions_only():
    _, layer = _in_costmap(centre_model(0.3, 0.9), speed_limit=0.15, speed_limit_score=0.2)
    assert layer.speed_limit((0.9, 0.9, 0.0)) == 0.15
    _, quiet = _in_costmap(centre_model(0.1, 0.15), speed_limit=0.15, speed_limit_score=0.2)
    assert quiet.speed_limit((0.9, 0.9, 0.0)) is None
    _, off = _in_costmap(centre_model(0.3, 0.9))
    assert off.speed_limit((0.9, 0.9, 0.0)) is None


@pytest.mark.parametrize(
    ("key", "value"),
    [("graded_min", 1.5), ("graded_cost", 300), ("swept_radius", -1.0), ("speed_limit", 0.0)],
)
def test_confirmation_settings_out_of_range_are_refused_by_name(key, value):
    with pytest.raises(ConfigError, match=key):
        LearnedParams(**{key: value})


def test_the_same_map_and_network_are_segmented_once_per_process(monkeypatch):
    calls = []
    real = segmentation.segment_map

    def spy(*a, **kw):
        calls.append(1)
        return real(*a, **kw)

    monkeypatch.setattr(segmentation, "segment_map", spy)
    grid, model = cluttered(seed=5), random_model(3)
    first, second = _layer(model, orientations=4), _layer(model, orientations=4)
    first.on_map(grid)
    second.on_map(OccupancyGrid(grid.info, grid.data.copy()))  # equal map, new object
    assert len(calls) == 1
    np.testing.assert_array_equal(first.probabilities, second.probabilities)
    second.probabilities[0, 0] = -1.0  # each layer owns its copy
    assert first.probabilities[0, 0] != -1.0
    other = random_model(4)  # other weights: segmented anew
    _layer(other, orientations=4).on_map(grid)
    assert len(calls) == 2


def test_a_bump_confirms_the_prediction_it_met_as_far_as_the_confirm_radius():
    from navstack.observations import Bump

    grid = room()
    lc, layer = _in_costmap(
        centre_model(0.3, 0.9), confirm_radius=0.3, graded=True, confirm_lethal=True
    )
    free = grid.trinary() == 0.0
    r, c = 20, 17  # a free cell in the open
    assert free[r, c] and layer.costs[r, c] != LETHAL_OBSTACLE
    point = grid.info.cell_to_world(np.array([r, c]))
    layer.on_bump(Bump(time=1.0, point=tuple(point), direction=(1.0, 0.0)), (0.0, 0.0, 0.0))
    lc.update()
    lethal = np.argwhere((layer.costs == LETHAL_OBSTACLE) & free)
    d = np.hypot(*(grid.info.cell_to_world(lethal) - point).T)
    assert len(lethal) > 0 and d.max() <= 0.3 + 1e-9
    assert layer.state()["confirmed"].sum() == len(lethal)
    _, fresh = _in_costmap(
        centre_model(0.3, 0.9), confirm_radius=0.3, graded=True, confirm_lethal=True
    )
    fresh.restore(layer.state())
    np.testing.assert_array_equal(fresh.costs, layer.costs)


def test_a_confirmed_prediction_that_is_not_lethal_costs_the_most_short_of_an_obstacle():
    from navstack.observations import Bump

    grid = room()
    _, layer = _in_costmap(centre_model(0.3, 0.9), confirm_radius=0.3, graded=True)
    point = grid.info.cell_to_world(np.array([20, 17]))
    layer.on_bump(Bump(time=1.0, point=tuple(point), direction=(1.0, 0.0)), (0.0, 0.0, 0.0))
    free = grid.trinary() == 0.0
    assert layer.costs[20, 17] == INSCRIBED_INFLATED_OBSTACLE - 1  # still crossable
    assert not ((layer.costs == LETHAL_OBSTACLE) & free).any()


def test_a_bump_where_nothing_was_predicted_confirms_nothing():
    from navstack.observations import Bump

    _, layer = _in_costmap(centre_model(0.05, 0.9), confirm_radius=0.5, graded=True)
    before = layer.costs.copy()
    point = room().info.cell_to_world(np.array([20, 17]))
    layer.on_bump(Bump(time=1.0, point=tuple(point), direction=(1.0, 0.0)), (0.0, 0.0, 0.0))
    np.testing.assert_array_equal(layer.costs, before)
    assert layer.consumes_bumps and not _layer(random_model(0)).consumes_bumps


def test_relax_softens_predictions_but_not_the_maps_obstacles():
    grid = room()
    lc, layer = _in_costmap(centre_model(0.8, 0.9), threshold=0.5)
    free = grid.trinary() == 0.0
    occupied = grid.trinary() == 1.0
    assert (layer.costs[free] == LETHAL_OBSTACLE).all()  # every free cell predicted
    assert not layer.relaxed
    assert layer.relax() and layer.relaxed
    lc.update()
    assert (layer.costs[free] == INSCRIBED_INFLATED_OBSTACLE - 1).all()  # crossable at a price
    assert (layer.costs[occupied] == LETHAL_OBSTACLE).all()  # the laser saw these
    assert (lc.costs[occupied] == LETHAL_OBSTACLE).all()
    assert not layer.relax()  # once
    assert layer.state() is None  # not memory: a fresh layer starts strict
    _, fresh = _in_costmap(centre_model(0.8, 0.9), threshold=0.5)
    assert (fresh.costs[free] == LETHAL_OBSTACLE).all()


def test_relax_with_nothing_lethal_changes_nothing():
    _, layer = _in_costmap(centre_model(0.3, 0.9), threshold=0.5, graded=True)
    before = layer.costs.copy()
    assert not layer.relax()
    np.testing.assert_array_equal(layer.costs, before)


def test_a_bump_after_relaxing_confirms_what_it_met_again():
    from navstack.observations import Bump

    grid = room()
    lc, layer = _in_costmap(
        centre_model(0.3, 0.9), confirm_radius=0.3, graded=True, confirm_lethal=True
    )
    point = grid.info.cell_to_world(np.array([20, 17]))
    far = grid.info.cell_to_world(np.array([20, 28]))
    layer.on_bump(Bump(time=1.0, point=tuple(point), direction=(1.0, 0.0)), (0.0, 0.0, 0.0))
    assert layer.costs[20, 17] == LETHAL_OBSTACLE
    assert layer.relax()
    lc.update()
    assert layer.costs[20, 17] == INSCRIBED_INFLATED_OBSTACLE - 1
    layer.on_bump(Bump(time=2.0, point=tuple(far), direction=(1.0, 0.0)), (0.0, 0.0, 0.0))
    lc.update()
    assert layer.costs[20, 28] == LETHAL_OBSTACLE  # found again: lethal
    assert layer.costs[20, 17] == INSCRIBED_INFLATED_OBSTACLE - 1  # the first stays soft
    assert layer.relax()  # no path once more: softened too
    lc.update()
    assert layer.costs[20, 28] == INSCRIBED_INFLATED_OBSTACLE - 1
    assert not layer.relax()  # nothing left to soften


def test_scores_to_costs_hard_cells_cost_the_most_short_of_an_obstacle_without_grading():
    scores = np.zeros((7, 7), dtype=np.float32)
    hard = np.zeros((7, 7), dtype=bool)
    hard[3, 3] = True
    costs = scores_to_costs(scores, 0.5, radius_cells=1.0, hard=hard)
    assert costs[3, 3] == costs[3, 4] == INSCRIBED_INFLATED_OBSTACLE - 1
    assert costs[4, 4] == FREE_SPACE and costs[0, 0] == FREE_SPACE


def test_after_relaxing_a_new_networks_predictions_are_not_lethal_either():
    grid = room()
    lc, layer = _in_costmap(centre_model(0.3, 0.9), threshold=0.5, graded=True)
    free = grid.trinary() == 0.0
    assert not layer.relax() and layer.relaxed  # nothing to soften yet, but relaxed
    layer.set_model(centre_model(0.8, 0.9))  # an online fine-tune that predicts everywhere
    lc.update()
    assert (layer.costs[free] == INSCRIBED_INFLATED_OBSTACLE - 1).all()
    assert (layer.costs[grid.trinary() == 1.0] == LETHAL_OBSTACLE).all()


def test_a_relaxed_layer_takes_a_map_on_a_new_grid():
    _, layer = _in_costmap(centre_model(0.8, 0.9), threshold=0.5)
    assert layer.relax()
    bigger = room(rows=40, cols=44)
    layer.on_map(bigger)  # its memory grids follow the new grid; it stays relaxed
    free = bigger.trinary() == 0.0
    assert layer.relaxed and layer.costs.shape == bigger.info.shape
    assert (layer.costs[free] == INSCRIBED_INFLATED_OBSTACLE - 1).all()


def test_disc_maximum_is_scipy_s_maximum_filter_exactly():
    from scipy.ndimage import maximum_filter

    from navstack.layers.learned import disc_maximum

    rng = np.random.default_rng(5)
    for _ in range(60):
        radius = float(rng.uniform(0.5, 7.0))
        r = int(np.floor(radius))
        dr, dc = np.mgrid[-r : r + 1, -r : r + 1]
        disc = dr**2 + dc**2 <= radius**2 + 1e-9
        shape = tuple(int(v) for v in rng.integers(1, 30, 2))
        for a in (rng.normal(size=shape), rng.random(shape) < 0.05):
            expected = maximum_filter(a, footprint=disc, mode="constant")
            got = disc_maximum(a, disc)
            assert got.dtype == expected.dtype
            np.testing.assert_array_equal(got, expected)


# -- doubt: active confirmation of a short way ------------------------------------------------

WEAK_A = (slice(19, 23), slice(10, 13))  # predictions just above the threshold
WEAK_B = (slice(3, 6), slice(24, 27))
STRONG = (slice(19, 23), slice(25, 28))  # a confident one


@pytest.fixture
def doubter(monkeypatch):
    """A costmap whose learned layer sees two weak predictions and a strong one (0.55, 0.9)."""
    import navstack.learning.segcache as segcache

    regions = [((WEAK_A, 0.55), (WEAK_B, 0.55), (STRONG, 0.9))]

    def crafted(grid, *a, **kw):
        probs = np.where(np.isnan(grid.data), np.nan, 0.05).astype(np.float32)
        for sl, p in regions[0]:
            probs[sl] = p
        return probs

    monkeypatch.setattr(segcache, "segment_cached", crafted)

    def make(predictions=None, **params):
        if predictions is not None:
            regions[0] = predictions
        params = {
            "threshold": 0.5,
            "graded": True,
            "doubt_max": 0.7,
            "clear_swept": True,
            "confirm_radius": 0.3,
            "confirm_lethal": True,
            **params,
        }
        return _in_costmap(random_model(0), **params)

    return make


def _xy(rc: tuple[int, int]) -> np.ndarray:
    return room().info.cell_to_world(np.array(rc))


def test_a_trial_plan_sees_weak_predictions_softened_and_every_cost_comes_back(doubter):
    lc, layer = doubter()
    before, master = layer.costs.copy(), lc.costs.copy()
    assert layer.doubt_detour() == (2.0, 1.0)
    assert (before[WEAK_A] == LETHAL_OBSTACLE).all() and (before[WEAK_B] == LETHAL_OBSTACLE).all()
    with lc.doubted() as changed:
        assert changed
        for sl in (WEAK_A, WEAK_B):
            assert (layer.costs[sl] == INSCRIBED_INFLATED_OBSTACLE - 1).all()
            assert (lc.costs[sl] < LETHAL_OBSTACLE).all()
        assert (layer.costs[STRONG] == LETHAL_OBSTACLE).all()  # above doubt_max
        assert (layer.costs[room().trinary() == 1.0] == LETHAL_OBSTACLE).all()  # the map's
    np.testing.assert_array_equal(layer.costs, before)
    np.testing.assert_array_equal(lc.costs, master)
    assert not layer.doubted.any()


def test_doubting_a_path_softens_only_the_predictions_it_crosses(doubter):
    lc, layer = doubter()
    path = np.array([_xy((21, 3)), _xy((21, 11)), _xy((24, 18))])  # through WEAK_A only
    assert lc.doubt(path) == [layer.name]
    lc.update()
    assert (layer.costs[WEAK_A] == INSCRIBED_INFLATED_OBSTACLE - 1).all()
    assert (lc.costs[WEAK_A] < LETHAL_OBSTACLE).all()
    assert (layer.costs[WEAK_B] == LETHAL_OBSTACLE).all()  # elsewhere: still believed
    assert (layer.costs[STRONG] == LETHAL_OBSTACLE).all()
    assert layer.doubted[WEAK_A].all() and layer.doubted.sum() == layer.doubted[WEAK_A].size
    assert not lc.doubt(path)  # nothing new to doubt
    assert layer.state() is None  # not memory: a fresh navigator believes it again


def test_a_bump_on_a_doubted_prediction_confirms_it(doubter):
    from navstack.observations import Bump

    lc, layer = doubter(doubt_speed=0.25)
    here = _xy((21, 11))
    pose = (float(here[0]), float(here[1]), 0.0)
    assert layer.doubt(np.array([_xy((21, 5)), _xy((21, 15))]))
    assert (layer.costs[WEAK_A] == INSCRIBED_INFLATED_OBSTACLE - 1).all()
    assert layer.speed_limit(pose) == 0.25
    layer.on_bump(Bump(time=1.0, point=tuple(here), direction=(1.0, 0.0)), (0.0, 0.0, 0.0))
    assert (layer.costs[WEAK_A] == LETHAL_OBSTACLE).all()  # confirmed: a wall again
    assert layer.speed_limit(pose) is None  # nothing doubted is left to drive through
    with lc.doubted() as changed:  # and a trial plan does not soften it either
        assert (layer.costs[WEAK_A] == LETHAL_OBSTACLE).all()
        assert changed and (layer.costs[WEAK_B] == INSCRIBED_INFLATED_OBSTACLE - 1).all()


def test_a_long_weak_line_crossed_at_one_end_stays_a_wall_at_the_other(doubter):
    line = (slice(21, 22), slice(2, 33))  # 1.5 m of weak prediction across the room
    _, layer = doubter(predictions=((line, 0.55),))
    assert layer.doubt(np.array([_xy((17, 4)), _xy((25, 4))]))  # across it near its left end
    soft = layer.costs[21, 2:33] == INSCRIBED_INFLATED_OBSTACLE - 1
    assert soft[:6].all() and not soft[-10:].any()
    assert (layer.costs[21, 23:33] == LETHAL_OBSTACLE).all()


def test_a_path_beside_a_weak_prediction_within_the_robots_reach_doubts_it(doubter):
    _, layer = doubter()
    beside = 0.3 + 0.05  # robot radius + a cell from WEAK_A's right edge (col 12)
    x = float(_xy((21, 12))[0]) + beside
    assert layer.doubt(np.array([[x, float(_xy((17, 0))[1])], [x, float(_xy((25, 0))[1])]]))
    assert layer.doubted[WEAK_A].all()


def test_a_trial_that_fails_half_way_restores_every_cost(doubter):
    lc, layer = doubter()
    before = lc.costs.copy()
    with pytest.raises(RuntimeError), lc.doubted():
        raise RuntimeError("planner crashed")
    np.testing.assert_array_equal(lc.costs, before)
    assert not layer._doubting


def test_the_robot_slows_down_near_doubted_predictions_until_it_has_passed_them(doubter):
    _, layer = doubter(doubt_speed=0.25, clear_swept=True, swept_radius=0.24)
    here = _xy((21, 11))
    pose = (float(here[0]), float(here[1]), 0.0)
    assert layer.speed_limit(pose) is None  # believed, not doubted: no limit (it is a wall)
    layer.doubt(np.array([_xy((21, 5)), _xy((21, 15))]))
    assert layer.speed_limit(pose) == 0.25
    far = _xy((6, 3))
    assert layer.speed_limit((float(far[0]), float(far[1]), 0.0)) is None
    layer.on_pose(pose, (0.2, 0.0), 1.0)  # the body sweeps the doubted cells: cleared
    assert layer.speed_limit(pose) is None
    assert (layer.costs[WEAK_A] == FREE_SPACE).all()


def test_without_doubt_max_or_once_relaxed_nothing_is_doubted(doubter):
    lc, layer = doubter(doubt_max=None, doubt_speed=0.25)
    assert layer.doubt_detour() is None and lc.doubt_detour() is None
    assert layer.speed_limit((float(_xy((21, 11))[0]), float(_xy((21, 11))[1]), 0.0)) is None
    with lc.doubted() as changed:
        assert not changed
    assert not layer.doubt(np.array([_xy((21, 5)), _xy((21, 15))]))
    _, relaxed = doubter()
    relaxed.relax()
    assert relaxed.doubt_detour() is None


DOUBTS = {"clear_swept": True, "confirm_radius": 1.0}  # what doubting needs


@pytest.mark.parametrize(
    ("params", "key"),
    [
        ({"doubt_max": 0.5}, "doubt_max"),  # not above the threshold
        ({"doubt_max": 1.2}, "doubt_max"),
        ({"doubt_max": 0.7, "doubt_ratio": 0.5, **DOUBTS}, "doubt_ratio"),
        ({"doubt_margin": -1.0}, "doubt_margin"),
        ({"doubt_speed": 0.0}, "doubt_speed"),
        ({"doubt_max": 0.7, **DOUBTS, "clear_swept": False}, "doubt_max needs clear_swept"),
        ({"doubt_max": 0.7, **DOUBTS, "confirm_radius": 0.0}, "doubt_max needs confirm_radius"),
        ({"doubt_max": 0.7, **DOUBTS, "confirm_min": 0.6}, "doubt_max needs confirm_min"),
    ],
)
def test_doubt_settings_out_of_range_are_refused_by_name(params, key):
    with pytest.raises(ConfigError, match=key):
        LearnedParams(threshold=0.5, **params)


# -- staged relaxing: the weakest predictions first ---------------------------------------------


def test_relax_levels_soften_the_weakest_predictions_first_then_all(doubter):
    lc, layer = doubter(doubt_max=None, relax_levels=(0.6, 0.8))
    soft, lethal = INSCRIBED_INFLATED_OBSTACLE - 1, LETHAL_OBSTACLE
    assert (layer.costs[WEAK_A] == lethal).all() and (layer.costs[STRONG] == lethal).all()
    assert layer.relaxes_further() and lc.relaxes_further()
    assert layer.relax() and layer.relaxed and layer.relaxes_further()
    lc.update()
    assert (layer.costs[WEAK_A] == soft).all() and (layer.costs[WEAK_B] == soft).all()
    assert (layer.costs[STRONG] == lethal).all()  # 0.9: still believed
    assert layer.relax()  # no cell between 0.6 and 0.8: on to all, in the same call
    lc.update()
    assert (layer.costs[STRONG] == soft).all()
    assert not layer.relaxes_further() and not layer.relax()  # nothing left to soften
    occupied = room().trinary() == 1.0
    assert (layer.costs[occupied] == lethal).all()  # the map's obstacles never soften


def test_a_bump_on_a_prediction_softened_by_a_level_makes_it_strict_again(doubter):
    from navstack.observations import Bump

    lc, layer = doubter(doubt_max=None, relax_levels=(0.6,))
    assert layer.relax()
    lc.update()
    point = _xy((21, 11))  # inside WEAK_A
    layer.on_bump(Bump(time=1.0, point=tuple(point), direction=(1.0, 0.0)), (0.0, 0.0, 0.0))
    lc.update()
    assert (layer.costs[WEAK_A] == LETHAL_OBSTACLE).all()  # found: as strict as before
    assert (layer.costs[WEAK_B] == INSCRIBED_INFLATED_OBSTACLE - 1).all()
    assert layer.relax()  # the next step: every prediction, but not what a bump proved
    lc.update()
    assert (layer.costs[STRONG] == INSCRIBED_INFLATED_OBSTACLE - 1).all()
    assert (layer.costs[WEAK_A] == LETHAL_OBSTACLE).all()
    assert layer.relax()  # no way even so: the bumped ones last
    lc.update()
    assert (layer.costs[WEAK_A] == INSCRIBED_INFLATED_OBSTACLE - 1).all()
    assert not layer.relax()


def test_when_only_bumped_predictions_are_left_above_the_level_the_next_step_softens_them(
    doubter,
):
    from navstack.observations import Bump

    lc, layer = doubter(doubt_max=None, relax_levels=(0.6, 0.95))
    assert layer.relax()  # 0.6: the weak ones
    point = _xy((21, 11))  # inside WEAK_A: found again, LETHAL
    layer.on_bump(Bump(time=1.0, point=tuple(point), direction=(1.0, 0.0)), (0.0, 0.0, 0.0))
    assert layer.relax()  # 0.95: the strong one (0.9)
    lc.update()
    assert (layer.costs[STRONG] == INSCRIBED_INFLATED_OBSTACLE - 1).all()
    assert (layer.costs[WEAK_A] == LETHAL_OBSTACLE).all()
    # nothing but the bumped cells above 0.95: the step softens them, not nothing
    assert layer.relaxes_further()
    before = layer.costs.copy()
    assert layer.relax()
    lc.update()
    assert not np.array_equal(before, layer.costs)
    assert (layer.costs[WEAK_A] == INSCRIBED_INFLATED_OBSTACLE - 1).all()
    assert not layer.relaxes_further() and not layer.relax()


def test_without_relax_levels_everything_softens_at_once(doubter):
    lc, layer = doubter(doubt_max=None)
    assert not layer.relaxes_further()  # one step: the navigator need not plan in between
    assert layer.relax()
    lc.update()
    assert (layer.costs[STRONG] == INSCRIBED_INFLATED_OBSTACLE - 1).all()
    assert (layer.costs[WEAK_A] == INSCRIBED_INFLATED_OBSTACLE - 1).all()


@pytest.mark.parametrize("levels", [(0.4,), (0.7, 0.6), (0.6, 0.6), (1.0,), (0.6, float("nan"))])
def test_bad_relax_levels_are_refused_by_name(levels):
    with pytest.raises(FieldError, match="relax_levels"):
        LearnedParams(threshold=0.5, relax_levels=levels)

"""An online update that yields a non-finite weight or probability is discarded: the previous
network stays in use and the event is logged."""

from __future__ import annotations

import logging

import numpy as np
import pytest
import torch

from navstack.errors import ConfigError
from navstack.experience import CollisionExample
from navstack.grid import GridInfo, OccupancyGrid
from navstack.layers.learned import LearnedLayer, LearnedParams
from navstack.learning.models import build_model
from navstack.learning.online import (
    DiscardedUpdate,
    OnlineLearner,
    OnlineParams,
    fine_tune,
)


@pytest.fixture
def room():
    data = np.zeros((40, 40), np.float32)
    data[:, 20] = 1.0  # a wall
    return OccupancyGrid(GridInfo(0.05, 40, 40), data)


def bumps(n: int = 3):
    return [
        CollisionExample(
            time=float(k), pose=(0.9, 1.0, 0.0), point=(0.98, 0.5 + 0.2 * k), direction=(1.0, 0.0)
        )
        for k in range(n)
    ]


def net():
    torch.manual_seed(0)
    return build_model("dilated_fcn_lenet", 20)


def test_a_fine_tune_that_blows_up_raises_discarded_update(room):
    with pytest.raises(DiscardedUpdate, match="non-finite"):
        fine_tune(net(), bumps(), room, OnlineParams(lr=1e30, steps=3))


def test_a_sane_fine_tune_is_kept(room):
    model = net()
    new = fine_tune(model, bumps(), room, OnlineParams(steps=3))
    assert new is not model
    assert all(torch.isfinite(t).all() for t in new.state_dict().values())


def test_the_learner_discards_a_poisoned_update_keeps_nothing_new_and_logs_it(room, caplog):
    learner = OnlineLearner(params=OnlineParams(lr=1e30, steps=3), mode="sync")
    with caplog.at_level(logging.WARNING, logger="navstack.online"):
        learner.submit(net(), bumps(), room)
    assert learner.poll() is None
    assert (learner.discarded, learner.updates) == (1, 0)
    assert "online update discarded, previous network kept: non-finite" in caplog.text


def test_a_background_learner_discards_the_same_way(room):
    learner = OnlineLearner(params=OnlineParams(lr=1e30, steps=3), mode="background")
    learner.submit(net(), bumps(), room)
    learner.wait(60)
    assert learner.poll() is None and learner.discarded == 1


def test_the_learned_layer_keeps_its_network_and_its_opinion_after_a_poisoned_update(room):
    model = net()
    params = LearnedParams(online=True, online_mode="sync", online_lr=1e30, online_steps=3)
    layer = LearnedLayer(params, name="learned_layer", model=model)
    layer.on_map(room)
    before = layer.scores.copy()
    examples = bumps()
    for e in examples:
        layer.on_experience(e, examples)
    assert layer.model is model
    assert layer.learner.discarded == len(examples)
    np.testing.assert_array_equal(layer.scores, before)
    assert np.isfinite(layer.scores[~np.isnan(before)]).all()


@pytest.mark.parametrize(
    ("kw", "key"),
    [
        ({"lr": float("nan")}, "lr"),
        ({"lr": -1.0}, "lr"),
        ({"steps": 0}, "steps"),
        ({"steps": 10**9}, "steps"),
        ({"collision_weight": float("inf")}, "collision_weight"),
    ],
)
def test_online_params_refuse_values_that_cannot_train(kw, key):
    with pytest.raises(ConfigError, match=key):
        OnlineParams(**kw)

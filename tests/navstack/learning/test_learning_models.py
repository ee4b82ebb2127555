"""The collision networks: architecture, receptive field, FCN equivalence, factory."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from learning_helpers import seeded_model

from navstack.errors import ConfigError
from navstack.learning.models import (
    MODEL_TYPES,
    DilatedFCNLeNet,
    FCNLeNet,
    LeNetPatch,
    build_model,
    canonical_model_type,
    conv_flops,
    upsample_stride4,
)

SIZES = list(range(20, 101, 4))
LAYERS = ("conv1", "conv2", "fc1", "fc2", "fc3")
KEYS = [f"{layer}.{p}" for layer in LAYERS for p in ("weight", "bias")]


def _input(rows: int, cols: int, seed: int = 0) -> torch.Tensor:
    rng = np.random.default_rng(seed)
    t = rng.choice([0.0, 0.5, 1.0], size=(1, 1, rows, cols)).astype(np.float32)
    return torch.from_numpy(t)


@pytest.mark.parametrize("n", SIZES)
def test_dilated_net_maps_an_n_by_n_patch_to_one_output_and_n_plus_m_to_m_plus_1(n):
    model = DilatedFCNLeNet(n)
    with torch.no_grad():
        assert model(torch.zeros(2, 1, n, n)).shape == (2, 2, 1, 1)
        assert model(torch.zeros(1, 1, n + 3, n + 7)).shape == (1, 2, 4, 8)


def test_dilated_net_output_depends_on_exactly_the_n_by_n_window():
    n = 40
    model = seeded_model("dilated_fcn_lenet", n, seed=1)
    with torch.no_grad():  # positive weights keep every ReLU open: each input tap shows
        for p in model.parameters():
            p.abs_()
    x = _input(n + 1, n + 1)
    with torch.no_grad():
        base = model(x)[0, 1, 0, 0]
        cells = [(0, 0, True), (n - 1, n - 1, True), (0, n - 1, True), (n, 3, False), (5, n, False)]
        for r, c, inside in cells:
            y = x.clone()
            y[0, 0, r, c] += 0.7
            changed = bool(model(y)[0, 1, 0, 0] != base)
            assert changed == inside, (r, c)


@pytest.mark.parametrize("cls", [LeNetPatch, FCNLeNet])
@pytest.mark.parametrize("n", [20, 40, 60, 100])
def test_lenet_baselines_have_receptive_field_n(cls, n):
    model = cls(n)
    with torch.no_grad():
        assert model(torch.zeros(1, 1, n, n)).shape == (1, 2, 1, 1)
        assert model(torch.zeros(1, 1, n + 2, n + 5)).shape == (1, 2, 3, 6)


@pytest.mark.parametrize("model_type", [t for t in MODEL_TYPES if t != "student"])
def test_state_dict_keys_are_conv1_to_fc3_weights_and_biases(model_type):
    assert list(build_model(model_type, 60).state_dict()) == KEYS


def test_dilated_net_layers_follow_the_design_table():
    m = DilatedFCNLeNet(60)
    table = {
        "conv1": ((5, 5), (1, 1), 1, 6),
        "conv2": ((5, 5), (2, 2), 6, 16),
        "fc1": ((12, 12), (4, 4), 16, 120),
        "fc2": ((2, 2), (2, 2), 120, 21),
        "fc3": ((2, 2), (1, 1), 21, 2),
    }
    for name, (kernel, dilation, cin, cout) in table.items():
        conv = getattr(m, name)
        assert (conv.kernel_size, conv.dilation, conv.in_channels, conv.out_channels) == (
            kernel,
            dilation,
            cin,
            cout,
        )


def test_lenet_layers_are_the_original_lenet():
    m = LeNetPatch(60)
    shapes = {k: tuple(v.shape) for k, v in m.state_dict().items() if k.endswith("weight")}
    assert shapes == {
        "conv1.weight": (6, 1, 5, 5),
        "conv2.weight": (16, 6, 5, 5),
        "fc1.weight": (120, 16, 12, 12),
        "fc2.weight": (84, 120, 1, 1),
        "fc3.weight": (2, 84, 1, 1),
    }


def test_dilated_fcn_output_equals_classifying_each_window():
    n = 20
    model = seeded_model("dilated_fcn_lenet", n, seed=2)
    x = _input(27, 24, seed=3)
    with torch.no_grad():
        full = model(x)
        for u in range(0, 8, 3):
            for v in range(0, 5, 2):
                one = model(x[..., u : u + n, v : v + n])[..., 0, 0]
                torch.testing.assert_close(full[..., u, v], one, rtol=0, atol=1e-5)


def test_lenet_patch_on_a_map_classifies_every_window_separately():
    n = 20
    model = seeded_model("lenet", n, seed=4)
    model.patch_batch = 7  # several chunks
    x = _input(25, 23, seed=5)
    with torch.no_grad():
        full = model(x)
        for u in range(6):
            for v in range(4):
                one = model(x[..., u : u + n, v : v + n])[..., 0, 0]
                torch.testing.assert_close(full[..., u, v], one, rtol=0, atol=1e-5)


def test_fcn_lenet_with_lenet_weights_is_exact_on_the_pooling_grid_and_bilinear_between():
    n = 20
    patch = seeded_model("lenet", n, seed=6)
    fcn = FCNLeNet(n)
    fcn.load_state_dict(patch.state_dict())
    x = _input(n + 12, n + 8, seed=7)
    with torch.no_grad():
        out = fcn(x)
        ref = patch(x)
    assert out.shape == ref.shape == (1, 2, 13, 9)
    torch.testing.assert_close(out[..., ::4, ::4], ref[..., ::4, ::4], rtol=0, atol=1e-5)
    mid = (ref[..., 4, 0] + ref[..., 8, 0]) / 2
    torch.testing.assert_close(out[..., 6, 0], mid, rtol=0, atol=1e-5)


def test_stride4_upsampling_holds_the_edge_value_past_the_last_sample():
    coarse = torch.tensor([[[[0.0, 4.0]]]])
    up = upsample_stride4(coarse, 1, 7)
    torch.testing.assert_close(up[0, 0, 0], torch.tensor([0.0, 1, 2, 3, 4, 4, 4]))


@pytest.mark.parametrize(
    ("name", "canonical"),
    [
        ("dilated_fcn_lenet", "dilated_fcn_lenet"),
        ("DilatedFCNLeNet", "dilated_fcn_lenet"),
        ("dilated", "dilated_fcn_lenet"),
        ("dilated-fcn", "dilated_fcn_lenet"),
        ("lenet", "lenet"),
        ("LeNet", "lenet"),
        ("lenet_patch", "lenet"),
        ("fcn_lenet", "fcn_lenet"),
        ("FCNLeNet", "fcn_lenet"),
    ],
)
def test_model_type_spellings_resolve_to_the_canonical_name(name, canonical):
    assert canonical_model_type(name) == canonical
    assert build_model(name, 20).model_type == canonical


def test_unknown_model_type_is_a_config_error_listing_the_valid_names():
    with pytest.raises(ConfigError, match="resnet18") as e:
        build_model("resnet18", 60)
    for name in MODEL_TYPES:
        assert name in str(e.value)


@pytest.mark.parametrize("n", [18, 15, 12, 0, -4, "60", True, 60.0])
def test_input_size_must_be_an_int_divisible_by_4_and_at_least_16(n):
    with pytest.raises(ConfigError, match="input_size"):
        build_model("dilated_fcn_lenet", n)


def test_input_smaller_than_the_receptive_field_is_a_value_error():
    with pytest.raises(ValueError, match="H, W >= 20"):
        DilatedFCNLeNet(20)(torch.zeros(1, 1, 19, 40))


def test_conv_flops_count_twice_the_multiply_accumulates_of_each_layer():
    n = 60  # 60 -> 56 -> 48 -> 4 -> 2 -> 1 cells
    expected = 2 * (
        56 * 56 * 6 * 1 * 25
        + 48 * 48 * 16 * 6 * 25
        + 4 * 4 * 120 * 16 * 144
        + 2 * 2 * 21 * 120 * 4
        + 1 * 1 * 2 * 21 * 4
    )
    assert conv_flops(DilatedFCNLeNet(n), n, n) == expected
    lenet = LeNetPatch(n)
    assert conv_flops(lenet, n + 1, n + 2) == 6 * conv_flops(lenet, n, n)

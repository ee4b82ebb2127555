"""Checkpoints: config.yml + model.pkl round trip, the paper's layout, every failure named."""

from __future__ import annotations

import io
import pickle
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml
from learning_helpers import random_trinary, seeded_model

from navstack.errors import CheckpointError
from navstack.learning.checkpoint import ModelConfig, load_checkpoint, save_checkpoint
from navstack.learning.segmentation import segment

N = 20
PAPER_TRAINING_KEYS = {"learning_rate": 0.025, "epochs": 10, "batch_size": 32, "weight": 2.0}


def _paper_state(n: int = 60, seed: int = 0) -> dict[str, torch.Tensor]:
    """Random tensors with the dilated net's names and shapes, as a plain dict."""
    return dict(seeded_model("dilated_fcn_lenet", n, seed=seed).state_dict())


def _write(directory: Path, config: object, state: object = None, *, legacy: bool = False) -> Path:
    directory.mkdir(parents=True, exist_ok=True)
    (directory / "config.yml").write_text(
        config if isinstance(config, str) else yaml.safe_dump(config)
    )
    if state is not None:
        buf = io.BytesIO()
        if legacy:
            torch.save(state, buf, _use_new_zipfile_serialization=False)
        else:
            torch.save(state, buf)
        (directory / "model.pkl").write_bytes(buf.getvalue())
    return directory


def _config(**over: object) -> dict:
    return {"input_size": N, "model_type": "dilated_fcn_lenet", **over}


def test_saved_checkpoint_loads_back_the_same_weights_and_config(tmp_path):
    model = seeded_model("dilated_fcn_lenet", N, seed=1)
    config = ModelConfig.of_model(model, resolution=0.1, epochs=3, val_ap=0.55)
    save_checkpoint(tmp_path / "ckpt", model, config, {"note": "first"})
    loaded, cfg = load_checkpoint(tmp_path / "ckpt")
    assert (cfg.input_size, cfg.model_type, cfg.resolution) == (N, "dilated_fcn_lenet", 0.1)
    assert cfg.extra == {"epochs": 3, "val_ap": 0.55, "note": "first"}
    for k, v in model.state_dict().items():
        torch.testing.assert_close(loaded.state_dict()[k], v, rtol=0, atol=0)
    assert not loaded.training


@pytest.mark.parametrize("model_type", ["dilated_fcn_lenet", "DilatedFCNLeNet", "dilated"])
@pytest.mark.parametrize("legacy", [False, True])
def test_the_papers_published_layout_loads_and_segments_unchanged(tmp_path, model_type, legacy):
    state = _paper_state(60, seed=2)
    config = {"input_size": 60, "model_type": model_type, **PAPER_TRAINING_KEYS}
    _write(tmp_path, config, state, legacy=legacy)
    model, cfg = load_checkpoint(tmp_path)
    assert (cfg.input_size, cfg.model_type, cfg.resolution) == (60, "dilated_fcn_lenet", 0.05)
    assert cfg.extra == PAPER_TRAINING_KEYS
    reference = seeded_model("dilated_fcn_lenet", 60, seed=2)
    t = random_trinary(12, 14, seed=3)
    np.testing.assert_array_equal(
        segment(model, t, orientations=4), segment(reference, t, orientations=4)
    )


@pytest.mark.parametrize("model_type", ["lenet", "fcn_lenet"])
def test_baseline_checkpoints_round_trip(tmp_path, model_type):
    model = seeded_model(model_type, N, seed=4)
    save_checkpoint(tmp_path / model_type, model)
    loaded, cfg = load_checkpoint(tmp_path / model_type)
    assert type(loaded) is type(model) and cfg.model_type == model_type


def test_saving_into_an_existing_directory_replaces_the_files_and_keeps_others(tmp_path):
    (tmp_path / "train_log.json").write_text("{}")
    save_checkpoint(tmp_path, seeded_model("dilated_fcn_lenet", N, seed=5))
    save_checkpoint(tmp_path, seeded_model("dilated_fcn_lenet", 24, seed=6))
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "config.yml",
        "model.pkl",
        "train_log.json",
    ]
    assert load_checkpoint(tmp_path)[1].input_size == 24


def test_a_new_checkpoint_directory_appears_whole_with_no_temporary_files(tmp_path):
    save_checkpoint(tmp_path / "a" / "ckpt", seeded_model("lenet", N))
    assert [p.name for p in (tmp_path / "a").iterdir()] == ["ckpt"]
    assert sorted(p.name for p in (tmp_path / "a" / "ckpt").iterdir()) == [
        "config.yml",
        "model.pkl",
    ]


def test_extra_values_are_written_as_plain_yaml(tmp_path):
    extra = {"shape": (3, 4), "ap": np.float32(0.5), "path": tmp_path / "x"}
    save_checkpoint(tmp_path / "c", seeded_model("lenet", N), None, extra)
    doc = yaml.safe_load((tmp_path / "c" / "config.yml").read_text())
    assert doc["shape"] == [3, 4] and doc["ap"] == 0.5 and doc["path"] == str(tmp_path / "x")


def test_save_rejects_a_config_that_does_not_describe_the_model(tmp_path):
    config = ModelConfig(24, "dilated_fcn_lenet")
    with pytest.raises(CheckpointError, match="input_size 24"):
        save_checkpoint(tmp_path / "c", seeded_model("dilated_fcn_lenet", N), config)


def test_a_wrapped_or_data_parallel_state_dict_loads(tmp_path):
    state = {f"module.{k}": v for k, v in seeded_model("dilated_fcn_lenet", N).state_dict().items()}
    _write(tmp_path, _config(), {"state_dict": state})
    assert load_checkpoint(tmp_path)[1].model_type == "dilated_fcn_lenet"


# -- failures name the file and the tensor ---------------------------------------------------


def test_missing_directory_is_a_checkpoint_error(tmp_path):
    with pytest.raises(CheckpointError, match="does not exist"):
        load_checkpoint(tmp_path / "nope")


def test_missing_config_is_a_checkpoint_error_naming_config_yml(tmp_path):
    with pytest.raises(CheckpointError, match=r"config\.yml: missing"):
        load_checkpoint(tmp_path)


def test_missing_weights_is_a_checkpoint_error_naming_model_pkl(tmp_path):
    _write(tmp_path, _config())
    with pytest.raises(CheckpointError, match=r"model\.pkl: missing"):
        load_checkpoint(tmp_path)


def test_corrupt_weights_are_a_checkpoint_error(tmp_path):
    _write(tmp_path, _config())
    for payload in (b"", b"not a torch file at all", b"PK\x03\x04broken zip"):
        (tmp_path / "model.pkl").write_bytes(payload)
        with pytest.raises(CheckpointError, match=r"model\.pkl: corrupt"):
            load_checkpoint(tmp_path)


def test_a_truncated_torch_file_is_a_checkpoint_error(tmp_path):
    _write(tmp_path, _config(), seeded_model("dilated_fcn_lenet", N).state_dict())
    data = (tmp_path / "model.pkl").read_bytes()
    (tmp_path / "model.pkl").write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match=r"model\.pkl: corrupt"):
        load_checkpoint(tmp_path)


def test_a_pickled_module_is_refused_as_not_weights_only(tmp_path):
    _write(tmp_path, _config(), seeded_model("dilated_fcn_lenet", N))  # whole nn.Module
    with pytest.raises(CheckpointError, match="weights-only.*DilatedFCNLeNet"):
        load_checkpoint(tmp_path)


@pytest.mark.filterwarnings("ignore:Detected pickle protocol")
def test_a_plain_pickle_is_not_a_torch_file(tmp_path):
    _write(tmp_path, _config())
    (tmp_path / "model.pkl").write_bytes(pickle.dumps({"conv1.weight": [1.0]}))
    with pytest.raises(CheckpointError, match=r"model\.pkl: corrupt or not a torch file"):
        load_checkpoint(tmp_path)


def test_a_missing_tensor_is_named(tmp_path):
    state = dict(seeded_model("dilated_fcn_lenet", N).state_dict())
    del state["fc2.bias"]
    _write(tmp_path, _config(), state)
    with pytest.raises(CheckpointError, match=r"model\.pkl: tensor 'fc2.bias' missing"):
        load_checkpoint(tmp_path)


def test_an_unexpected_tensor_is_named(tmp_path):
    state = dict(seeded_model("dilated_fcn_lenet", N).state_dict())
    state["fc4.weight"] = torch.zeros(2)
    _write(tmp_path, _config(), state)
    with pytest.raises(CheckpointError, match="unexpected tensor 'fc4.weight'"):
        load_checkpoint(tmp_path)


def test_a_wrong_tensor_shape_is_named_with_both_shapes(tmp_path):
    _write(tmp_path, _config(input_size=24), seeded_model("dilated_fcn_lenet", N).state_dict())
    with pytest.raises(
        CheckpointError,
        match=r"'fc1.weight' has shape \[120, 16, 2, 2\], expected \[120, 16, 3, 3\]",
    ):
        load_checkpoint(tmp_path)


def test_a_shape_mismatch_hints_at_the_model_type_the_tensors_fit(tmp_path):
    _write(tmp_path, _config(model_type="lenet"), seeded_model("dilated_fcn_lenet", N).state_dict())
    with pytest.raises(CheckpointError, match="fit model_type 'dilated_fcn_lenet'"):
        load_checkpoint(tmp_path)


def test_non_finite_weights_are_a_checkpoint_error(tmp_path):
    state = dict(seeded_model("dilated_fcn_lenet", N).state_dict())
    state["conv1.bias"] = state["conv1.bias"].clone()
    state["conv1.bias"][0] = float("nan")
    _write(tmp_path, _config(), state)
    with pytest.raises(CheckpointError, match="'conv1.bias' holds NaN"):
        load_checkpoint(tmp_path)


def test_an_unknown_model_type_is_a_checkpoint_error_listing_valid_names(tmp_path):
    _write(tmp_path, _config(model_type="resnet18"), {})
    with pytest.raises(
        CheckpointError, match=r"config\.yml: 'model_type'.*dilated_fcn_lenet, lenet, fcn_lenet"
    ):
        load_checkpoint(tmp_path)


@pytest.mark.parametrize("size", [62, "sixty", 8, True, None])
def test_a_bad_input_size_is_a_checkpoint_error(tmp_path, size):
    _write(tmp_path, _config(input_size=size), {})
    with pytest.raises(CheckpointError, match=r"config\.yml: 'input_size'"):
        load_checkpoint(tmp_path)


def test_a_missing_key_suggests_a_misspelt_one(tmp_path):
    _write(tmp_path, {"input_sise": N, "model_type": "dilated"}, {})
    with pytest.raises(CheckpointError, match="'input_size': missing key.*input_sise"):
        load_checkpoint(tmp_path)


@pytest.mark.parametrize("text", ["input_size: [60\n", "- 60\n- dilated\n"])
def test_a_config_that_is_not_a_yaml_mapping_is_a_checkpoint_error(tmp_path, text):
    _write(tmp_path, text, {})
    with pytest.raises(CheckpointError, match=r"config\.yml"):
        load_checkpoint(tmp_path)


def test_a_bad_resolution_is_a_checkpoint_error(tmp_path):
    _write(tmp_path, _config(resolution=-0.05), {})
    with pytest.raises(CheckpointError, match="'resolution'"):
        load_checkpoint(tmp_path)


def test_a_config_edited_between_loads_is_read_again(tmp_path: Path):
    """Parsed configs are reused while the file's text is the same, never after it changes."""
    model = seeded_model("dilated_fcn_lenet", 20, seed=3)
    ckpt = save_checkpoint(tmp_path / "ckpt", model, ModelConfig.of_model(model, resolution=0.05))
    _, first = load_checkpoint(ckpt)
    first.extra["note"] = "written by a caller"
    _, again = load_checkpoint(ckpt)
    assert again.resolution == first.resolution == 0.05
    assert "note" not in again.extra  # each load its own extra
    path = ckpt / "config.yml"
    path.write_text(path.read_text().replace("resolution: 0.05", "resolution: 0.1"))
    _, edited = load_checkpoint(ckpt)
    assert edited.resolution == 0.1
    path.write_text(path.read_text().replace("input_size", "input_sise"))
    with pytest.raises(CheckpointError, match="input_size"):
        load_checkpoint(ckpt)

"""Hostile checkpoints: any bytes in config.yml or model.pkl give a model or one
CheckpointError naming the file; no value asks for unbounded memory."""

from __future__ import annotations

import re
import shutil

import pytest
from hostile_helpers import HOSTILE, MemoryBound, alias_bomb, mutated, one_line
from hypothesis import given
from hypothesis import strategies as st

from navstack.errors import CheckpointError, NavstackError
from navstack.layers.learned import BUNDLED_MODEL
from navstack.learning import checkpoint as checkpoint_mod
from navstack.learning.checkpoint import load_checkpoint

CONFIG = (BUNDLED_MODEL / "config.yml").read_bytes()


@pytest.fixture
def ckpt(tmp_path):
    root = tmp_path / "model"
    root.mkdir()
    shutil.copy(BUNDLED_MODEL / "model.pkl", root / "model.pkl")
    (root / "config.yml").write_bytes(CONFIG)
    return root


def with_config(root, text: str):
    (root / "config.yml").write_text(text)
    return root / "config.yml"


@pytest.mark.parametrize(
    ("extra", "problem"),
    [
        ("resolution: 1.0e-4\n", "'resolution': resolution must be in [0.001, 10] metres"),
        ("resolution: .nan\n", "'resolution'"),
        ("resolution: 1.0e+300\n", "'resolution'"),
        ("input_size: 60\n", "duplicate key 'input_size'"),
    ],
)
def test_a_checkpoint_config_asking_too_much_or_twice_is_refused(ckpt, extra, problem):
    text = CONFIG.decode().replace("resolution: 0.05\n", "")
    path = with_config(ckpt, text + extra)
    with pytest.raises(CheckpointError) as err:
        load_checkpoint(ckpt)
    msg = one_line(err.value, path)
    assert problem in msg


@pytest.mark.parametrize(
    ("old", "new"), [("calibration:", "calibratoin:"), ("resolution: 0.05", "resolutoin: 0.05")]
)
def test_a_misspelt_optional_key_is_refused_not_taken_for_a_training_key(ckpt, old, new):
    # silently ignored, the first would turn calibration off, the second the resolution to 0.05
    path = with_config(ckpt, CONFIG.decode().replace(old, new, 1))
    with pytest.raises(CheckpointError) as err:
        load_checkpoint(ckpt)
    key = new.split(":")[0]
    assert f"'{key}': unknown key (did you mean {old.split(':')[0]}?)" in one_line(err.value, path)


def test_a_huge_input_size_is_refused_before_any_network_is_built(ckpt):
    text = re.sub(r"(?m)^input_size: \d+$", "input_size: 1000000", CONFIG.decode())
    assert "input_size: 1000000" in text
    path = with_config(ckpt, text)
    with MemoryBound(50), pytest.raises(CheckpointError, match="'input_size'.*<= 1024"):
        load_checkpoint(ckpt)
    assert path.exists()


def test_a_non_utf8_config_and_an_alias_bomb_are_one_line_each(ckpt):
    path = ckpt / "config.yml"
    path.write_bytes(CONFIG + b"# \xff\n")
    with pytest.raises(CheckpointError, match="not UTF-8"):
        load_checkpoint(ckpt)
    path.write_text(CONFIG.decode() + alias_bomb(key="notes"))
    with MemoryBound(50), pytest.raises(CheckpointError, match="alias bomb"):
        load_checkpoint(ckpt)


def test_a_model_pkl_over_the_size_limit_is_refused_before_torch_reads_it(ckpt, monkeypatch):
    monkeypatch.setattr(checkpoint_mod, "MAX_WEIGHTS_BYTES", 1000)
    with pytest.raises(CheckpointError, match="over the limit of 1000"):
        load_checkpoint(ckpt)


def test_a_checkpoint_saved_here_gets_the_umask_permissions(tmp_path):
    import os

    model, cfg = load_checkpoint(BUNDLED_MODEL)
    out = checkpoint_mod.save_checkpoint(tmp_path / "new", model, cfg)
    mask = os.umask(0o022)
    os.umask(mask)
    assert out.stat().st_mode & 0o777 == 0o777 & ~mask
    assert (out / "model.pkl").stat().st_mode & 0o777 == 0o666 & ~mask


@HOSTILE
@given(data=st.one_of(st.binary(max_size=300), mutated(CONFIG)))
def test_any_bytes_as_config_yml_give_a_model_or_one_checkpoint_error(ckpt, data):
    (ckpt / "config.yml").write_bytes(data)
    with MemoryBound(300):
        try:
            load_checkpoint(ckpt)
        except NavstackError as e:
            assert isinstance(e, CheckpointError)
            one_line(e, ckpt)  # config.yml, or model.pkl when the network it names differs


WEIGHTS = (BUNDLED_MODEL / "model.pkl").read_bytes()


@HOSTILE
@given(
    data=st.one_of(
        st.binary(max_size=300),
        st.builds(lambda cut: WEIGHTS[:cut], st.integers(0, len(WEIGHTS))),
        mutated(WEIGHTS[:4000]),
    )
)
def test_any_bytes_as_model_pkl_give_a_model_or_one_checkpoint_error(ckpt, data):
    (ckpt / "model.pkl").write_bytes(data)
    with MemoryBound(300):
        try:
            load_checkpoint(ckpt)
        except NavstackError as e:
            assert isinstance(e, CheckpointError)
            one_line(e, ckpt / "model.pkl")

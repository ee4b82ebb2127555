"""The robot's memory file: exact round trips, atomic writes, and bad files named in one line."""

from __future__ import annotations

import io
import pickle

import numpy as np
import pytest

from navstack.errors import NavstackError
from navstack.memory import LayerMemory, Memory, load_memory, save_memory


def _memory() -> Memory:
    weights = {"w": np.arange(6, dtype=np.float32).reshape(2, 3) / 7, "b": np.zeros(0)}
    return Memory(
        {
            "bumper_layer": LayerMemory("bumper", {"points": [[1.0 / 3, 2.5], [0.1, -4.0]]}),
            "learned_layer": LayerMemory(
                "learned", {"resolution": 0.05, "model_type": "x", "weights": weights}
            ),
        }
    )


def test_a_saved_memory_loads_back_exactly(tmp_path):
    path = save_memory(tmp_path / "memory.npz", _memory())
    got = load_memory(path)
    assert set(got.layers) == {"bumper_layer", "learned_layer"}
    assert got.layers["bumper_layer"] == _memory().layers["bumper_layer"]
    w = got.layers["learned_layer"].state["weights"]
    np.testing.assert_array_equal(w["w"], _memory().layers["learned_layer"].state["weights"]["w"])
    assert w["w"].dtype == np.float32 and w["b"].shape == (0,)


def test_saving_replaces_the_file_and_leaves_no_temporary_file(tmp_path):
    save_memory(tmp_path / "memory.npz", _memory())
    save_memory(tmp_path / "memory.npz", _memory().only(["bumper_layer"]))
    assert [p.name for p in tmp_path.iterdir()] == ["memory.npz"]
    assert set(load_memory(tmp_path / "memory.npz").layers) == {"bumper_layer"}


def test_an_empty_memory_is_false_and_round_trips(tmp_path):
    assert not Memory()
    assert load_memory(save_memory(tmp_path / "m.npz", Memory())) == Memory()


@pytest.mark.parametrize(
    "state",
    [{"x": float("nan")}, {"x": object()}, {"x": np.array([object()])}, {1: 2}],
)
def test_what_cannot_be_written_faithfully_is_refused_before_writing(tmp_path, state):
    with pytest.raises(TypeError, match="layer"):
        save_memory(tmp_path / "m.npz", Memory({"layer": LayerMemory("t", state)}))
    assert not (tmp_path / "m.npz").exists()


def _pickled_npz() -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **{"memory.json": np.array([{"evil": 1}], dtype=object)})
    return buf.getvalue()


@pytest.mark.parametrize(
    ("content", "why"),
    [
        (b"", "not a navstack memory file"),
        (b"garbage bytes", "not a navstack memory file"),
        (pickle.dumps({"a": 1}), "not a navstack memory file"),
        (_pickled_npz(), "not a navstack memory file"),
    ],
)
def test_a_file_that_is_not_a_memory_is_named_in_one_line(tmp_path, content, why):
    path = tmp_path / "bad.npz"
    path.write_bytes(content)
    with pytest.raises(NavstackError, match=rf"bad\.npz: {why}") as err:
        load_memory(path)
    assert "\n" not in str(err.value)


def test_a_truncated_memory_file_is_refused(tmp_path):
    path = save_memory(tmp_path / "m.npz", _memory())
    path.write_bytes(path.read_bytes()[:-40])
    with pytest.raises(NavstackError, match=r"m\.npz: not a navstack memory file"):
        load_memory(path)


def test_a_missing_memory_file_is_named(tmp_path):
    with pytest.raises(NavstackError, match=r"none\.npz: no such memory file"):
        load_memory(tmp_path / "none.npz")


def test_a_memory_file_of_another_format_is_refused(tmp_path):
    buf = io.BytesIO()
    doc = b'{"format": "other/9", "layers": {}}'
    np.savez(buf, **{"memory.json": np.frombuffer(doc, dtype=np.uint8)})
    (tmp_path / "m.npz").write_bytes(buf.getvalue())
    with pytest.raises(NavstackError, match="format is not 'navstack.memory/1'"):
        load_memory(tmp_path / "m.npz")


def test_the_experience_in_a_memory_round_trips_exactly(tmp_path):
    from navstack.experience import CollisionExample

    ex = (
        CollisionExample(time=1.5, pose=(1.0, 2.0, 0.3), point=(1.2, 2.1), direction=(1.0, 0.0)),
        CollisionExample(
            time=2.0,
            pose=(0.1, 0.2, -3.0),
            point=(0.1 / 3, 0.2),
            direction=(0.0, 1.0),
            label=0,
            world="room",
        ),
    )
    got = load_memory(save_memory(tmp_path / "m.npz", Memory({}, ex)))
    assert got.experience == ex and bool(got)
    assert got.only([]).experience == ex  # choosing layers keeps the experience


def test_a_text_file_is_not_a_memory_archive(tmp_path):
    path = tmp_path / "m.npz"
    path.write_text("points: [[1, 2]]\n")
    with pytest.raises(NavstackError, match=r"m\.npz: not a navstack memory file \(not an \.npz"):
        load_memory(path)

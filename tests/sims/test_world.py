"""The world file: save and load round trips, and errors that name the file."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from navstack.errors import ScenarioError
from sims.world import World
from sims.worlds import generate_world


def test_world_survives_a_save_load_round_trip(tmp_path: Path) -> None:
    w = generate_world("living_room", 2)
    w.save(tmp_path / "world.json")
    loaded = World.load(tmp_path / "world.json")
    # The file keeps 6 decimals: the loaded world is the saved one to 1e-6 m, and from then
    # on a fixed point of save/load.
    assert loaded.to_dict() == w.to_dict()
    loaded.save(tmp_path / "again.json")
    assert World.load(tmp_path / "again.json") == loaded
    assert (tmp_path / "again.json").read_bytes() == (tmp_path / "world.json").read_bytes()
    for a, b in zip(w.parts(), loaded.parts(), strict=True):
        assert a.name == b.name and a.kind == b.kind and a.transparent == b.transparent
        assert np.allclose(a.points, b.points, atol=1e-6)


@pytest.mark.parametrize(
    ("text", "what"),
    [
        ("{not json", "not valid JSON"),
        (json.dumps({"name": "x"}), "missing key"),
        ("[1, 2]", "malformed"),
        ("WIDTH", "malformed"),
        ("PARAMS", "malformed"),
    ],
)
def test_malformed_world_file_is_a_scenario_error_naming_the_file(
    tmp_path: Path, text: str, what: str
) -> None:
    d = generate_world("bathroom", 0).to_dict()
    if text == "WIDTH":
        d["width"] = "wide"
        text = json.dumps(d)
    elif text == "PARAMS":
        d["items"][0]["params"] = [1.0]
        text = json.dumps(d)
    path = tmp_path / "broken" / "world.json"
    path.parent.mkdir()
    path.write_text(text)
    with pytest.raises(ScenarioError, match=what) as err:
        World.load(path)
    assert str(path) in str(err.value)


def test_missing_world_file_is_a_scenario_error_naming_the_file(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match="world.json: world file not found"):
        World.load(tmp_path / "world.json")

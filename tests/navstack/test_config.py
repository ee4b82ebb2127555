"""Stack config: YAML to typed dataclasses, errors naming file and key, building the costmap."""

from __future__ import annotations

import textwrap
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
import pytest

from navstack.config import (
    CostmapConfig,
    StackConfig,
    build_costmap,
    config_from_dict,
    from_dict,
    load_config,
)
from navstack.costmap import LETHAL_OBSTACLE
from navstack.errors import ConfigError
from navstack.grid import GridInfo, OccupancyGrid
from navstack.layers.bumper import BumperLayer
from navstack.layers.inflation import InflationLayer

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


def _write(tmp_path: Path, text: str, name: str = "x.yaml") -> str:
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return str(path)


def _plugins(*entries: str) -> str:
    body = "".join(f"    - {e}\n" for e in entries)
    return f"costmap:\n  plugins:\n{body}"


@pytest.mark.parametrize("name", ["baseline.yaml", "bumper.yaml"])
def test_the_shipped_configs_load(name):
    config = load_config(CONFIGS / name)
    assert isinstance(config, StackConfig)
    assert config.costmap.plugins[0].type == "static"
    assert config.costmap.plugins[-1].type == "inflation"


def test_the_bumper_config_adds_a_bumper_layer_between_the_map_and_inflation():
    types = [p.type for p in load_config(CONFIGS / "bumper.yaml").costmap.plugins]
    assert types == ["static", "bumper", "inflation"]


def test_memory_across_runs_is_not_a_stack_setting(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("bumper_persist_across_runs: true\n")
    with pytest.raises(ConfigError, match=r"bumper_persist_across_runs: no longer .*memory:"):
        load_config(path)


def test_an_empty_config_gives_the_defaults():
    config = config_from_dict(None)
    assert config == StackConfig()
    assert config.costmap.robot_radius == 0.275
    assert [p.type for p in config.costmap.plugins] == ["static", "inflation"]


def test_a_misspelt_layer_parameter_names_its_path_and_the_nearest_key(tmp_path):
    path = _write(
        tmp_path,
        _plugins("{name: s, type: static}", "{name: i, type: inflation, inflation_radiuss: 0.5}"),
    )
    with pytest.raises(ConfigError) as err:
        load_config(path)
    assert str(err.value) == (
        f"{path}: costmap.plugins[1].inflation_radiuss: unknown key "
        "(did you mean inflation_radius?)"
    )


def test_a_misspelt_section_suggests_the_section():
    with pytest.raises(ConfigError, match=r"^c.yaml: contoller: unknown key \(did you mean"):
        config_from_dict({"contoller": {}}, "c.yaml")


def test_an_unknown_key_without_a_close_match_lists_the_valid_keys():
    with pytest.raises(ConfigError, match=r"costmap.zzz: unknown key \(valid keys: robot_radius"):
        config_from_dict({"costmap": {"zzz": 1}}, "c.yaml")


def test_a_wrong_type_says_what_was_expected():
    with pytest.raises(ConfigError) as err:
        config_from_dict({"costmap": {"robot_radius": "abc"}}, "configs/x.yaml")
    assert str(err.value) == "configs/x.yaml: costmap.robot_radius: expected float, got 'abc'"


def test_an_int_is_accepted_for_a_float():
    config = config_from_dict({"costmap": {"robot_radius": 1}})
    assert config.costmap.robot_radius == 1.0 and isinstance(config.costmap.robot_radius, float)


def test_a_bool_is_not_accepted_as_a_number():
    with pytest.raises(ConfigError, match=r"behavior.max_recoveries: expected int, got True"):
        config_from_dict({"behavior": {"max_recoveries": True}})
    with pytest.raises(ConfigError, match="expected float, got False"):
        config_from_dict({"costmap": {"robot_radius": False}})


def test_a_float_is_not_accepted_for_an_int():
    with pytest.raises(ConfigError, match=r"expected int, got 2\.5"):
        config_from_dict({"behavior": {"max_recoveries": 2.5}})


def test_exponent_floats_without_a_dot_read_as_numbers(tmp_path):
    path = _write(tmp_path, "costmap:\n  robot_radius: 3e-1\n")
    assert load_config(path).costmap.robot_radius == pytest.approx(0.3)


def test_an_unknown_layer_type_lists_the_known_types(tmp_path):
    path = _write(tmp_path, _plugins("{name: l, type: lerned}"))
    with pytest.raises(ConfigError) as err:
        load_config(path)
    msg = str(err.value)
    assert msg.startswith(f"{path}: costmap.plugins[0].type: unknown layer type 'lerned'")
    assert "bumper, inflation, learned, obstacle, static" in msg


def test_a_plugin_without_type_is_refused():
    with pytest.raises(ConfigError, match=r"costmap.plugins\[0\].type: missing key"):
        config_from_dict({"costmap": {"plugins": [{"name": "a"}]}}, "c.yaml")


def test_two_plugins_with_one_name_are_refused():
    plugins = [{"name": "a", "type": "static"}, {"name": "a", "type": "inflation"}]
    with pytest.raises(ConfigError, match=r"c.yaml: costmap.plugins\[1\].name 'a' is used twice"):
        config_from_dict({"costmap": {"plugins": plugins}}, "c.yaml")


def test_a_layer_parameter_out_of_range_names_the_file_and_key():
    plugins = [{"name": "i", "type": "inflation", "inflation_radius": -1}]
    with pytest.raises(ConfigError) as err:
        config_from_dict({"costmap": {"plugins": plugins}}, "c.yaml")
    assert str(err.value) == ("c.yaml: costmap.plugins[0].inflation_radius must be > 0, got -1.0")


def test_a_bad_combination_suggests_the_nearest_method():
    plugins = [{"name": "b", "type": "bumper", "combination": "maximum"}]
    with pytest.raises(ConfigError, match=r"plugins\[0\].combination: expected one of .*'max'"):
        config_from_dict({"costmap": {"plugins": plugins}}, "c.yaml")


def test_a_yaml_syntax_error_names_the_file_and_line(tmp_path):
    path = _write(tmp_path, "costmap:\n  robot_radius: 0.3\n  plugins: [a, b\nplanner: {}\n")
    with pytest.raises(ConfigError, match=rf"^{path}:4:\d+: invalid YAML"):
        load_config(path)


def test_a_duplicate_yaml_key_is_an_error(tmp_path):
    path = _write(tmp_path, "costmap:\n  robot_radius: 0.3\n  robot_radius: 0.4\n")
    with pytest.raises(ConfigError, match=rf"^{path}:3:\d+: invalid YAML: duplicate key"):
        load_config(path)


def test_a_missing_config_file_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="no such config file"):
        load_config(tmp_path / "nope.yaml")


def test_a_section_that_is_not_a_mapping_is_refused():
    with pytest.raises(ConfigError, match=r"c.yaml: planner: expected a mapping, got 3"):
        config_from_dict({"planner": 3}, "c.yaml")


@dataclass(frozen=True)
class _LearnedLikeParams:
    """The shape the learned layer's params will have."""

    model: str | None = None
    threshold: float = 0.5
    orientations: int = 8
    graded: bool = False
    online: bool = False


@dataclass(frozen=True)
class _Nested:
    mode: Literal["a", "b"] = "a"
    pair: tuple[float, float] = (0.0, 0.0)
    items: tuple[int, ...] = ()
    inner: _LearnedLikeParams = field(default_factory=_LearnedLikeParams)


def test_optional_strings_literals_tuples_and_nested_dataclasses_convert():
    got = from_dict(
        _Nested,
        {"mode": "b", "pair": [1, 2.5], "items": [1, 2], "inner": {"model": "m", "threshold": 1}},
        path="x",
        source="s.yaml",
    )
    assert got == _Nested("b", (1.0, 2.5), (1, 2), _LearnedLikeParams(model="m", threshold=1.0))
    assert from_dict(_LearnedLikeParams, {"model": None}).model is None


def test_nested_errors_carry_the_full_path():
    with pytest.raises(ConfigError, match=r"^s.yaml: x.inner.orientations: expected int"):
        from_dict(_Nested, {"inner": {"orientations": "8"}}, path="x", source="s.yaml")
    with pytest.raises(ConfigError, match=r"^s.yaml: x.items\[1\]: expected int, got 'z'"):
        from_dict(_Nested, {"items": [1, "z"]}, path="x", source="s.yaml")
    with pytest.raises(ConfigError, match=r"^s.yaml: x.pair: expected a list of 2 items"):
        from_dict(_Nested, {"pair": [1.0]}, path="x", source="s.yaml")


def test_build_costmap_makes_the_layers_in_order_with_their_params():
    info = GridInfo(resolution=0.05, width=30, height=20)
    data = np.zeros(info.shape, dtype=np.float32)
    data[10, 15] = 1.0
    grid = OccupancyGrid(info, data)
    config = load_config(CONFIGS / "bumper.yaml")
    lc = build_costmap(config, grid)
    names = [layer.name for layer in lc.layers]
    assert names == ["static_layer", "bumper_layer", "inflation_layer"]
    assert isinstance(lc.layer("bumper_layer"), BumperLayer)
    inflation = lc.layer("inflation_layer")
    assert isinstance(inflation, InflationLayer) and inflation.params.inflation_radius == 0.55
    # The costmap plans with the radius plus Nav2-style footprint padding.
    assert lc.info == info and lc.robot_radius == pytest.approx(0.275 + 0.03)
    lc.update()
    assert lc.costs[10, 15] == LETHAL_OBSTACLE and lc.costs[10, 17] > 0


def test_build_costmap_accepts_the_costmap_section_alone():
    info = GridInfo(resolution=0.1, width=5, height=5)
    lc = build_costmap(CostmapConfig(), OccupancyGrid(info, np.zeros(info.shape)))
    assert [layer.type_name for layer in lc.layers] == ["static", "inflation"]


def test_behaviour_parameters_out_of_range_are_refused(tmp_path):
    path = tmp_path / "b.yaml"
    path.write_text("behavior:\n  backup_distance: -1\n")
    with pytest.raises(ConfigError, match="behavior.backup_distance must be > 0"):
        load_config(path)


def test_a_smoother_rate_other_than_the_controller_rate_is_refused(tmp_path):
    path = tmp_path / "r.yaml"
    path.write_text("controller:\n  controller_frequency: 20.0\n")
    with pytest.raises(ConfigError, match="smoother.rate_hz"):
        load_config(path)


def test_a_relative_model_path_is_relative_to_the_config_file(tmp_path):
    sub = tmp_path / "cfg"
    sub.mkdir()
    path = sub / "l.yaml"
    path.write_text(
        "costmap:\n  plugins:\n    - {name: s, type: static}\n"
        "    - {name: l, type: learned, model: models/m}\n"
    )
    learned = load_config(path).costmap.plugins[1].params
    assert learned.model == str(sub / "models" / "m")

"""Hostile configs and YAML: every bad input is one NavstackError line naming the file and
the key, within a bound of memory and time, never another exception."""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from hostile_helpers import HOSTILE, MemoryBound, alias_bomb, hostile_bytes, one_line
from hypothesis import given

from navstack.config import load_config
from navstack.errors import ConfigError, NavstackError
from navstack.limits import MAX_QUOTE, MAX_YAML_BYTES, MAX_YAML_DEPTH, MAX_YAML_NODES
from navstack.schema import YamlProblem, load_yaml, parse_yaml

ROOT = Path(__file__).resolve().parents[2]
CONFIGS = sorted((ROOT / "configs").glob("*.yaml"))

# -- the YAML reader ---------------------------------------------------------------------------


def test_an_alias_bomb_is_refused_at_once_with_a_short_message(tmp_path):
    path = tmp_path / "bomb.yaml"
    path.write_text(alias_bomb())
    t0 = time.perf_counter()
    with MemoryBound(50), pytest.raises(ConfigError) as err:
        load_config(path)
    assert time.perf_counter() - t0 < 2.0
    msg = one_line(err.value, path)
    assert f"aliases expand to more than {MAX_YAML_NODES}" in msg


def test_a_few_aliases_are_still_fine():
    assert load_yaml("a: &x [1, 2]\nb: *x\nc: {<<: {d: 1}}\n") == {
        "a": [1, 2],
        "b": [1, 2],
        "c": {"d": 1},
    }


def test_an_alias_to_the_collection_it_is_in_is_refused():
    with pytest.raises(YamlProblem, match="refers to the collection it is in"):
        load_yaml("a: &a [1, *a]\n")


def test_nesting_deeper_than_the_limit_is_refused_before_python_recursion_fails():
    deep = "[" * 5000 + "]" * 5000
    with pytest.raises(YamlProblem, match=f"nested deeper than {MAX_YAML_DEPTH}"):
        load_yaml(deep)
    assert load_yaml("[" * 10 + "]" * 10) is not None


def test_a_yaml_file_larger_than_the_limit_is_refused_before_it_is_read(tmp_path):
    path = tmp_path / "big.yaml"
    path.write_bytes(b"# " + b"x" * MAX_YAML_BYTES + b"\n")
    with pytest.raises(ConfigError, match=f"larger than {MAX_YAML_BYTES} bytes"):
        load_config(path)


@pytest.mark.parametrize(
    ("text", "problem"),
    [
        ("a: 1\na: 2\n", "duplicate key 'a'"),
        ("{[1]: 2}\n", "a key must be a scalar"),
        ("x: " + "9" * 5000 + "\n", "integer string conversion"),
        ("d: 2001-13-45\n", "month must be in 1..12"),
        ("x: !!python/object:os.system {}\n", "could not determine a constructor"),
        ("\x00", "unacceptable character"),
    ],
)
def test_yaml_a_safe_loader_cannot_build_is_one_config_error(text, problem):
    with pytest.raises(ConfigError, match="f.yaml.*invalid YAML") as err:
        parse_yaml(text, "f.yaml")
    assert problem in str(err.value)


def test_a_non_utf8_byte_in_a_config_names_the_file_and_line(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_bytes(b"costmap:\n  robot_radius: 0.3 # caf\xe9\n")
    with pytest.raises(ConfigError) as err:
        load_config(path)
    assert one_line(err.value, path) == f"{path}:2: not UTF-8 text (byte 0xe9)"


def test_a_config_path_that_is_a_folder_is_one_config_error(tmp_path):
    with pytest.raises(ConfigError, match="is a folder, not a config file"):
        load_config(tmp_path)


# -- values ---------------------------------------------------------------------------------


def write_config(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "c.yaml"
    path.write_text(text)
    return path


INFLATION = "costmap:\n  plugins:\n    - {{name: static_layer, type: static}}\n" + (
    "    - {{name: inflation_layer, type: inflation, inflation_radius: {}}}\n"
)
LEARNED = "costmap:\n  plugins:\n    - {{name: static_layer, type: static}}\n" + (
    "    - {{name: learned_layer, type: learned, {}}}\n"
)


@pytest.mark.parametrize(
    ("text", "key", "problem"),
    [
        (INFLATION.format(".inf"), "costmap.plugins[1].inflation_radius", "finite number"),
        (INFLATION.format(".nan"), "costmap.plugins[1].inflation_radius", "finite number"),
        (INFLATION.format("-.inf"), "costmap.plugins[1].inflation_radius", "finite number"),
        (INFLATION.format("1e400"), "costmap.plugins[1].inflation_radius", "finite number"),
        (LEARNED.format("online_lr: .nan"), "costmap.plugins[1].online_lr", "finite number"),
        (LEARNED.format("online_lr: -0.1"), "costmap.plugins[1].online_lr", "must be > 0"),
        (LEARNED.format("online_lr: 0"), "costmap.plugins[1].online_lr", "must be > 0"),
        (LEARNED.format("orientations: 100000"), "costmap.plugins[1].orientations", "[1, 64]"),
        (LEARNED.format("online_steps: 10000000"), "costmap.plugins[1].online_steps", "10000]"),
        ("controller: {sim_dt: 1.0e-5}\n", "controller.sim_dt", "rollout steps"),
        ("controller: {vx_samples: 5000, vth_samples: 5000}\n", "controller.vx_samples", "limit"),
        ("controller: {max_vel_theta: .inf}\n", "controller.max_vel_theta", "finite"),
        ("costmap: {robot_radius: .nan}\n", "costmap.robot_radius", "finite"),
        ("costmap: {robot_radius: -0.3}\n", "costmap.robot_radius", "must be > 0"),
        ("planner: {tolerance: .inf}\n", "planner.tolerance", "finite"),
        ("planner: {smooth_max_iterations: 1000000000}\n", "planner.smooth_max", "100000]"),
        ("behavior: {progress_timeout: .inf}\n", "behavior.progress_timeout", "finite"),
        ("smoother: {max_accel: [.nan, 1.0]}\n", "smoother.max_accel", "finite"),
        (
            "costmap:\n  plugins:\n    - {name: o, type: obstacle, raytrace_max_range: 1.0e6}\n",
            "costmap.plugins[0].raytrace_max_range",
            "[0, 100] m",
        ),
    ],
)
def test_a_value_out_of_range_or_not_finite_names_file_and_key(tmp_path, text, key, problem):
    path = write_config(tmp_path, text)
    t0 = time.perf_counter()
    with pytest.raises(ConfigError) as err:
        load_config(path)
    assert time.perf_counter() - t0 < 2.0
    msg = one_line(err.value, path)
    assert msg.startswith(f"{path}: {key}"), msg
    assert problem in msg


def test_an_error_quotes_only_a_short_prefix_of_a_huge_value(tmp_path):
    path = write_config(tmp_path, "costmap: {robot_radius: '" + "x" * 100_000 + "'}\n")
    with pytest.raises(ConfigError) as err:
        load_config(path)
    msg = one_line(err.value, path)
    assert len(msg) < len(str(path)) + 60 + MAX_QUOTE + 20


def test_an_alias_bomb_in_a_used_key_is_refused_before_it_is_walked(tmp_path):
    path = write_config(tmp_path, alias_bomb(key="controller"))
    with MemoryBound(50), pytest.raises(ConfigError, match="alias bomb"):
        load_config(path)


# -- property: any bytes -------------------------------------------------------------------


@HOSTILE
@given(data=hostile_bytes(*(p.read_bytes() for p in CONFIGS)))
def test_any_bytes_as_a_config_give_a_config_or_one_navstack_error(tmp_path, data):
    path = tmp_path / "c.yaml"
    path.write_bytes(data)
    with MemoryBound(400):
        try:
            load_config(path)
        except NavstackError as e:
            one_line(e, path)

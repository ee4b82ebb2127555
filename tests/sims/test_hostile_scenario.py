"""Hostile scenarios: every bad value is one ScenarioError naming the file and key before any
run; starts and goals are checked against the map and the world, as Nav2 answers them."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np
import pytest
from hostile_helpers import HOSTILE, MemoryBound, mutated
from hypothesis import given
from hypothesis import strategies as st

import sims.scenario as scenario_mod
from navstack import cli
from navstack.config import StackConfig, load_config
from navstack.errors import NavstackError, ScenarioError
from navstack.grid import GridInfo, OccupancyGrid
from navstack.mapio import save_map
from navstack.navigator import Navigator, Observation
from sims.scenario import SamplerSpec, load_scenario, run_scenario
from sims.world import World

ROOT = Path(__file__).resolve().parents[2]
BUMPER = ROOT / "configs" / "bumper.yaml"
#: The middle table of the Fig. 1 office: its top covers this point, its legs do not.
TABLE_TOP = [4.5, 4.5]


def write_scenario(path: Path, **over) -> Path:
    data = {
        "name": "tiny",
        "world": {"name": "fig1_office"},
        "map": {"source": "oracle"},
        "start": [1.5, 4.5, 0.0],
        "goal": [7.5, 4.5],
        "time_limit": 2.0,
    }
    data.update(over)
    path.write_text(json.dumps(data))
    return path


def scenario_error(path: Path, **run) -> str:
    with pytest.raises(ScenarioError) as err:
        spec, base = load_scenario(path)
        run_scenario(spec, base=base, progress=False, source=str(path), **run)
    msg = str(err.value)
    assert "\n" not in msg and msg.startswith(str(path)), msg
    return msg


# -- values --------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("over", "key", "problem"),
    [
        ({"seed": -1}, "seed", "[0, 2**64 - 1]"),
        ({"world": {"category": "office", "seed": -3}}, "world.seed", "[0, 2**64 - 1]"),
        ({"map": {"source": "oracle", "seed": -1}}, "map.seed", "[0, 2**64 - 1]"),
        ({"map": {"source": "oracle", "resolution": 0}}, "map.resolution", "[0.001, 10]"),
        ({"map": {"source": "oracle", "resolution": -0.05}}, "map.resolution", "[0.001, 10]"),
        ({"map": {"source": "oracle", "resolution": 1e-300}}, "map.resolution", "[0.001"),
        ({"robot": {"radius": -0.3}}, "robot.radius", "must be in (0, 5] m"),
        ({"robot": {"laser": {"angle_step": 1e-9}}}, "robot.laser.angle_step", "beams"),
        ({"robot": {"laser": {"range_max": 1e9}}}, "robot.laser.range_max", "<= 100"),
        ({"runs": 1_000_000_000}, "runs", "[1, 100000]"),
        ({"runs": 0}, "runs", "[1, 100000]"),
        ({"time_limit": 1e9}, "time_limit", "control cycles"),
        ({"time_limit": 0}, "time_limit", "must be > 0"),
        ({"sampler": {"min_distance": -1}, "start": None, "goal": None}, "sampler", "[0, 1000]"),
    ],
    ids=lambda v: str(v)[:40],
)
def test_a_bad_scenario_value_names_the_file_and_key(tmp_path, over, key, problem):
    path = write_scenario(tmp_path / "s.yaml", **over)
    msg = scenario_error(path)
    assert msg.startswith(f"{path}: {key}"), msg
    assert problem in msg


@pytest.mark.parametrize("value", ["nan", ".nan", ".inf", "-.inf", "1e400"])
def test_a_start_that_is_not_finite_is_refused_before_any_run(tmp_path, value):
    path = tmp_path / "s.yaml"
    path.write_text(
        f"world: {{name: fig1_office}}\nmap: {{source: oracle}}\nstart: [{value}, 4.5, 0]\n"
        "goal: [7.5, 4.5]\n"
    )
    msg = scenario_error(path, out=tmp_path / "out")
    assert "start" in msg
    assert not (tmp_path / "out").exists()


def test_a_non_utf8_scenario_and_a_scenario_folder_are_one_line_each(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_bytes(b"name: caf\xe9\n")
    assert "s.yaml:1: not UTF-8" in scenario_error(path)
    folder = tmp_path / "d"
    folder.mkdir()
    with pytest.raises(ScenarioError, match="is a folder, not a scenario file"):
        load_scenario(folder)


def test_a_world_file_that_is_hostile_is_one_scenario_error(tmp_path):
    bad = {
        "w1.json": b'{"name": "x", "width": NaN}',
        "w2.json": b"\xff\xfe",
        "w3.json": b"[1, 2]",
        "w4.json": b'{"name": "x"}',
        "w5.json": b"[" * 100_000,
    }
    for name, data in bad.items():
        (tmp_path / name).write_bytes(data)
        with pytest.raises(ScenarioError, match=name):
            World.load(tmp_path / name)
    with pytest.raises(ScenarioError, match="is a folder"):
        World.load(tmp_path)


def test_a_billion_runs_are_refused_at_once_on_the_command_line(tmp_path, capsys):
    path = write_scenario(tmp_path / "s.yaml")
    t0 = time.perf_counter()
    rc = cli.main(
        ["run", str(path), "--runs", "1000000000", "--quiet", "--out", str(tmp_path / "o")]
    )
    assert rc == 2 and time.perf_counter() - t0 < 5.0
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "runs: must be in [1, 100000]" in err


@pytest.mark.parametrize("seed", ["-1", "x", str(2**64)])
def test_a_bad_seed_on_the_command_line_is_one_line_and_exit_2(tmp_path, capsys, seed):
    path = write_scenario(tmp_path / "s.yaml")
    with pytest.raises(SystemExit) as exit_:
        cli.main(["run", str(path), "--seed", seed, "--quiet"])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--seed" in err and "[0, 2**64 - 1]" in err


# -- starts and goals ----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("over", "code"),
    [
        ({"goal": [50.0, 50.0]}, "goal: (50.00, 50.00) is outside the map"),
        ({"goal": [-3.0, 4.5]}, "GOAL_OUTSIDE_MAP"),
        ({"start": [-30.0, 4.5, 0.0]}, "START_OUTSIDE_MAP"),
        ({"goal": TABLE_TOP}, "goal: (4.50, 4.50) is inside an obstacle of fig1_office"),
        ({"goal": TABLE_TOP}, "GOAL_OCCUPIED"),
        ({"start": [*TABLE_TOP, 0.0]}, "START_OCCUPIED"),
    ],
    ids=lambda v: str(v)[:40],
)
def test_a_fixed_start_or_goal_off_the_map_or_in_furniture_is_refused_before_any_run(
    tmp_path, over, code
):
    path = write_scenario(tmp_path / "s.yaml", **over)
    msg = scenario_error(path, out=tmp_path / "out")
    assert code in msg
    assert not (tmp_path / "out").exists()


def unknown_goal_map(tmp_path: Path) -> Path:
    """The Fig. 1 office's grid, all free except an unknown block around (7.5, 4.5)."""
    info = GridInfo(0.05, 220, 200, -0.5, -0.5)
    data = np.zeros(info.shape, np.float32)
    data[90:110, 150:170] = np.nan
    save_map(OccupancyGrid(info, data), tmp_path / "map.yaml")
    return tmp_path / "map.yaml"


def test_an_unknown_goal_is_refused_only_when_the_planner_may_not_cross_unknown(tmp_path):
    mp = unknown_goal_map(tmp_path)
    path = write_scenario(tmp_path / "s.yaml", map={"source": "file", "file": str(mp)})
    spec, base = load_scenario(path)
    strict = StackConfig(planner=dict_replace(StackConfig().planner, allow_unknown=False))
    with pytest.raises(ScenarioError, match="GOAL_UNKNOWN"):
        run_scenario(spec, base=base, config=strict, progress=False, source=str(path))
    result = run_scenario(spec, base=base, progress=False)  # allow_unknown (the default): fine
    assert result.records[0].outcome != "rejected"


def dict_replace(obj, **kw):
    import dataclasses

    return dataclasses.replace(obj, **kw)


def test_a_sampled_goal_in_furniture_is_a_rejected_run_with_the_nav2_reason(tmp_path, monkeypatch):
    path = write_scenario(tmp_path / "s.yaml", start=None, goal=None, sampler={})
    pairs = iter([((1.5, 4.5, 0.0), tuple(TABLE_TOP)), ((1.5, 4.5, 0.0), (1.6, 4.5))])
    monkeypatch.setattr(scenario_mod, "sample_start_goal", lambda *a, **k: next(pairs))
    spec, base = load_scenario(path)
    out = tmp_path / "out"
    result = run_scenario(spec, base=base, runs=2, out=out, progress=False)
    first, second = result.records
    assert (first.outcome, first.reason, first.collisions) == ("rejected", "goal_occupied", 0)
    assert second.outcome == "goal"
    lines = [json.loads(line) for line in (out / "runs.jsonl").read_text().splitlines()]
    assert lines[0]["outcome"] == "rejected" and lines[0]["reason"] == "goal_occupied"
    summary = json.loads((out / "summary.json").read_text())
    assert summary["outcomes"] == {"goal": 1, "gave_up": 0, "time_limit": 0, "rejected": 1}
    assert isinstance(SamplerSpec(), SamplerSpec)


def test_the_navigator_answers_a_goal_outside_its_map_at_once_not_after_recoveries():
    info = GridInfo(0.05, 40, 40)
    nav = Navigator(config=load_config(BUMPER), occupancy=OccupancyGrid(info, np.zeros((40, 40))))
    nav.set_goal((10.0, 10.0))
    nav.step(Observation(time=0.0, pose=(1.0, 1.0, 0.0), velocity=(0.0, 0.0)))
    assert nav.state.status == "failed"
    assert nav.state.reason == "goal_outside_map" and nav.state.recoveries == 0
    nav.set_goal((1.5, 1.5))
    nav.step(Observation(time=0.1, pose=(5.0, 1.0, 0.0), velocity=(0.0, 0.0)))
    assert nav.state.reason == "start_outside_map"


def test_the_navigator_refuses_a_goal_or_an_observation_that_is_not_finite():
    info = GridInfo(0.05, 40, 40)
    nav = Navigator(config=StackConfig(), occupancy=OccupancyGrid(info, np.zeros((40, 40))))
    with pytest.raises(NavstackError, match="goal must be two finite numbers"):
        nav.set_goal((math.nan, 1.0))
    nav.set_goal((1.0, 1.0))
    with pytest.raises(NavstackError, match="must be finite"):
        nav.step(Observation(time=0.0, pose=(math.nan, 1.0, 0.0), velocity=(0.0, 0.0)))


# -- property: any bytes -------------------------------------------------------------------

SCENARIOS = sorted((ROOT / "scenarios").glob("*.yaml"))


@HOSTILE
@given(data=st.one_of(st.binary(max_size=300), *(st.just(p.read_bytes()) for p in SCENARIOS)))
def test_any_bytes_as_a_scenario_give_a_spec_or_one_scenario_error(tmp_path, data):
    path = tmp_path / "s.yaml"
    path.write_bytes(data)
    with MemoryBound(200):
        try:
            load_scenario(path)
        except ScenarioError as e:
            assert "\n" not in str(e) and str(e).startswith(str(path))


@HOSTILE
@given(data=st.data())
def test_mutated_scenarios_give_a_spec_or_one_scenario_error(tmp_path, data):
    base = data.draw(st.sampled_from([p.read_bytes() for p in SCENARIOS]))
    path = tmp_path / "s.yaml"
    path.write_bytes(data.draw(mutated(base)))
    with MemoryBound(200):
        try:
            load_scenario(path)
        except ScenarioError as e:
            assert "\n" not in str(e) and str(e).startswith(str(path))


def test_a_poisoned_online_update_is_logged_in_the_run_record_and_the_robot_goes_on(tmp_path):
    from navstack.layers.learned import PAPER_MODEL
    from sims.ground_truth import world_grid
    from sims.robot import RobotSpec
    from sims.scenario import run_once
    from sims.worlds import generate_world

    config = tmp_path / "c.yaml"
    config.write_text(
        "costmap:\n  plugins:\n    - {name: static_layer, type: static}\n"
        f"    - {{name: learned_layer, type: learned, model: {PAPER_MODEL}, online: true,\n"
        "       online_mode: sync, online_lr: 1.0e+30, online_steps: 2}\n"
        "    - {name: inflation_layer, type: inflation}\n"
    )
    world = generate_world("fig1_office", 0)
    info = world_grid(world, 0.05)
    blank = OccupancyGrid(info, np.zeros(info.shape, np.float32))  # it drives into the table
    rec, nav = run_once(
        world=world,
        occupancy=blank,
        config=load_config(config),
        robot=RobotSpec(),
        start=(1.5, 4.5, 0.0),
        goal=(7.5, 4.5),
        seed=0,
        time_limit=10.0,
    )
    nav.close()
    assert rec.collisions >= 1
    assert rec.events and all("online update discarded" in e for e in rec.events)
    assert rec.to_json()["events"] == rec.events
    json.dumps(rec.to_json(), allow_nan=False)

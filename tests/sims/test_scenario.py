"""Scenarios end to end: the Fig. 1 office, the bumper layer, reproducibility, the oracle
benchmark, bad input and the ``navstack run`` outputs."""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pytest
from matplotlib.path import Path as MplPath

import sims.scenario as scenario_mod
from navstack import cli
from navstack.config import load_config
from navstack.errors import NavstackError, ScenarioError
from navstack.memory import LayerMemory, Memory, load_memory, save_memory
from navstack.navigator import Navigator, Observation
from sims.mapping import explore_world
from sims.robot import RobotSpec
from sims.scenario import (
    MemorySpec,
    SamplerSpec,
    load_scenario,
    oracle_map,
    run_once,
    run_scenario,
    sample_start_goal,
)
from sims.worlds import generate_world, split_worlds

ROOT = Path(__file__).resolve().parents[2]
FIG1 = ROOT / "scenarios" / "fig1_office.yaml"
BASELINE = ROOT / "configs" / "baseline.yaml"
BUMPER = ROOT / "configs" / "bumper.yaml"
ROBOT = RobotSpec()


# -- geometry helpers ------------------------------------------------------------------------


def polygon_distance(poly: np.ndarray, p: np.ndarray) -> float:
    """Distance (m) from point ``p`` to the (K, 2) polygon ``poly``; 0 inside it."""
    if MplPath(poly).contains_point(p):
        return 0.0
    a, b = poly, np.roll(poly, -1, axis=0)
    ab = b - a
    t = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.einsum("ij,ij->i", ab, ab), 0.0, 1.0)
    return float(np.min(np.hypot(*(a + t[:, None] * ab - p).T)))


def densify(path: np.ndarray, step: float = 0.02) -> np.ndarray:
    """(N, 2) polyline -> points at most ``step`` apart along it."""
    out = [path[:1]]
    for a, b in itertools.pairwise(path):
        n = max(math.ceil(np.hypot(*(b - a)) / step), 1)
        out.append(a + np.linspace(0.0, 1.0, n + 1)[1:, None] * (b - a))
    return np.concatenate(out)


# -- the Fig. 1 office -----------------------------------------------------------------------


@pytest.fixture(scope="module")
def fig1():
    """The Fig. 1 scenario, its world and its explored map (explored once for this module)."""
    spec, base = load_scenario(FIG1)
    world = generate_world("fig1_office", 0)
    occupancy = explore_world(world, seed=spec.map.seed, resolution=spec.map.resolution)
    return spec, base, world, occupancy


@pytest.fixture
def cached_map(fig1, monkeypatch):
    """run_scenario on the Fig. 1 office reuses the module's explored map."""
    _, _, _, occupancy = fig1
    monkeypatch.setattr(scenario_mod, "resolve_map", lambda *a, **k: occupancy)


@pytest.fixture(scope="module")
def middle_table(fig1):
    """(top polygon (4, 2), leg centres (4, 2), leg radius) of the table between start and goal."""
    _, _, world, _ = fig1
    table = min(
        (it for it in world.items if it.type == "table"), key=lambda it: abs(it.pose[1] - 4.2)
    )
    top = next(p for p in table.parts if p.name == "top")
    legs = [p for p in table.parts if p.name.startswith("leg")]
    return np.asarray(top.points), np.array([p.points[0] for p in legs]), legs[0].radius


@pytest.fixture(scope="module")
def baseline_run(fig1):
    spec, _, world, occupancy = fig1
    rec, _ = run_once(
        world=world,
        occupancy=occupancy,
        config=load_config(BASELINE),
        robot=spec.robot,
        start=spec.start,
        goal=spec.goal,
        seed=spec.seed,
        time_limit=spec.time_limit,
        control_rate=spec.control_rate,
    )
    return rec


def test_the_first_global_path_passes_under_the_middle_table(fig1, middle_table):
    spec, _, _, occupancy = fig1
    nav = Navigator(config=load_config(BASELINE), occupancy=occupancy, world_name="fig1_office")
    nav.set_goal(spec.goal)
    nav.step(Observation(time=0.0, pose=spec.start, velocity=(0.0, 0.0)))
    top, _, _ = middle_table
    pts = densify(nav.path)
    inside = MplPath(top).contains_points(pts)
    assert inside.any()
    # it crosses the top from one long side to the other, not just clipping a corner
    assert pts[inside, 0].min() < top[:, 0].min() + 0.1
    assert pts[inside, 0].max() > top[:, 0].max() - 0.1


def test_the_baseline_robot_bumps_the_invisible_table_top_not_a_leg(baseline_run, middle_table):
    top, legs, leg_r = middle_table
    assert baseline_run.collisions >= 1
    for p in np.asarray(baseline_run.collision_points):
        assert polygon_distance(top, p) <= 0.03
        assert np.min(np.hypot(*(legs - p).T)) > leg_r + 0.05


def test_after_a_bump_the_tree_backs_up_and_replans(baseline_run):
    b = baseline_run.behaviours
    assert b["BumpDetected"] >= 1
    assert b["BackUp"] >= 1
    assert b["Replan"] >= 1
    assert baseline_run.plans >= 2


def test_the_baseline_run_records_its_collisions_and_gives_up(baseline_run):
    max_collisions = load_config(BASELINE).behavior.max_collisions
    assert baseline_run.collisions == len(baseline_run.collision_points)
    assert baseline_run.collisions > max_collisions
    assert baseline_run.outcome == "gave_up"
    assert baseline_run.reason == "too_many_collisions"
    assert not baseline_run.reached_goal
    assert baseline_run.time_s > 0 and baseline_run.path_length_m > 0


def test_a_robot_that_remembers_its_bumps_collides_less_in_later_runs(fig1, cached_map, tmp_path):
    spec, base, _, _ = fig1
    result = run_scenario(
        spec, base=base, config=load_config(BUMPER), runs=3, out=tmp_path, progress=False
    )
    coll = [r.collisions for r in result.records]
    assert coll[0] > coll[1] and coll[0] > coll[2]
    assert all(r.reached_goal for r in result.records[1:])
    saved = load_memory(tmp_path / "memory.npz").layers["bumper_layer"]
    assert saved.type == "bumper"
    assert len(saved.state["points"]) == sum(coll)  # every bump of every run
    assert len(result.records[0].collision_points) == coll[0]


def test_without_memory_across_runs_every_run_starts_afresh(fig1, cached_map):
    spec, base, _, _ = fig1
    spec = dataclasses.replace(spec, memory=MemorySpec(across_runs=False))
    result = run_scenario(spec, base=base, config=load_config(BUMPER), runs=2, progress=False)
    a, b = (r.to_json() for r in result.records)
    assert a["collisions"] > 0
    assert {k: v for k, v in a.items() if k not in ("run", "seed")} == {
        k: v for k, v in b.items() if k not in ("run", "seed")
    }


def test_a_restarted_process_resumes_with_the_bumps_it_remembered(fig1, cached_map, tmp_path):
    spec, base, _, _ = fig1
    together = run_scenario(spec, base=base, config=load_config(BUMPER), runs=2, progress=False)
    first = tmp_path / "first"
    run_scenario(spec, base=base, config=load_config(BUMPER), runs=1, out=first, progress=False)
    resumed = dataclasses.replace(spec, memory=MemorySpec(load=str(first / "memory.npz")))
    (after,) = run_scenario(
        resumed, base=base, config=load_config(BUMPER), runs=1, progress=False
    ).records
    second = together.records[1].to_json()
    for key in ("collisions", "collision_points", "time_s", "path_length_m", "outcome"):
        assert after.to_json()[key] == second[key], key


def test_memory_of_a_layer_of_another_type_is_refused_naming_file_and_layer(
    fig1, cached_map, tmp_path
):
    spec, base, _, _ = fig1
    path = save_memory(
        tmp_path / "m.npz", Memory({"bumper_layer": LayerMemory("learned", {"resolution": 0.05})})
    )
    spec = dataclasses.replace(spec, memory=MemorySpec(load=str(path)))
    with pytest.raises(
        NavstackError, match=r"m\.npz: layer 'bumper_layer' is from a 'learned' layer"
    ):
        run_scenario(spec, base=base, config=load_config(BUMPER), runs=1, progress=False)


def test_a_memory_that_does_not_fit_its_layer_is_named_by_file_and_layer(
    fig1, cached_map, tmp_path
):
    spec, base, _, _ = fig1
    path = save_memory(tmp_path / "m.npz", Memory({"bumper_layer": LayerMemory("bumper", {})}))
    spec = dataclasses.replace(spec, memory=MemorySpec(load=str(path)))
    with pytest.raises(NavstackError, match=r"m\.npz: layer 'bumper_layer': bumper memory"):
        run_scenario(spec, base=base, config=load_config(BUMPER), runs=1, progress=False)


def test_a_memory_layer_name_the_stack_lacks_is_a_scenario_error(fig1, cached_map):
    spec, base, _, _ = fig1
    spec = dataclasses.replace(spec, memory=MemorySpec(layers=("bumpr_layer",)))
    with pytest.raises(ScenarioError, match=r"memory.layers\[0\]: no layer named 'bumpr_layer'"):
        run_scenario(spec, base=base, config=load_config(BUMPER), runs=1, progress=False)


def test_each_run_learns_only_from_the_experience_its_memory_brings(fig1, cached_map, tmp_path):
    """Runs without memory across them do not see each other's examples; with it, every
    earlier example comes back through the memory (and the log file has them all)."""
    from navstack.experience import read_examples

    spec, base, _, _ = fig1
    seen = []
    real = scenario_mod.run_once

    def spy(**kw):
        rec, nav = real(**kw)
        seen.append(len(nav.experience.examples))
        return rec, nav

    for across in (False, True):
        seen.clear()
        out = tmp_path / str(across)
        s = dataclasses.replace(spec, memory=MemorySpec(across_runs=across))
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(scenario_mod, "run_once", spy)
            run_scenario(
                s, base=base, config=load_config(BASELINE), runs=2, out=out, progress=False
            )
        logged = len(read_examples(out / "experience.jsonl"))
        assert seen[0] > 0 and logged == (seen[0] + seen[1] if not across else seen[1])
        if across:
            assert seen[1] == 2 * seen[0]  # the same run again, after the first one's memory
        else:
            assert seen[1] == seen[0]


def test_a_third_party_layer_gets_scans_and_bumps_and_keeps_them_across_runs(
    installed_plugin, fig1, cached_map, tmp_path
):
    config = tmp_path / "tally.yaml"
    config.write_text(
        "costmap:\n  plugins:\n    - {name: static_layer, type: static}\n"
        "    - {name: bumper_layer, type: bumper}\n    - {name: tally_layer, type: tally}\n"
        "    - {name: inflation_layer, type: inflation}\n"
    )
    spec, base, _, _ = fig1
    out = tmp_path / "out"
    result = run_scenario(spec, base=base, config=load_config(config), runs=2, out=out)
    state = load_memory(out / "memory.npz").layers["tally_layer"].state
    # one scan per control cycle of both runs: the laser runs because a layer uses it
    assert state["scans"] == sum(round(r.time_s * spec.control_rate) + 1 for r in result.records)
    points = [p for r in result.records for p in r.collision_points]
    assert len(points) > 0
    np.testing.assert_allclose(state["bumps"], points, atol=1e-4)
    # and in a new process, through the memory file
    again = tmp_path / "again"
    code = cli.main(
        [
            "run",
            str(FIG1),
            "--config",
            str(config),
            "--runs",
            "1",
            "--memory",
            str(out / "memory.npz"),
            "--out",
            str(again),
            "--quiet",
        ]
    )
    assert code == 0
    later = load_memory(again / "memory.npz").layers["tally_layer"].state
    assert later["scans"] > state["scans"] and len(later["bumps"]) >= len(points)


def test_the_same_scenario_config_and_seed_give_identical_runs_jsonl(fig1, cached_map, tmp_path):
    spec, base, _, _ = fig1
    outs = [tmp_path / "a", tmp_path / "b"]
    for out in outs:
        run_scenario(spec, base=base, config=load_config(BASELINE), out=out, progress=False)
    a, b = ((o / "runs.jsonl").read_bytes() for o in outs)
    assert a == b
    assert (outs[0] / "summary.json").read_bytes() == (outs[1] / "summary.json").read_bytes()


# -- the oracle benchmark --------------------------------------------------------------------


def test_with_an_oracle_map_the_baseline_reaches_95_percent_of_goals_without_collisions():
    config = load_config(BASELINE)
    worlds = split_worlds("test")
    rng = np.random.default_rng(7)
    cache: dict = {}
    reached, collisions, outcomes = 0, 0, []
    for i in range(20):
        key = worlds[i % len(worlds)]
        if key not in cache:
            world = generate_world(*key)
            cache[key] = (world, oracle_map(world, 0.05, ROBOT))
        world, occupancy = cache[key]
        start, goal = sample_start_goal(world, ROBOT, rng, SamplerSpec(min_distance=2.5))
        rec, _ = run_once(
            world=world,
            occupancy=occupancy,
            config=config,
            robot=ROBOT,
            start=start,
            goal=goal,
            seed=i,
            run=i,
        )
        reached += rec.reached_goal
        collisions += rec.collisions
        outcomes.append((key, rec.outcome, rec.reason))
    assert reached >= 19, outcomes
    assert collisions == 0, outcomes


# -- bad input -------------------------------------------------------------------------------


def write_scenario(path: Path, **over) -> Path:
    """A cheap scenario on the Fig. 1 office with the oracle map; ``over`` replaces keys."""
    data = {
        "name": "tiny",
        "world": {"name": "fig1_office"},
        "map": {"source": "oracle"},
        "start": [1.5, 3.6, 0.0],
        "goal": [2.5, 3.6],
        "config": str(BASELINE),
        "runs": 1,
        "seed": 0,
        "time_limit": 3.0,
    }
    data.update(over)
    path.write_text(json.dumps(data))  # JSON is YAML
    return path


def test_a_typo_in_a_scenario_key_suggests_the_right_one(tmp_path):
    path = write_scenario(tmp_path / "s.yaml", time_limt=3.0)
    with pytest.raises(ScenarioError, match=r"s\.yaml: time_limt: unknown key.*time_limit"):
        load_scenario(path)


def test_a_missing_scenario_file_is_a_scenario_error(tmp_path):
    with pytest.raises(ScenarioError, match=r"nope\.yaml: no such scenario file"):
        load_scenario(tmp_path / "nope.yaml")


def test_a_start_inside_an_obstacle_is_a_scenario_error(tmp_path, middle_table):
    _, legs, _ = middle_table
    path = write_scenario(tmp_path / "s.yaml", start=[*legs[0].tolist(), 0.0])
    spec, base = load_scenario(path)
    with pytest.raises(ScenarioError, match=r"inside an obstacle of fig1_office"):
        run_scenario(spec, base=base, progress=False)


def test_an_unreachable_goal_is_a_recorded_failed_run(tmp_path):
    # outside the east wall: on the map, but the room has no way out
    path = write_scenario(tmp_path / "s.yaml", goal=[9.3, 3.6], time_limit=60.0)
    spec, base = load_scenario(path)
    result = run_scenario(spec, base=base, out=tmp_path / "out", progress=False)
    (rec,) = result.records
    assert rec.outcome == "gave_up"
    assert rec.reason == "recoveries_exhausted: no_path"  # and says why it kept failing
    assert not rec.reached_goal
    line = json.loads((tmp_path / "out" / "runs.jsonl").read_text())
    assert line["outcome"] == "gave_up" and line["reached_goal"] is False


def test_the_cli_prints_one_line_and_exits_2_for_a_missing_config(tmp_path, capsys):
    scen = write_scenario(tmp_path / "s.yaml")
    rc = cli.main(["run", str(scen), "--config", str(tmp_path / "nope.yaml"), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.count("\n") == 1
    assert "nope.yaml: no such config file" in err


def test_the_cli_prints_one_line_and_exits_2_for_a_bad_scenario(tmp_path, capsys):
    scen = write_scenario(tmp_path / "s.yaml", runz=2)
    rc = cli.main(["run", str(scen), "--quiet", "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.count("\n") == 1
    assert "runz: unknown key (did you mean runs?)" in err
    assert not (tmp_path / "out").exists()


# -- navstack run outputs --------------------------------------------------------------------


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory):
    """``navstack run`` on a 3-second scenario, two runs, with --animate."""
    tmp = tmp_path_factory.mktemp("cli")
    scen = write_scenario(tmp / "s.yaml")
    out = tmp / "out"
    rc = cli.main(
        ["run", str(scen), "--runs", "2", "--seed", "5", "--out", str(out), "--animate", "--quiet"]
    )
    return rc, out


def test_navstack_run_exits_0(cli_run):
    rc, _ = cli_run
    assert rc == 0


def test_navstack_run_writes_one_runs_jsonl_line_per_run_with_the_contract_keys(cli_run):
    _, out = cli_run
    lines = (out / "runs.jsonl").read_text().splitlines()
    assert len(lines) == 2
    keys = {"run", "seed", "reached_goal", "collisions", "time_s", "path_length_m"}
    for i, line in enumerate(lines):
        d = json.loads(line)
        assert keys | {"collision_points"} <= d.keys()
        assert d["run"] == i
        assert d["collisions"] == len(d["collision_points"])
        assert 0 < d["time_s"] <= 3.0 + 1e-9


def test_navstack_run_writes_summary_json_with_the_contract_keys(cli_run):
    _, out = cli_run
    s = json.loads((out / "summary.json").read_text())
    keys = {
        "runs",
        "success_rate",
        "collisions_total",
        "collisions_per_run",
        "mean_time_s",
        "mean_path_length_m",
    }
    assert keys <= s.keys()
    assert s["runs"] == 2
    runs = [json.loads(line) for line in (out / "runs.jsonl").read_text().splitlines()]
    assert s["collisions_total"] == sum(r["collisions"] for r in runs)
    assert s["mean_time_s"] == pytest.approx(np.mean([r["time_s"] for r in runs]), abs=1e-3)


def test_navstack_run_writes_timings_json_and_a_png_per_run(cli_run):
    _, out = cli_run
    t = json.loads((out / "timings.json").read_text())
    assert len(t["runs_wall_s"]) == 2
    for i in range(2):
        assert (out / f"run_{i:03d}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_navstack_run_with_animate_writes_a_gif_per_run(cli_run):
    _, out = cli_run
    for i in range(2):
        assert (out / f"run_{i:03d}.gif").read_bytes()[:6] in (b"GIF89a", b"GIF87a")

"""The navigation benchmark (sims.benchmark, experiments/nav_benchmark.py): its outputs, that
results do not depend on the number of workers, resume, refusing to mix requests, and the
aggregation figures.

The smoke runs use two small bathrooms (one from the test split, one new environment), one
pair each, baseline and oracle, and a 20 s time limit.
"""

from __future__ import annotations

import importlib.util
import json
import shutil
from pathlib import Path

import pytest

from navstack.errors import ScenarioError
from sims import benchmark as bm

ROOT = Path(__file__).resolve().parents[2]
WORLDS = "bathroom:200,bathroom:300"
SMOKE = [
    "--worlds",
    WORLDS,
    "--pairs-per-world",
    "1",
    "--configs",
    "baseline,oracle",
    "--time-limit",
    "20",
    "--quiet",
]
TASK_FILES = [f"{c}/bathroom_{s}.jsonl" for c in ("baseline", "oracle") for s in (200, 300)]


def _cli():
    spec = importlib.util.spec_from_file_location(
        "nav_benchmark", ROOT / "experiments" / "nav_benchmark.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


CLI = _cli()


def _runs(path: Path) -> list[dict]:
    """A task file's run records without their wall times."""
    lines = path.read_text().splitlines()[1:]
    return [{k: v for k, v in json.loads(line).items() if k != "wall_s"} for line in lines]


def _one_line_error(capsys, *needles: str) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert err.startswith("nav_benchmark: error: ")
    for n in needles:
        assert n in err
    return err


@pytest.fixture(scope="module")
def smoke(tmp_path_factory) -> tuple[Path, Path]:
    """The smoke benchmark run once with one worker: (OUT, results folder)."""
    base = tmp_path_factory.mktemp("bench")
    out, results = base / "out", base / "results"
    rc = CLI.main([*SMOKE, "--workers", "1", "--out", str(out), "--results", str(results)])
    assert rc == 0
    return out, results


def test_the_benchmark_writes_its_pairs_task_files_and_results(smoke) -> None:
    out, results = smoke
    pairs = json.loads((out / "pairs.json").read_text())
    assert pairs["pairs"] == 2 and pairs["pairs_per_world"] == 1 and pairs["seed"] == 0
    assert [(w["world"], w["split"]) for w in pairs["worlds"]] == [
        ("bathroom_200", "test"),
        ("bathroom_300", "new"),
    ]
    for name in TASK_FILES:
        lines = (out / "tasks" / name).read_text().splitlines()
        head = json.loads(lines[0])
        assert head["format"] == bm.TASK_FORMAT and head["runs"] == 1 == len(lines) - 1
        assert len(head["key"]) == 64
    doc = json.loads((results / "nav_benchmark.json").read_text())
    assert list(doc["summary"]) == ["baseline", "oracle"]
    assert doc["pairs"] == 2 and doc["splits"] == {
        "test": {"worlds": 1, "pairs": 1},
        "new": {"worlds": 1, "pairs": 1},
    }
    records = [
        json.loads(line)
        for name in TASK_FILES
        for line in (out / "tasks" / name).read_text().splitlines()[1:]
    ]
    assert doc["summary"] == bm.aggregate(records, ["baseline", "oracle"])["summary"]
    assert set(doc["by_split"]["oracle"]) == {"test", "new"}
    md = (results / "nav_benchmark.md").read_text()
    assert "python experiments/nav_benchmark.py --worlds bathroom:200,bathroom:300" in md
    assert "2 start/goal pairs in 2 worlds" in md and "## Per split" in md
    assert "| baseline | 2 |" in md and "| oracle | new | 1 |" in md
    rows = (results / "nav_benchmark.csv").read_text().splitlines()
    assert rows[0].startswith("config,split,runs,success_rate,collisions_per_run,")
    assert [r.split(",")[:2] for r in rows[1:]] == [
        [c, s] for c in ("baseline", "oracle") for s in ("all", "test", "new")
    ]
    assert (results / "nav_benchmark.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_results_do_not_depend_on_the_number_of_workers(smoke, tmp_path: Path) -> None:
    out1, results1 = smoke
    out2, results2 = tmp_path / "out", tmp_path / "results"
    args = ["--workers", "2", "--out", str(out2), "--results", str(results2), "--stem", "two"]
    assert CLI.main([*SMOKE, *args]) == 0
    assert (out2 / "pairs.json").read_bytes() == (out1 / "pairs.json").read_bytes()
    for name in TASK_FILES:
        assert _runs(out2 / "tasks" / name) == _runs(out1 / "tasks" / name)
    assert sorted(p.name for p in results2.iterdir()) == [
        f"two.{e}" for e in ("csv", "json", "md", "png")
    ]
    assert (results2 / "two.csv").read_text() == (results1 / "nav_benchmark.csv").read_text()


def test_the_benchmark_on_ray_writes_the_same_records(smoke, tmp_path: Path) -> None:
    ray = pytest.importorskip("ray")
    out1, results1 = smoke
    out2, results2 = tmp_path / "out", tmp_path / "results"
    args = ["--executor", "ray", "--workers", "2", "--out", str(out2), "--results", str(results2)]
    try:
        assert CLI.main([*SMOKE, *args]) == 0
    finally:
        ray.shutdown()
    for name in TASK_FILES:
        assert _runs(out2 / "tasks" / name) == _runs(out1 / "tasks" / name)
    csv = "nav_benchmark.csv"
    assert (results2 / csv).read_text() == (results1 / csv).read_text()


def test_an_address_without_ray_is_a_one_line_error(tmp_path: Path, capsys) -> None:
    out = ["--out", str(tmp_path / "out"), "--results", str(tmp_path / "r"), "--quiet"]
    assert CLI.main(["--worlds", WORLDS, "--address", "auto", *out]) == 2
    _one_line_error(capsys, "--address is for --executor ray only")


def test_an_interrupted_benchmark_redoes_only_its_unfinished_tasks(smoke, tmp_path: Path) -> None:
    out = tmp_path / "out"
    shutil.copytree(smoke[0], out)
    # Killed after half the tasks: two task files never written, one write torn mid-way.
    unfinished = ["baseline/bathroom_300.jsonl", "oracle/bathroom_200.jsonl"]
    for name in unfinished:
        (out / "tasks" / name).unlink()
    (out / "tasks" / "baseline" / ".bathroom_300.jsonl.x1.tmp").write_text('{"format": ')
    kept = {n: (out / "tasks" / n).stat().st_mtime_ns for n in TASK_FILES if n not in unfinished}
    configs = bm.select_configs(["baseline", "oracle"])
    run = bm.run_benchmark(
        configs,
        bm.parse_worlds(WORLDS),
        out,
        bm.Settings(pairs_per_world=1, time_limit=20.0),
        workers=1,
        progress=False,
    )
    assert (run.ran, run.skipped, len(run.records)) == (2, 2, 4)
    for name, mtime in kept.items():
        assert (out / "tasks" / name).stat().st_mtime_ns == mtime
    for name in TASK_FILES:
        assert _runs(out / "tasks" / name) == _runs(smoke[0] / "tasks" / name)


def test_a_changed_request_is_refused_in_one_line_and_overwrite_redoes_only_its_files(
    smoke, tmp_path: Path, capsys
) -> None:
    out = tmp_path / "out"
    shutil.copytree(smoke[0], out)
    before = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    args = [*SMOKE, "--out", str(out), "--results", str(tmp_path / "results")]

    assert CLI.main([*args, "--seed", "1"]) == 2
    _one_line_error(capsys, f"{out / 'pairs.json'}:", "other pairs", "--overwrite")
    assert CLI.main([*args, "--time-limit", "15"]) == 2
    _one_line_error(capsys, "tasks/baseline/bathroom_200.jsonl:", "another request", "3 more")
    assert {p: p.read_bytes() for p in out.rglob("*") if p.is_file()} == before
    assert not (tmp_path / "results").exists()

    # --overwrite redoes the named configuration's tasks and leaves the others alone.
    rc = CLI.main([*args, "--time-limit", "15", "--configs", "oracle", "--overwrite"])
    assert rc == 0
    for name in TASK_FILES:
        same = (out / "tasks" / name).read_bytes() == before[out / "tasks" / name]
        assert same == name.startswith("baseline/")


def test_bad_worlds_configs_and_config_files_exit_2_in_one_line(tmp_path: Path, capsys) -> None:
    out = ["--out", str(tmp_path / "out"), "--results", str(tmp_path / "r"), "--quiet"]
    assert CLI.main(["--worlds", "attic:3", *out]) == 2
    _one_line_error(capsys, "--worlds", "'attic:3'")
    assert CLI.main(["--configs", "baseline,fast", *out]) == 2
    _one_line_error(capsys, "--configs", "'fast'", "learned_online")
    bad = tmp_path / "bad.yaml"
    bad.write_text("costmap:\n  robot_radiuss: 0.3\n")
    assert CLI.main(["--worlds", WORLDS, "--configs", "oracle", "--config", f"x={bad}", *out]) == 2
    _one_line_error(capsys, f"{bad}:", "costmap.robot_radiuss", "robot_radius")
    assert CLI.main(["--split", "test+holdout", *out]) == 2
    _one_line_error(capsys, "--split", "'holdout'")
    assert not (tmp_path / "out").exists()


def test_a_results_stem_that_is_not_a_plain_file_name_is_refused(capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        CLI.main(["--stem", "../nav", "--quiet"])
    assert exc.value.code == 2
    assert "--stem: must be a plain file name" in capsys.readouterr().err


def test_the_default_request_is_over_200_pairs_in_every_category_of_test_and_new() -> None:
    worlds = bm.split_world_list(bm.DEFAULT_SPLITS)
    assert {bm.world_split(c, s) for c, s in worlds} == {"test", "new"}
    assert {c for c, _ in worlds} == {"office", "kitchen", "living_room", "bedroom", "bathroom"}
    assert len(worlds) * bm.Settings().pairs_per_world >= 200
    assert bm.split_list("val") == ("val",)


def test_a_worlds_pairs_depend_on_the_seed_and_that_world_alone() -> None:
    both, _ = bm.sample_pairs(bm.parse_worlds(WORLDS), bm.Settings(pairs_per_world=2))
    alone, _ = bm.sample_pairs([("bathroom", 300)], bm.Settings(pairs_per_world=3))
    assert alone[0].pairs[:2] == both[1].pairs
    other, _ = bm.sample_pairs([("bathroom", 300)], bm.Settings(seed=1, pairs_per_world=2))
    assert other[0].pairs != both[1].pairs
    p = both[0].pairs[0]
    assert ((p.start[0] - p.goal[0]) ** 2 + (p.start[1] - p.goal[1]) ** 2) ** 0.5 >= 3.0


def test_learned_online_is_the_learned_stack_learning_synchronously() -> None:
    import dataclasses

    from navstack.layers.learned import model_folder
    from navstack.learning import BUNDLED_MODEL

    learned = bm.BUILTIN_CONFIGS["learned"].load()
    online = bm.BUILTIN_CONFIGS["learned_online"].load()
    (a,) = [p for p in learned.costmap.plugins if p.type == "learned"]
    (b,) = [p for p in online.costmap.plugins if p.type == "learned"]
    assert (a.params.online, b.params.online, b.params.online_mode) == (False, True, "sync")
    # configs/learned.yaml's network learning (the student fine-tuned on the truth)
    assert model_folder(b.params).resolve() == model_folder(a.params).resolve()
    assert model_folder(b.params).resolve() == (BUNDLED_MODEL.parent / "student_truth").resolve()
    # until its first bump it is the frozen learned stack: the same settings otherwise
    same = dataclasses.replace(b.params, online=False, online_mode=a.params.online_mode)
    assert same == a.params
    assert online.controller == learned.controller
    assert bm.BUILTIN_CONFIGS["oracle"].map == "oracle"
    with pytest.raises(ScenarioError, match="no learned layer"):
        bm.BenchConfig("x", bm.BUILTIN_CONFIGS["baseline"].path, online=True).load()


def _rec(config: str, split: str, ok: bool, coll: int, t: float, path: float, reason: str):
    return {
        "config": config,
        "split": split,
        "category": "office",
        "world": f"office_{split}",
        "reached_goal": ok,
        "collisions": coll,
        "time_s": t,
        "path_length_m": path,
        "reason": "goal" if ok else reason,
        "wall_s": 1.0,
    }


def test_aggregation_counts_success_collisions_times_and_failure_reasons() -> None:
    records = [
        _rec("a", "test", True, 0, 10.0, 4.0, ""),
        _rec("a", "test", True, 2, 20.0, 6.0, ""),
        _rec("a", "new", False, 3, 30.0, 2.0, "too_many_collisions"),
        _rec("a", "new", False, 0, 120.0, 0.0, "time_limit"),
        _rec("b", "test", False, 1, 5.0, 1.0, "recoveries_exhausted"),
    ]
    agg = bm.aggregate(records, ["a", "b"])
    a = agg["summary"]["a"]
    assert a["runs"] == 4 and a["success_rate"] == 0.5
    assert a["collisions_total"] == 5 and a["collisions_per_run"] == 1.25
    assert a["collision_run_share"] == 0.5
    assert a["mean_time_to_goal_s"] == 15.0 and a["mean_time_s"] == 45.0
    assert a["mean_path_length_m"] == 3.0
    assert a["failures"] == {"time_limit": 1, "too_many_collisions": 1}
    assert agg["by_split"]["a"]["test"]["success_rate"] == 1.0
    assert agg["by_split"]["a"]["new"]["mean_time_to_goal_s"] is None
    b = agg["summary"]["b"]
    assert (b["success_rate"], b["mean_time_to_goal_s"], b["collision_run_share"]) == (
        0.0,
        None,
        1.0,
    )
    assert list(agg["by_world"]["a"]) == ["office_test", "office_new"]
    assert bm.timings(records)["a"]["run_wall_s_mean"] == 1.0

"""Nothing deleted, nothing lost: every finished run is on disk at once, a folder with
another set's outputs is refused, and a set interrupted anywhere (an exception at each write,
or kill -9 at random points) resumes to the same files as an uninterrupted one."""

from __future__ import annotations

import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import sims.scenario as scenario_mod
from navstack.errors import ScenarioError
from navstack.experience import ExperienceStore
from navstack.grid import OccupancyGrid
from navstack.mapio import save_map
from sims.ground_truth import world_grid
from sims.scenario import load_scenario, run_scenario
from sims.worlds import generate_world

ROOT = Path(__file__).resolve().parents[2]
BUMPER = ROOT / "configs" / "bumper.yaml"
#: The files whose bytes an interrupted and resumed set must share with an uninterrupted one
#: (timings.json and progress.json hold wall-clock times).
SAME = ("runs.jsonl", "summary.json", "experience.jsonl", "memory.npz")
RUNS = 3


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    """A scenario whose robot bumps: the Fig. 1 office on a map that shows nothing (so it
    drives into the middle table), and the reference: its uninterrupted set of runs."""
    tmp = tmp_path_factory.mktemp("outputs")
    info = world_grid(generate_world("fig1_office", 0), 0.05)
    save_map(OccupancyGrid(info, np.zeros(info.shape, np.float32)), tmp / "blank.yaml")
    scen = tmp / "s.yaml"
    scen.write_text(
        "name: outputs\nworld: {name: fig1_office}\nmap: {source: file, file: blank.yaml}\n"
        f"start: [1.5, 4.5, 0.0]\ngoal: [7.5, 4.5]\nconfig: {BUMPER}\nruns: {RUNS}\n"
        "time_limit: 10.0\n"
    )
    ref = tmp / "ref"
    run(scen, ref)
    return scen, ref


def run(scen: Path, out: Path, **kw):
    spec, base = load_scenario(scen)
    return run_scenario(spec, base=base, out=out, progress=False, source=str(scen), **kw)


def assert_same_files(out: Path, ref: Path) -> None:
    for name in SAME:
        assert (out / name).read_bytes() == (ref / name).read_bytes(), name
    assert sorted(p.name for p in out.glob("run_*.png")) == sorted(
        p.name for p in ref.glob("run_*.png")
    )


def test_the_reference_set_has_runs_experience_and_memory(setup):
    _, ref = setup
    assert len((ref / "runs.jsonl").read_text().splitlines()) == RUNS
    assert (ref / "experience.jsonl").stat().st_size > 0  # the robot bumped
    assert json.loads((ref / "summary.json").read_text())["runs"] == RUNS


def test_outputs_get_the_umask_permissions_not_0600(setup):
    _, ref = setup
    mask = os.umask(0o022)
    os.umask(mask)
    for name in (*SAME, "timings.json", "progress.json"):
        assert (ref / name).stat().st_mode & 0o777 == 0o666 & ~mask, name


def test_a_folder_with_outputs_is_refused_and_left_as_it_was(setup, tmp_path):
    scen, ref = setup
    out = tmp_path / "out"
    shutil.copytree(ref, out)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    with pytest.raises(ScenarioError, match="--resume continues it, --overwrite starts afresh"):
        run(scen, out)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_overwrite_keeps_the_old_experience_aside_and_drops_stale_outputs(setup, tmp_path):
    scen, ref = setup
    out = tmp_path / "out"
    shutil.copytree(ref, out)
    (out / "run_009.png").write_bytes(b"an old picture")
    run(scen, out, runs=1, overwrite=True)
    assert (out / "experience-1.jsonl").read_bytes() == (ref / "experience.jsonl").read_bytes()
    assert not (out / "run_009.png").exists()
    assert json.loads((out / "summary.json").read_text())["runs"] == 1
    assert len((out / "runs.jsonl").read_text().splitlines()) == 1
    run(scen, out, runs=1, overwrite=True)  # and again: a second copy aside, none lost
    assert (out / "experience-2.jsonl").exists() and (out / "experience-1.jsonl").exists()


def test_each_finished_run_is_on_disk_before_the_next_one_starts(setup, tmp_path, monkeypatch):
    scen, _ = setup
    out = tmp_path / "out"
    seen = []
    real = scenario_mod.run_once

    def spy(**kw):
        lines = (out / "runs.jsonl").read_text().splitlines() if kw["run"] else []
        summary = json.loads((out / "summary.json").read_text()) if kw["run"] else {"runs": 0}
        seen.append((kw["run"], len(lines), summary["runs"]))
        return real(**kw)

    monkeypatch.setattr(scenario_mod, "run_once", spy)
    run(scen, out)
    assert seen == [(i, i, i) for i in range(RUNS)]


class Crash(BaseException):
    """What a power cut looks like to the code: it stops, mid-way."""


def crash_at(monkeypatch, where: str, call: int) -> None:
    """Make the ``call``-th write of kind ``where`` stop the process-to-be."""
    count = {"n": 0}

    def due() -> bool:
        count["n"] += 1
        return count["n"] == call

    if where == "experience":
        real_add = ExperienceStore.add

        def add(self, example):
            if due():
                with open(self.path, "a", encoding="utf-8") as f:
                    f.write('{"time": 1.0, "po')  # torn
                raise Crash
            real_add(self, example)

        monkeypatch.setattr(ExperienceStore, "add", add)
    elif where == "runs.jsonl":
        real_append = scenario_mod.append_line

        def append(path, line):
            if due():
                with open(path, "a", encoding="utf-8") as f:
                    f.write(line[: len(line) // 2])  # torn
                raise Crash
            return real_append(path, line)

        monkeypatch.setattr(scenario_mod, "append_line", append)
    elif where in ("progress.json", "summary.json", "timings.json"):
        real_write = scenario_mod.atomic_write

        def write(path, payload):
            if Path(path).name == where and due():
                raise Crash
            real_write(path, payload)

        monkeypatch.setattr(scenario_mod, "atomic_write", write)
    elif where in ("memory.npz", ".memory"):
        real_save = scenario_mod.save_memory

        def save(path, memory):
            if Path(path).name.startswith(where) and due():
                raise Crash
            return real_save(path, memory)

        monkeypatch.setattr(scenario_mod, "save_memory", save)


@pytest.mark.parametrize(
    ("where", "call"),
    [
        ("experience", 3),  # inside a run, a torn example on disk
        (".memory", 2),  # the slot of run 1
        ("runs.jsonl", 2),  # run 1's line, torn
        ("progress.json", 2),  # run 0 committed (call 1 is the fresh folder's)
        ("summary.json", 2),  # after run 1's commit
        ("memory.npz", 1),  # after run 0's commit, before its memory.npz
    ],
)
def test_a_crash_at_any_write_then_resume_gives_the_uninterrupted_files(
    setup, tmp_path, monkeypatch, where, call
):
    scen, ref = setup
    out = tmp_path / "out"
    with monkeypatch.context() as m:
        crash_at(m, where, call)
        with pytest.raises(Crash):
            run(scen, out)
    if (out / "runs.jsonl").exists():  # what is there is a prefix, never more
        assert (ref / "runs.jsonl").read_bytes().startswith((out / "runs.jsonl").read_bytes())
    run(scen, out, resume=True)
    assert_same_files(out, ref)


def test_resume_of_a_finished_set_changes_nothing_and_more_runs_extend_it(setup, tmp_path):
    scen, ref = setup
    out = tmp_path / "out"
    run(scen, out, runs=2)
    run(scen, out, runs=2, resume=True)
    assert len((out / "runs.jsonl").read_text().splitlines()) == 2
    run(scen, out, resume=True)  # the scenario's 3 runs: the same files as 3 at once
    assert_same_files(out, ref)


def test_resume_with_another_seed_or_config_is_refused(setup, tmp_path):
    scen, ref = setup
    out = tmp_path / "out"
    shutil.copytree(ref, out)
    with pytest.raises(ScenarioError, match="another scenario, config or seed"):
        run(scen, out, seed=7, resume=True)


def test_runs_jsonl_is_strict_json(setup):
    _, ref = setup

    def refuse(constant):
        raise AssertionError(constant)

    for line in (ref / "runs.jsonl").read_text().splitlines():
        json.loads(line, parse_constant=refuse)


def test_kill_9_at_random_points_then_resume_gives_the_uninterrupted_files(setup, tmp_path):
    """The CLI in a subprocess, killed with SIGKILL at random moments while it writes: each
    kill comes a random 0-0.3 s after this process added to runs.jsonl or to the experience
    store (one chosen at random), so it lands between or in the writes of later runs, on a
    fast machine as on a slow one. After each kill the store
    and runs.jsonl are prefixes of the uninterrupted files, and the last resume leaves exactly
    them."""
    scen, ref = setup
    out = tmp_path / "out"
    env = {**os.environ, "MPLBACKEND": "Agg", "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "navstack.cli", "run", str(scen), "--out", str(out)]
    cmd += ["--quiet", "--resume"]
    watched = [out / "runs.jsonl", out / "experience.jsonl"]

    def sizes() -> list[int]:
        return [p.stat().st_size if p.exists() else -1 for p in watched]

    rng = random.Random(12)
    kills = 0
    for _attempt in range(12):
        which = rng.randrange(len(watched))  # wait for a run's record or an experience
        before = sizes()[which]
        proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        deadline = time.monotonic() + 120
        while proc.poll() is None and sizes()[which] == before and time.monotonic() < deadline:
            time.sleep(0.01)  # until this process has written it
        time.sleep(rng.uniform(0.0, 0.3))
        if proc.poll() is not None:
            _, err = proc.communicate()
            assert proc.returncode == 0, err.decode()
            if kills:
                break
            shutil.rmtree(out)  # finished before the first kill: start again
            continue
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        proc.stderr.close()
        kills += 1
        for name in ("experience.jsonl", "runs.jsonl"):
            if (out / name).exists():
                assert (ref / name).read_bytes().startswith((out / name).read_bytes()), name
        if kills == 4:
            break
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert kills >= 1
    assert_same_files(out, ref)

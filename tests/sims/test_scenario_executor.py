"""A run set without memory fans out over an executor and writes the files one process writes."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from navstack.executor import ExecutorSpec
from navstack.grid import OccupancyGrid
from navstack.mapio import save_map
from sims.ground_truth import world_grid
from sims.scenario import load_scenario, run_scenario
from sims.worlds import generate_world

ROOT = Path(__file__).resolve().parents[2]
#: Files with no wall-clock time in them.
SAME = ("runs.jsonl", "summary.json", "experience.jsonl")


def _scenario(tmp: Path, memory: bool) -> Path:
    """Sampled pairs in the Fig. 1 office on a map that shows nothing (the robot bumps, so
    the runs log experience)."""
    info = world_grid(generate_world("fig1_office", 0), 0.05)
    save_map(OccupancyGrid(info, np.zeros(info.shape, np.float32)), tmp / "blank.yaml")
    scen = tmp / f"s{int(memory)}.yaml"
    scen.write_text(
        "name: fanned\nworld: {name: fig1_office}\nmap: {source: file, file: blank.yaml}\n"
        "sampler: {min_distance: 3.0}\n"
        f"config: {ROOT / 'configs' / 'bumper.yaml'}\nruns: 4\nseed: 3\ntime_limit: 8.0\n"
        f"memory: {{across_runs: {str(memory).lower()}}}\n"
    )
    return scen


def _run(scen: Path, out: Path, executor: ExecutorSpec | None):
    spec, base = load_scenario(scen)
    return run_scenario(spec, base=base, out=out, progress=False, executor=executor)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("fanned")
    scen = _scenario(tmp, memory=False)
    _run(scen, tmp / "ref", None)
    return scen, tmp / "ref"


def _same(out: Path, ref: Path) -> None:
    for name in SAME:
        assert (out / name).read_bytes() == (ref / name).read_bytes(), name
    pngs = sorted(p.name for p in ref.glob("run_*.png"))
    assert sorted(p.name for p in out.glob("run_*.png")) == pngs and len(pngs) == 4
    for name in pngs:
        assert (out / name).read_bytes() == (ref / name).read_bytes(), name


def test_the_reference_logs_experience(reference) -> None:
    _, ref = reference
    assert len((ref / "runs.jsonl").read_text().splitlines()) == 4
    assert (ref / "experience.jsonl").stat().st_size > 0


def test_a_local_pool_writes_the_files_of_one_process(reference, tmp_path: Path) -> None:
    scen, ref = reference
    result = _run(scen, tmp_path / "pool", ExecutorSpec(workers=2))
    assert [r.run for r in result.records] == [0, 1, 2, 3]
    _same(tmp_path / "pool", ref)


def test_ray_writes_the_files_of_one_process(reference, tmp_path: Path) -> None:
    ray = pytest.importorskip("ray")
    scen, ref = reference
    try:
        _run(scen, tmp_path / "ray", ExecutorSpec(kind="ray", workers=2))
    finally:
        ray.shutdown()
    _same(tmp_path / "ray", ref)


def test_a_set_with_memory_runs_in_order_whatever_the_executor(tmp_path: Path) -> None:
    scen = _scenario(tmp_path, memory=True)
    _run(scen, tmp_path / "one", None)
    _run(scen, tmp_path / "two", ExecutorSpec(workers=2))
    for name in (*SAME, "memory.npz"):
        assert (tmp_path / "two" / name).read_bytes() == (tmp_path / "one" / name).read_bytes()

"""Collection over worlds: the dataset directory, worker independence, overwrite and resume."""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

import sims.collection as collection
from navstack.errors import NavstackError
from navstack.learning.dataset import CollisionDataset
from sims.collection import collect
from sims.driving import CollectionParams
from sims.mapping import ExplorationParams

#: Coarse exploration keeps the end-to-end tests fast; the maps are still real maps.
FAST = CollectionParams(exploration=ExplorationParams(spacing=1.0, headings=1))
TINY_WORLDS = [("bathroom", 0), ("bathroom", 1), ("bathroom", 2)]


def _digests(root: Path) -> dict[str, str]:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("tiny") / "ds"
    return collect(
        "val", out, 301, workers=1, seed=3, worlds=TINY_WORLDS, params=FAST, progress=False
    )


def test_collect_writes_manifest_maps_worlds_and_both_tables(tiny):
    names = [f"bathroom_{s}" for _, s in TINY_WORLDS]
    for name in names:
        for f in ("world.json", "occupancy.yaml", "occupancy.pgm"):
            assert (tiny / name / f).is_file()
    assert (tiny / "examples.csv").is_file() and (tiny / "examples.npz").is_file()
    assert not (tiny / ".parts").exists()
    m = json.loads((tiny / "manifest.json").read_text())
    assert m["format"] == "navstack.collision_dataset/1"
    assert (m["split"], m["seed"], m["examples"], m["resolution"]) == ("val", 3, 301, 0.05)
    assert [w["name"] for w in m["worlds"]] == names
    assert m["positives"] + m["negatives"] == 301
    assert m["canonical_table"] == "examples.csv"


def test_examples_are_shared_evenly_with_the_remainder_to_the_first_worlds(tiny):
    m = json.loads((tiny / "manifest.json").read_text())
    assert [w["examples"] for w in m["worlds"]] == [101, 100, 100]


def test_every_collected_world_has_its_ground_truth_map_for_validation(tiny):
    from navstack.learning.metrics import COLLISION, FREE
    from sims.ground_truth import collision_labels
    from sims.world import World

    ds = CollisionDataset.load(tiny)
    assert set(ds.truths) == set(ds.names)
    for name in ds.names:
        truth = ds.truths[name]
        world = World.load(tiny / name / "world.json")
        np.testing.assert_array_equal(truth, collision_labels(world, ds.maps[name].info))
        assert (truth == COLLISION).any() and (truth == FREE).any()


def test_collected_dataset_loads_with_the_manifest_counts(tiny):
    ds = CollisionDataset.load(tiny)
    m = json.loads((tiny / "manifest.json").read_text())
    assert len(ds) == 301 and ds.positives == m["positives"]
    assert ds.table_source == "npz"
    assert ds.patches(20, indices=[0, 150, 300]).shape == (3, 20, 20)


def test_collection_is_byte_identical_for_one_and_two_workers(tiny, tmp_path):
    out = collect(
        "val",
        tmp_path / "k2",
        301,
        workers=2,
        seed=3,
        worlds=TINY_WORLDS,
        params=FAST,
        progress=False,
    )
    assert _digests(out) == _digests(tiny)


def test_collection_on_ray_is_byte_identical_to_one_process(tiny, tmp_path):
    ray = pytest.importorskip("ray")
    from navstack.executor import ExecutorSpec

    try:
        out = collect(
            "val",
            tmp_path / "ray",
            301,
            executor=ExecutorSpec(kind="ray", workers=2),
            seed=3,
            worlds=TINY_WORLDS,
            params=FAST,
            progress=False,
        )
    finally:
        ray.shutdown()
    assert _digests(out) == _digests(tiny)


def test_a_non_empty_output_directory_without_overwrite_is_an_error(tiny):
    with pytest.raises(NavstackError, match="not empty.*--overwrite"):
        collect("val", tiny, 301, seed=3, worlds=TINY_WORLDS, params=FAST, progress=False)


def test_overwrite_refuses_a_directory_that_is_not_a_dataset(tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(NavstackError, match="not a collision dataset"):
        collect(
            "val", tmp_path, 10, overwrite=True, worlds=TINY_WORLDS[:1], params=FAST, progress=False
        )
    assert (tmp_path / "notes.txt").read_text() == "mine"


def test_overwrite_replaces_a_previous_dataset(tmp_path):
    out = tmp_path / "ds"
    collect("val", out, 20, seed=1, worlds=TINY_WORLDS[:2], params=FAST, progress=False)
    collect(
        "val", out, 10, seed=2, overwrite=True, worlds=TINY_WORLDS[:1], params=FAST, progress=False
    )
    m = json.loads((out / "manifest.json").read_text())
    assert (m["seed"], m["examples"]) == (2, 10)
    assert not (out / "bathroom_1").exists()


def test_resume_redoes_only_unfinished_worlds_and_gives_the_same_bytes(tiny, tmp_path, monkeypatch):
    out = tmp_path / "ds"
    real = collection._run_job
    calls: list[int] = []

    def crash_on_third(job):
        calls.append(job.index)
        if job.index == 2:
            raise KeyboardInterrupt
        return real(job)

    monkeypatch.setattr(collection, "_run_job", crash_on_third)
    with pytest.raises(KeyboardInterrupt):
        collect("val", out, 301, seed=3, worlds=TINY_WORLDS, params=FAST, progress=False)
    assert not (out / "manifest.json").exists()
    calls.clear()

    def counting(job):
        calls.append(job.index)
        return real(job)

    monkeypatch.setattr(collection, "_run_job", counting)
    collect("val", out, 301, seed=3, resume=True, worlds=TINY_WORLDS, params=FAST, progress=False)
    assert calls == [2]
    assert _digests(out) == _digests(tiny)


def test_resume_of_a_finished_identical_dataset_does_nothing(tiny, tmp_path, monkeypatch):
    out = tmp_path / "ds"
    shutil.copytree(tiny, out)
    monkeypatch.setattr(collection, "_run_job", lambda job: pytest.fail("recollected"))
    collect("val", out, 301, seed=3, resume=True, worlds=TINY_WORLDS, params=FAST, progress=False)


def test_resume_refuses_a_finished_dataset_of_other_arguments(tiny, tmp_path):
    out = tmp_path / "ds"
    shutil.copytree(tiny, out)
    with pytest.raises(NavstackError, match="different request"):
        collect(
            "val", out, 301, seed=4, resume=True, worlds=TINY_WORLDS, params=FAST, progress=False
        )


def test_examples_must_be_a_positive_count(tmp_path):
    with pytest.raises(NavstackError, match="--examples"):
        collect("val", tmp_path / "x", 0, worlds=TINY_WORLDS, params=FAST, progress=False)

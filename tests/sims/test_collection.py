"""Teleport-and-drive collection: exact drives, example labels, the dataset directory."""

from __future__ import annotations

import argparse
import hashlib
import itertools
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

import sims.collection as collection
from navstack.errors import NavstackError
from navstack.learning.dataset import CollisionDataset
from sims.collection import (
    CollectionParams,
    StraightDriver,
    add_collect_arguments,
    collect,
    collect_world,
    distance_at,
)
from sims.geometry import box, cylinder, transform
from sims.mapping import ExplorationParams
from sims.physics import Simulator
from sims.robot import RobotSpec
from sims.worlds import Item, World, generate_world

R = RobotSpec().radius
V, A = RobotSpec().max_v, RobotSpec().max_acc
#: Coarse exploration keeps the end-to-end tests fast; the maps are still real maps.
FAST = CollectionParams(exploration=ExplorationParams(spacing=1.0, headings=1))
TINY_WORLDS = [("bathroom", 0), ("bathroom", 1), ("bathroom", 2)]


def _room(items: list[Item], w: float = 6.0, h: float = 4.0) -> World:
    walls = [
        box("wall_s", w / 2, -0.05, w + 0.2, 0.1, 0.0, 2.5),
        box("wall_n", w / 2, h + 0.05, w + 0.2, 0.1, 0.0, 2.5),
        box("wall_w", -0.05, h / 2, 0.1, h, 0.0, 2.5),
        box("wall_e", w + 0.05, h / 2, 0.1, h, 0.0, 2.5),
    ]
    return World("room", "office", 0, w, h, walls, items, (1.0, 2.0))


def _table(x: float, y: float) -> Item:
    legs = [
        cylinder(f"leg{i}", sx * 0.55, sy * 0.35, 0.02, 0.0, 0.72)
        for i, (sx, sy) in enumerate([(-1, -1), (1, -1), (1, 1), (-1, 1)])
    ]
    parts = [*legs, box("top", 0, 0, 1.2, 0.8, 0.72, 0.75)]
    return Item("table", (x, y, 0.0), [transform(p, x, y, 0.0) for p in parts])


def _physics_bump(sim: Simulator, x: float, y: float, theta: float):
    sim.set_pose(x, y, theta)
    for _ in range(400):
        events = sim.step(V, 0.0, 0.1)
        if events:
            return events[0]
    raise AssertionError("the simulated robot never bumped")


@pytest.fixture(scope="module")
def office() -> World:
    return generate_world("office", 0)


def test_swept_circle_cast_matches_the_physics_bump_within_a_centimetre(office):
    sim = Simulator(world=office)
    driver = StraightDriver(sim)
    rng = np.random.default_rng(7)
    x0, y0 = office.free_point
    checked = 0
    while checked < 6:
        x, y = x0 + rng.uniform(-1.0, 1.0), y0 + rng.uniform(-1.0, 1.0)
        theta = float(rng.uniform(-math.pi, math.pi))
        if sim.pose_collides(x, y, margin=0.01):
            continue
        contact = driver.cast(x, y, theta, 10.0)
        bump = _physics_bump(sim, x, y, theta)
        assert math.dist(contact.point, bump.point) < 0.01
        assert np.dot(contact.direction, bump.direction) > 0.99
        assert contact.part == bump.part
        checked += 1


def test_drive_profile_matches_the_simulated_robot_every_second(office):
    sim = Simulator(world=office)
    x, y = office.free_point
    theta = 1.0
    clear = StraightDriver(sim).cast(x, y, theta, 10.0).distance
    sim.set_pose(x, y, theta)
    for k in range(1, 20):
        if distance_at(k + 0.5, V, A) > clear:
            break
        sim.step(V, 0.0, 1.0)
        px, py, _ = sim.pose
        assert abs(math.hypot(px - x, py - y) - distance_at(k, V, A)) < 0.01


def test_cast_hits_the_invisible_table_top_between_the_legs():
    driver = StraightDriver(Simulator(world=_room([_table(4.0, 2.0)])))
    contact = driver.cast(1.0, 2.0, 0.0, 10.0)
    assert contact.part == "top"
    assert contact.point[0] == pytest.approx(3.4, abs=1e-6)
    assert contact.direction == pytest.approx((1.0, 0.0), abs=1e-9)


def test_cast_finds_nothing_beyond_its_reach():
    driver = StraightDriver(Simulator(world=_room([])))
    assert driver.cast(1.0, 2.0, 0.0, 1.0) is None


def test_collect_world_gives_exactly_the_requested_number_of_examples():
    ex = collect_world(_room([_table(4.0, 2.0)]), 333, np.random.default_rng(0))
    assert ex.poses.shape == (333, 3) and ex.labels.shape == (333,)
    assert set(np.unique(ex.labels)) == {0, 1}


def test_collision_examples_touch_an_obstacle_and_face_into_it():
    world = _room([_table(4.0, 2.0)])
    sim = Simulator(world=world)
    ex = collect_world(world, 400, np.random.default_rng(1))
    for x, y, theta in ex.poses[ex.labels == 1]:
        cx, cy = x - R * math.cos(theta), y - R * math.sin(theta)  # robot centre at impact
        assert sim.pose_collides(cx, cy, margin=0.002)
        assert not sim.pose_collides(cx, cy, margin=-0.002)


def test_free_examples_are_front_point_and_footprint_point_of_a_clear_pose():
    world = _room([_table(4.0, 2.0)])
    sim = Simulator(world=world)
    ex = collect_world(world, 600, np.random.default_rng(2))
    checked = 0
    i = 0
    while i < len(ex.labels) - 1:
        if ex.labels[i] == 0:
            (fx, fy, th), (px, py, th2) = ex.poses[i], ex.poses[i + 1]
            cx, cy = fx - R * math.cos(th), fy - R * math.sin(th)
            assert th2 == th
            assert math.hypot(px - cx, py - cy) <= R + 1e-9
            assert not sim.pose_collides(cx, cy)
            checked += 1
            i += 2
        else:
            i += 1
    assert checked > 20


def test_free_examples_of_one_drive_are_half_a_metre_apart():
    ex = collect_world(_room([], w=10.0, h=8.0), 300, np.random.default_rng(3))
    fronts, i = [], 0
    while i < len(ex.labels) - 1:  # a drive: (front, footprint) pairs, then its bump
        if ex.labels[i] == 0:
            fronts.append(i)
            i += 2
        else:
            i += 1
    steps = [
        math.dist(ex.poses[a, :2], ex.poses[b, :2])
        for a, b in itertools.pairwise(fronts)
        if b == a + 2  # consecutive seconds of the same drive
    ]
    assert len(steps) > 10
    assert np.allclose(steps, V * 1.0, atol=1e-9)


def test_a_drive_without_a_bump_ends_at_the_time_cap():
    params = CollectionParams(time_cap=2.0)
    ex = collect_world(_room([], w=10.0, h=8.0), 200, np.random.default_rng(4), params)
    assert ex.timeouts > 0
    assert ex.driving_time <= ex.drives * 2.0 + 1e-9
    # Every drive bumps once unless capped (the last drive may be cut before its bump).
    bumps = np.count_nonzero(ex.labels == 1)
    assert ex.drives - ex.timeouts - 1 <= bumps <= ex.drives - ex.timeouts


def test_collect_world_is_reproducible_for_a_seed_and_varies_between_seeds():
    world = _room([_table(4.0, 2.0)])
    a = collect_world(world, 100, np.random.default_rng(5))
    b = collect_world(world, 100, np.random.default_rng(5))
    c = collect_world(world, 100, np.random.default_rng(6))
    assert np.array_equal(a.poses, b.poses) and np.array_equal(a.labels, b.labels)
    assert not np.array_equal(a.poses, c.poses)


# ---------------------------------------------------------------------------- datasets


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


def test_cli_arguments_have_defaults_and_exclude_overwrite_with_resume():
    parser = argparse.ArgumentParser(prog="navstack collect")
    add_collect_arguments(parser)
    args = parser.parse_args(["--out", "d"])
    assert (args.split, args.examples, args.seed, args.resolution) == ("train", 200_000, 0, 0.05)
    assert args.handler is collection.run_collect
    with pytest.raises(SystemExit):
        parser.parse_args(["--out", "d", "--overwrite", "--resume"])

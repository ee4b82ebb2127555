"""Collision datasets: the directory format, its errors, selection and retraining helpers."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from navstack.errors import MapFormatError, NavstackError
from navstack.experience import CollisionExample
from navstack.grid import GridInfo, OccupancyGrid
from navstack.learning.dataset import FORMAT, CollisionDataset, write_dataset, write_table
from navstack.learning.patches import extract_patches


def _grid(seed: int, rows: int = 30, cols: int = 40) -> OccupancyGrid:
    rng = np.random.default_rng(seed)
    data = rng.choice(np.array([0.0, 1.0, np.nan], dtype=np.float32), size=(rows, cols))
    return OccupancyGrid(GridInfo(0.05, cols, rows, -0.5, -0.25, 0.0), data)


def _dataset(seed: int = 0, names: tuple[str, ...] = ("a", "b"), n: int = 12) -> CollisionDataset:
    rng = np.random.default_rng(seed)
    maps = {name: _grid(seed * 10 + i) for i, name in enumerate(names)}
    poses = np.column_stack(
        [rng.uniform(0, 1.4, n), rng.uniform(0, 1.2, n), rng.uniform(-math.pi, math.pi, n)]
    )
    return CollisionDataset(
        maps=maps,
        world=rng.integers(0, len(names), n),
        poses=poses,
        labels=rng.integers(0, 2, n),
    )


@pytest.fixture
def saved(tmp_path) -> Path:
    return _dataset().save(tmp_path / "ds")


def _manifest(root: Path) -> dict:
    return json.loads((root / "manifest.json").read_text())


def test_saved_dataset_loads_back_with_the_same_maps_and_examples(saved):
    orig = _dataset()
    ds = CollisionDataset.load(saved)
    assert ds.names == ("a", "b")
    assert np.array_equal(ds.world, orig.world) and np.array_equal(ds.labels, orig.labels)
    assert np.allclose(ds.poses, orig.poses, atol=5e-7)
    for name in ds.names:
        assert np.array_equal(ds.trinary(name), orig.maps[name].trinary())
        assert ds.maps[name].info == orig.maps[name].info


def test_the_npz_cache_holds_exactly_what_the_csv_says(saved):
    fast = CollisionDataset.load(saved)
    (saved / "examples.npz").unlink()
    slow = CollisionDataset.load(saved)
    assert (fast.table_source, slow.table_source) == ("npz", "csv")
    assert np.array_equal(fast.poses, slow.poses)
    assert np.array_equal(fast.world, slow.world) and np.array_equal(fast.labels, slow.labels)


def test_an_edited_csv_wins_over_the_stale_npz_cache(saved):
    with open(saved / "examples.csv", "a") as f:
        f.write("b,0.100000,0.200000,0.300000,1\n")
    ds = CollisionDataset.load(saved)
    assert ds.table_source == "csv" and len(ds) == 13
    assert ds.poses[-1].tolist() == [0.1, 0.2, 0.3] and ds.labels[-1] == 1


def test_the_same_table_is_written_as_the_same_bytes(tmp_path):
    ds = _dataset()
    for d in ("x", "y"):
        write_table(tmp_path / d, ds.names, ds.world, ds.poses, ds.labels)
    for f in ("examples.csv", "examples.npz"):
        assert (tmp_path / "x" / f).read_bytes() == (tmp_path / "y" / f).read_bytes()


def test_write_dataset_counts_each_world_and_keeps_its_extra_keys(tmp_path):
    ds = _dataset()
    doc = write_dataset(
        tmp_path,
        ds.names,
        ds.world,
        ds.poses,
        ds.labels,
        worlds=[{"seed": 1}, {"seed": 2, "examples": -1}],
        meta={"split": "val", "format": "mine"},
    )
    assert doc == _manifest(tmp_path)
    assert (doc["format"], doc["split"], doc["examples"]) == (FORMAT, "val", len(ds))
    for i, (w, seed) in enumerate(zip(doc["worlds"], (1, 2), strict=True)):
        mine = ds.labels[ds.world == i]
        assert (w["name"], w["seed"]) == (ds.names[i], seed)
        assert w["map"] == f"{w['name']}/occupancy.yaml"
        assert (w["examples"], w["positives"]) == (len(mine), int(mine.sum()))


def test_a_saved_dataset_has_the_manifest_write_dataset_gives(tmp_path):
    ds = _dataset()
    ds.save(tmp_path / "saved", meta={"note": "x"})
    write_dataset(tmp_path / "written", ds.names, ds.world, ds.poses, ds.labels, meta={"note": "x"})
    for f in ("manifest.json", "examples.csv", "examples.npz"):
        assert (tmp_path / "saved" / f).read_bytes() == (tmp_path / "written" / f).read_bytes()


def test_a_missing_manifest_is_an_error_naming_the_file(tmp_path):
    with pytest.raises(NavstackError, match=r"manifest\.json: manifest not found"):
        CollisionDataset.load(tmp_path)


def test_a_manifest_that_is_not_json_names_the_line(saved):
    (saved / "manifest.json").write_text('{\n "format": \n}')
    with pytest.raises(NavstackError, match=r"manifest\.json: not valid JSON .*line 3"):
        CollisionDataset.load(saved)


def test_a_manifest_without_worlds_names_the_key(saved):
    m = _manifest(saved)
    del m["worlds"]
    (saved / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(NavstackError, match="manifest.json: 'worlds' must be a list"):
        CollisionDataset.load(saved)


def test_a_world_entry_without_a_map_names_the_key(saved):
    m = _manifest(saved)
    del m["worlds"][1]["map"]
    (saved / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(NavstackError, match=r"'worlds\[1\]\.map' must be a non-empty string"):
        CollisionDataset.load(saved)


def test_an_unknown_format_version_is_rejected(saved):
    m = _manifest(saved)
    m["format"] = "navstack.collision_dataset/9"
    (saved / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(NavstackError, match="'format' must be"):
        CollisionDataset.load(saved)


def test_a_missing_example_table_names_the_file(saved):
    (saved / "examples.csv").unlink()
    with pytest.raises(NavstackError, match=r"examples\.csv: example table not found"):
        CollisionDataset.load(saved)


def test_a_missing_map_is_a_map_format_error_naming_the_yaml(saved):
    (saved / "b" / "occupancy.yaml").unlink()
    with pytest.raises(MapFormatError, match=r"b/occupancy\.yaml"):
        CollisionDataset.load(saved)


@pytest.mark.parametrize(
    ("row", "message"),
    [
        ("a,0.1,0.2,0.3,2", r"line 14: 'label' must be 0 or 1, got '2'"),
        ("c,0.1,0.2,0.3,1", r"line 14: 'world' 'c' is not a world of the manifest"),
        ("a,zero,0.2,0.3,1", r"line 14: 'x' must be a finite number, got 'zero'"),
        ("a,0.1,nan,0.3,1", r"line 14: 'y' must be a finite number"),
        ("a,0.1,0.2,1", r"line 14: 4 fields, expected 5"),
    ],
)
def test_a_bad_csv_row_names_the_file_line_and_column(saved, row, message):
    with open(saved / "examples.csv", "a") as f:
        f.write(row + "\n")
    with pytest.raises(NavstackError, match=r"examples\.csv: " + message):
        CollisionDataset.load(saved)


def test_a_csv_header_without_a_column_names_it(saved):
    text = (saved / "examples.csv").read_text().replace("theta", "yaw", 1)
    (saved / "examples.csv").write_text(text)
    with pytest.raises(NavstackError, match="line 1: header lacks column.*theta"):
        CollisionDataset.load(saved)


def test_patches_are_extracted_from_each_examples_own_map():
    ds = _dataset()
    got = ds.patches(20)
    for i in range(len(ds)):
        name = ds.names[ds.world[i]]
        want = extract_patches(ds.maps[name].trinary(), ds.maps[name].info, ds.poses[i : i + 1], 20)
        assert np.array_equal(got[i], want[0])


def test_patches_of_selected_indices_come_in_the_order_asked():
    ds = _dataset()
    idx = [5, 0, 7]
    assert np.array_equal(ds.patches(16, idx), ds.patches(16)[idx])


def test_split_by_world_partitions_examples_and_maps():
    ds = _dataset(names=("a", "b", "c"), n=30)
    inside, outside = ds.split_by_world(["c", "a"])
    assert inside.names == ("c", "a") and outside.names == ("b",)
    assert len(inside) + len(outside) == len(ds)
    for part in (inside, outside):
        for i in range(len(part)):
            j = np.flatnonzero(np.all(ds.poses == part.poses[i], axis=1))[0]
            assert part.names[part.world[i]] == ds.names[ds.world[j]]


def test_split_by_an_unknown_world_is_an_error():
    with pytest.raises(NavstackError, match="unknown world.*zz"):
        _dataset().split_by_world(["zz"])


def test_concat_merges_maps_by_name_and_keeps_each_example_on_its_map():
    one = _dataset(0, names=("a", "b"))
    two = CollisionDataset(
        maps={"c": _grid(99), "a": one.maps["a"]},
        world=[0, 1, 0],
        poses=np.zeros((3, 3)),
        labels=[1, 0, 1],
    )
    both = CollisionDataset.concat(one, two)
    assert both.names == ("a", "b", "c") and len(both) == len(one) + 3
    assert [both.names[w] for w in both.world[-3:]] == ["c", "a", "c"]
    assert [both.names[w] for w in both.world[: len(one)]] == [one.names[w] for w in one.world]


def test_concat_rejects_two_different_maps_under_one_name():
    with pytest.raises(NavstackError, match="world 'a' has different maps"):
        CollisionDataset.concat(_dataset(0), _dataset(1))


def test_add_examples_appends_each_new_example_copies_times():
    base = _dataset()
    new = CollisionDataset(
        maps={"office": _grid(5)},
        world=[0, 0],
        poses=[[0.1, 0.2, 0.3], [0.4, 0.5, 0.6]],
        labels=[1, 1],
    )
    out = base.add_examples(new, copies=100)
    assert len(out) == len(base) + 200
    assert out.names == ("a", "b", "office")
    assert np.count_nonzero(np.all(out.poses == [0.4, 0.5, 0.6], axis=1)) == 100


def test_add_examples_takes_the_robots_own_bumps_and_map():
    bump = CollisionExample(
        time=3.0, pose=(1.0, 1.0, 0.0), point=(1.275, 1.0), direction=(0.0, 1.0), world="office"
    )
    out = _dataset().add_examples([bump], copies=3, maps={"office": _grid(5)})
    assert out.poses[-3:].tolist() == [[1.275, 1.0, math.pi / 2]] * 3
    assert out.labels[-3:].tolist() == [1, 1, 1]
    assert out.names[out.world[-1]] == "office"


def test_a_bump_from_a_world_without_a_map_is_an_error():
    bump = CollisionExample(time=0.0, pose=(0, 0, 0), point=(0, 0), direction=(1, 0), world="x")
    with pytest.raises(NavstackError, match="world 'x' has no map"):
        _dataset().add_examples([bump])


def test_folds_hold_out_every_example_exactly_once():
    ds = _dataset(n=31)
    folds = ds.folds(3, seed=1)
    held = np.concatenate([test.poses for _, test in folds])
    assert len(held) == 31 and len(np.unique(held, axis=0)) == 31
    assert all(len(train) + len(test) == 31 for train, test in folds)


def test_a_world_name_that_breaks_the_csv_is_rejected(tmp_path):
    ds = CollisionDataset(maps={"a,b": _grid(0)}, world=[0], poses=[[0, 0, 0]], labels=[0])
    with pytest.raises(NavstackError, match="world name 'a,b' cannot be used"):
        ds.save(tmp_path / "ds")

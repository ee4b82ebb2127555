"""experiments/table1.py, fig5.py, fig8.py and run_all.py: tiny smoke runs of the paper's
Table I, Fig. 5 and Fig. 8/9, and their bad-argument errors."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


def _load(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "experiments" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def smoke(tmp_path_factory) -> Path:
    """One run_all --smoke of the three training experiments (they share a cache)."""
    root = tmp_path_factory.mktemp("paper")
    code = _load("run_all").main(
        [
            "--smoke",
            "--only",
            "table1",
            "fig5",
            "fig8",
            "--work",
            str(root / "work"),
            "--results",
            str(root / "results"),
        ]
    )
    assert code == 0
    return root / "results"


def test_table1_has_the_papers_rows_beside_ours(smoke: Path) -> None:
    doc = json.loads((smoke / "table1.json").read_text())
    methods = [r["method"] for r in doc["rows"]]
    assert methods[:4] == [
        "occupancy only",
        "LeNet + patch classification",
        "FCN LeNet + bilinear upsample",
        "dilated FCN LeNet",
    ]
    by = {r["method"]: r for r in doc["rows"]}
    for r in doc["rows"]:
        assert 0.0 <= r["ap"] <= 1.0 and 0.0 <= r["precision"] <= 1.0
    # one window at a time is the slow way to run the same network over a map
    assert by["LeNet + patch classification"]["seconds"] > by["dilated FCN LeNet"]["seconds"]
    assert doc["paper"]["dilated FCN LeNet"]["ap"] == pytest.approx(55.66)
    assert (smoke / "table1.csv").read_text().startswith("method,precision,recall,ap,seconds")
    md = (smoke / "table1.md").read_text()
    assert "| dilated FCN LeNet |" in md and "55.66" in md
    assert "python experiments/table1.py --smoke" in md


def test_fig5_scores_known_and_unknown_rooms_per_receptive_field(smoke: Path) -> None:
    doc = json.loads((smoke / "fig5.json").read_text())
    assert [r["n"] for r in doc["rows"]] == [16, 20]
    for r in doc["rows"]:
        assert len(r["known_ap_folds"]) == 3
        assert 0.0 < r["unknown_ap"] <= 1.0 and 0.0 < r["val_map_ap"] <= 1.0
    assert 0.0 < doc["occupancy"]["unknown_ap"] <= 1.0
    assert "best receptive field" in doc["verdict"]
    assert (smoke / "fig5.png").read_bytes()[:4] == b"\x89PNG"


def test_fig8_integrates_bumps_both_ways(smoke: Path) -> None:
    doc = json.loads((smoke / "fig8.json").read_text())
    assert [r["bumps"] for r in doc["retrained"]] == [0, 2, 4]
    (curve,) = doc["online"].values()
    assert [r["bumps"] for r in curve] == [0, 2, 4]
    assert curve[0] == doc["retrained"][0]  # both start from the same network
    # integrating bumps changes the network: retrained and fine-tuned maps differ from the start
    assert doc["retrained"][-1]["ap"] != doc["retrained"][0]["ap"]
    assert curve[-1]["ap"] != curve[0]["ap"]
    assert len(doc["bump_indices"]) == 4
    assert "online from" in (smoke / "fig8.csv").read_text()
    for name in ("fig8.png", "fig9.png"):
        assert (smoke / name).read_bytes()[:4] == b"\x89PNG"


def test_fig8_refuses_bad_arguments(tmp_path: Path, capsys) -> None:
    mod = _load("fig8")
    with pytest.raises(SystemExit) as e:
        mod.main(["--world", "office", "--work", str(tmp_path)])
    assert e.value.code == 2 and "CATEGORY:SEED" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        mod.main(["--bumps", "10", "--counts", "0", "20", "--work", str(tmp_path)])
    assert e.value.code == 2 and "--counts" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())  # nothing collected or trained before the error


def test_distill_ships_a_calibrated_student_and_reuses_it(tmp_path: Path, capsys) -> None:
    mod = _load("distill")
    argv = [
        "--smoke",
        "--work",
        str(tmp_path / "w"),
        "--results",
        str(tmp_path / "r"),
        "--out",
        str(tmp_path / "student"),
    ]
    assert mod.main(argv) == 0
    doc = json.loads((tmp_path / "r" / "distill.json").read_text())
    assert set(doc["rows"]) == {"teacher", "student"} and doc["speedup"] > 0
    for r in doc["rows"].values():
        assert 0.0 < r["layer_ap"] <= 1.0 and 0.0 <= r["hidden_recall"] <= 1.0
    from navstack.learning.checkpoint import load_checkpoint

    _, cfg = load_checkpoint(tmp_path / "student")
    assert cfg.model_type == "student" and cfg.calibration is not None
    capsys.readouterr()
    assert mod.main(argv) == 0  # same settings: evaluated again, not distilled again
    assert "distilled with these settings before" in capsys.readouterr().out


def test_truth_finetune_trains_from_the_student_and_compares_it(tmp_path: Path, capsys) -> None:
    mod = _load("truth_finetune")
    argv = ["--smoke", "--workers", "1", "--work", str(tmp_path / "w")]
    argv += ["--results", str(tmp_path / "r"), "--out", str(tmp_path / "student")]
    assert mod.main(argv) == 0
    doc = json.loads((tmp_path / "r" / "truth_finetune.json").read_text())
    assert set(doc["rows"]) == {"val", "test"}
    for pair in doc["rows"].values():
        assert set(pair) == {"init", "fine-tuned"}
        assert pair["init"]["occupancy_ap"] == pair["fine-tuned"]["occupancy_ap"]
        for r in pair.values():
            assert 0.0 < r["ap"] <= 1.0 and 0.0 <= r["hidden_recall_at_threshold"] <= 1.0
    from navstack.learning.checkpoint import load_checkpoint

    _, cfg = load_checkpoint(tmp_path / "student")
    assert cfg.model_type == "student" and cfg.calibration is not None
    assert cfg.extra["init"] == "student_96" and cfg.extra["truth_maps"] == 2
    assert len(list((tmp_path / "w").glob("truth_cases_*.pkl"))) == 1  # the maps are cached
    capsys.readouterr()
    assert mod.main(argv) == 0  # same settings: evaluated again, not trained again
    assert "fine-tuned with these settings before" in capsys.readouterr().out


def test_truth_finetune_refuses_a_teacher_as_its_start(tmp_path: Path, capsys) -> None:
    from navstack.layers.learned import PAPER_MODEL

    with pytest.raises(SystemExit) as e:
        _load("truth_finetune").main(["--init", str(PAPER_MODEL), "--out", str(tmp_path / "s")])
    assert e.value.code == 2 and "a student checkpoint is needed" in capsys.readouterr().err
    assert not (tmp_path / "s").exists()


def test_bump_scores_bands_a_benchmarks_bumps_by_what_the_layer_said(tmp_path: Path) -> None:
    from sims.worlds import generate_world

    world = generate_world("bathroom", 300)
    wall = [0.0, world.height / 2]  # on the map's wall: the layer scores it above every guess
    floor = list(world.free_point)  # the open floor the generator keeps free
    folder = tmp_path / "tasks" / "learned"
    folder.mkdir(parents=True)
    recs = [{"collision_points": [wall, floor]}, {"collision_points": []}]
    (folder / "bathroom_300.jsonl").write_text("\n".join(json.dumps(r) for r in recs) + "\n")
    assert _load("bump_scores").main(["--out", str(tmp_path)]) == 0
    doc = json.loads((tmp_path / "bump_scores_learned.json").read_text())
    assert doc["bumps"] == 2 and doc["bands"]["lethal"] == 1
    assert doc["bands"]["unpredicted"] + doc["bands"]["graded"] == 1
    with pytest.raises(SystemExit, match="no task files"):
        _load("bump_scores").main(["--out", str(tmp_path), "--config", "bumper"])


def test_table1_adds_the_papers_checkpoint_when_given_one(smoke: Path, tmp_path: Path) -> None:
    from navstack.layers.learned import BUNDLED_MODEL

    work = smoke.parent / "work"  # the smoke run's cache: nothing is trained again
    argv = [
        "--smoke",
        "--work",
        str(work),
        "--results",
        str(tmp_path),
        "--paper-checkpoint",
        str(BUNDLED_MODEL),
    ]
    assert _load("table1").main(argv) == 0
    doc = json.loads((tmp_path / "table1.json").read_text())
    assert doc["rows"][-1]["method"] == "paper's published checkpoint"
    assert 0.0 < doc["rows"][-1]["ap"] <= 1.0


def _outside(part, gap: float = 0.01) -> tuple[float, float]:
    """A point ``gap`` m outside the middle of a polygon part's first edge."""
    pts = np.asarray(part.vertices())
    a, b = pts[0], pts[1]
    mid, edge = (a + b) / 2, b - a
    normal = np.array([edge[1], -edge[0]]) / np.hypot(*edge)
    if np.dot(normal, mid - pts.mean(axis=0)) < 0:
        normal = -normal
    x, y = mid + gap * normal
    return float(x), float(y)


def test_bump_objects_classes_bumps_by_what_the_map_shows() -> None:
    from sims.robot import RobotSpec
    from sims.worlds import generate_world

    mod, robot = _load("bump_objects"), RobotSpec()
    found = set()
    for category, seed in (("bedroom", 201), ("bathroom", 300), ("kitchen", 201)):
        world = generate_world(category, seed)
        everything = [p for it in world.items for p in it.parts] + list(world.walls)
        for item in world.items:
            seen = any(p.laser_visible(robot.laser.height) for p in item.parts)
            for part in item.parts:
                if part.kind != "polygon" or not part.robot_collidable(
                    robot.body_z_min, robot.body_z_max
                ):
                    continue
                x, y = _outside(part)
                others = [
                    q
                    for q in everything
                    if q is not part and q.robot_collidable(robot.body_z_min, robot.body_z_max)
                ]
                if min(q.distance(x, y) for q in others) < 0.05:
                    continue  # touching furniture: the nearest part is ambiguous
                expected = (
                    "glass"
                    if part.transparent
                    else "seen"
                    if part.laser_visible(robot.laser.height)
                    else "hidden part"
                    if seen
                    else "nothing seen"
                )
                cls, oid, name = mod.classify(world, robot, x, y)
                assert (cls, name) == (expected, part.name), (world.name, item.type)
                assert oid.startswith(item.type + "#")
                found.add(cls)
    assert found == set(mod.CLASSES)


def test_bump_objects_counts_first_contacts_and_repeats(tmp_path: Path) -> None:
    from sims.robot import RobotSpec
    from sims.worlds import generate_world

    mod = _load("bump_objects")
    world = generate_world("bathroom", 300)
    wall = [0.0, world.height / 2, 0.0]
    robot = RobotSpec()
    assert mod.classify(world, robot, *wall[:2])[0] == "seen"
    for config in ("bumper", "learned"):
        folder = tmp_path / "out" / "tasks" / config
        folder.mkdir(parents=True)
        base = {"category": "bathroom", "world_seed": 300, "outcome": "goal"}
        hits = [wall, wall, wall] if config == "bumper" else [wall]
        recs = [
            {"request": 1},
            {**base, "collision_points": hits},
            {**base, "collision_points": []},
        ]
        (folder / "bathroom_300.jsonl").write_text("\n".join(json.dumps(r) for r in recs) + "\n")
    argv = ["--out", str(tmp_path / "out"), "--configs", "bumper", "learned"]
    assert mod.main([*argv, "--results", str(tmp_path / "res")]) == 0
    doc = json.loads((tmp_path / "res" / "bump_objects.json").read_text())
    bumper, learned = doc["configs"]["bumper"], doc["configs"]["learned"]
    assert bumper["runs"] == learned["runs"] == 2
    assert bumper["bumps"]["seen"] == 3 and bumper["first_contacts"]["seen"] == 1
    assert learned["bumps"]["seen"] == 1 and sum(learned["bumps"].values()) == 1
    assert "| bumper | 2 | 1.500 |" in (tmp_path / "res" / "bump_objects.md").read_text()
    with pytest.raises(SystemExit, match="no task files"):
        mod.main(["--out", str(tmp_path / "out"), "--configs", "oracle"])

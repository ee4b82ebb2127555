"""The learning commands of ``navstack``: collect -> train -> segment, retrain, evaluate, errors.

Run in-process through ``navstack.cli.main``; the world splits are cut down to one bathroom so
the whole pipeline takes seconds.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from PIL import Image

import sims.collection
import sims.evaluation
from navstack.cli import main
from navstack.experience import CollisionExample, ExperienceStore
from navstack.learning.checkpoint import load_checkpoint
from navstack.learning.dataset import load_dataset
from navstack.learning.segmentation import segment_map
from navstack.mapio import load_map
from sims.evaluation import evaluate_split, format_scores

TRAIN_WORLDS = [("bathroom", 0)]
TEST_WORLDS = [("bathroom", 200)]


def cli(*args: object) -> int:
    """``navstack ARGS...`` in-process; paths and numbers may be passed as they are."""
    return main([str(a) for a in args])


@pytest.fixture(scope="module")
def pipeline(tmp_path_factory) -> dict[str, Path]:
    """`navstack collect` (one bathroom, 200 examples) then `navstack train --patch 20`."""
    root = tmp_path_factory.mktemp("cli")
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(sims.collection, "split_worlds", lambda split: TRAIN_WORLDS)
        rc = cli(
            "collect", "--out", root / "data", "--examples", 200, "--workers", 1, "--no-progress"
        )
    assert rc == 0
    rc = cli(
        "train", root / "data", "--patch", 20, "--epochs", 1, "--out", root / "model", "--quiet"
    )
    assert rc == 0
    return {"root": root, "data": root / "data", "model": root / "model"}


def _map_yaml(pipeline) -> Path:
    return pipeline["data"] / "bathroom_0" / "occupancy.yaml"


def test_collect_writes_a_dataset_of_the_requested_size(pipeline):
    ds = load_dataset(pipeline["data"])
    assert len(ds) == 200 and ds.names == ("bathroom_0",)
    assert 0 < ds.positives < 200


def test_train_writes_a_loadable_checkpoint_of_the_requested_size(pipeline):
    model, cfg = load_checkpoint(pipeline["model"])
    assert (model.input_size, cfg.model_type, cfg.resolution) == (20, "dilated_fcn_lenet", 0.05)
    assert cfg.extra["train_epochs"] == 1 and cfg.extra["train_examples"] == 200
    for name in ("train_log.json", "training_curves.png"):
        assert (pipeline["model"] / name).is_file()


def test_segment_writes_map_image_probabilities_and_heatmap(pipeline, capsys):
    out = pipeline["root"] / "seg" / "bathroom.yaml"
    rc = cli(
        "segment", _map_yaml(pipeline), "--model", pipeline["model"], "--out", out, "--heatmap"
    )
    assert rc == 0
    for suffix in (".yaml", ".png", ".npy", ".heatmap.png"):
        assert (out.parent / f"bathroom{suffix}").is_file(), suffix
    grid = load_map(_map_yaml(pipeline))
    probs = np.load(out.with_suffix(".npy"))
    assert probs.dtype == np.float32 and probs.shape == grid.info.shape
    unknown = grid.trinary() == 0.5
    assert np.array_equal(np.isnan(probs), unknown)
    assert ((probs[~unknown] >= 0) & (probs[~unknown] <= 1)).all()
    written = yaml.safe_load(out.read_text())
    assert written["image"] == "bathroom.png" and written["mode"] == "scale"
    # the image holds the graded probabilities: grey = round((1 - p) * 255), top row first
    rgba = np.asarray(Image.open(out.with_suffix(".png")))[::-1]
    grey = np.round((1.0 - probs[~unknown]) * 255)
    np.testing.assert_allclose(rgba[..., 0][~unknown], grey, atol=1)
    assert (rgba[..., 3][unknown] == 0).all()
    # loaded as a ROS map (scale mode, thresholds 1 and 0) it gives the probabilities back,
    # quantised to the image's 8 bits, with unknown kept
    back = load_map(out)
    assert back.info == grid.info
    assert np.array_equal(np.isnan(back.data), unknown)
    np.testing.assert_allclose(back.data[~unknown], probs[~unknown], atol=0.5 / 255 + 1e-6)
    assert "known cells scored above 0.5" in capsys.readouterr().out
    # the learned layer's score: the map's occupied cells above every prediction, ordered by
    # the network's output among themselves; the network's output elsewhere
    assert probs[grid.occupied].min() >= 0.99 > probs[grid.free].max()
    raw_out = out.with_name("bathroom_raw.yaml")
    assert (
        cli("segment", _map_yaml(pipeline), "--model", pipeline["model"], "--out", raw_out, "--raw")
        == 0
    )
    raw = np.load(raw_out.with_suffix(".npy"))
    model, _ = load_checkpoint(pipeline["model"])
    np.testing.assert_array_equal(raw, segment_map(grid, model).data)
    free = grid.trinary() == 0.0
    np.testing.assert_array_equal(probs[free], raw[free])  # no calibration in this checkpoint


def test_segment_without_a_yaml_suffix_writes_beside_it(pipeline):
    out = pipeline["root"] / "seg2" / "plain"
    rc = cli(
        "segment",
        _map_yaml(pipeline),
        "--model",
        pipeline["model"],
        "--out",
        out,
        "--orientations",
        4,
    )
    assert (
        rc == 0 and (out.parent / "plain.yaml").is_file() and (out.parent / "plain.npy").is_file()
    )


def test_retrain_adds_the_robots_bumps_and_writes_a_checkpoint(pipeline, tmp_path, capsys):
    store = ExperienceStore(tmp_path / "experience.jsonl")
    grid = load_map(_map_yaml(pipeline))
    x0, y0 = grid.info.origin_x + 1.0, grid.info.origin_y + 1.0
    for k in range(3):
        store.add(
            CollisionExample(
                time=float(k), pose=(x0, y0, 0.0), point=(x0 + 0.3, y0 + 0.1 * k), direction=(1, 0)
            )
        )
    store.add(
        CollisionExample(time=9.0, pose=(x0, y0, 0.0), point=(x0, y0), direction=(1, 0), label=0)
    )
    out = tmp_path / "retrained"
    rc = cli(
        "retrain",
        pipeline["data"],
        "--experience",
        store.path,
        "--map",
        _map_yaml(pipeline),
        "--out",
        out,
        "--copies",
        2,
        "--epochs",
        1,
        "--quiet",
        "--no-bf16",
    )
    assert rc == 0
    _, cfg = load_checkpoint(out)
    assert cfg.extra["new_examples"] == 3 and cfg.extra["copies"] == 2
    assert cfg.extra["train_examples"] == 200 + 3 * 2
    assert cfg.extra["retrained_with"] == str(store.path)
    assert "retrained from scratch on 200 + 3 x 2 examples" in capsys.readouterr().out


def test_evaluate_split_scores_the_model_and_occupancy_only(pipeline):
    result = evaluate_split(pipeline["model"], "test", worlds=TEST_WORLDS, progress=False)
    assert result["split"] == "test" and result["cases"] == 1
    assert 0 < result["hidden_collision_cells"] <= result["collision_cells"]
    assert 0 <= result["unseen_object_collision_cells"] <= result["hidden_collision_cells"]
    assert result["collision_cells"] < result["valid_cells"]
    for method in ("occupancy_only", "network", "layer"):
        assert set(result[method]) == {
            "precision",
            "recall",
            "precision_at_threshold",
            "recall_at_threshold",
            "precision_1cell_at_threshold",
            "hidden_recall_at_threshold",
            "hidden_seen_object_recall_at_threshold",
            "ap",
            "ece",
        }
        assert all(0.0 <= v <= 1.0 for v in result[method].values())
    floor = result["forbidden_floor"]
    assert set(floor) == {"laser_map", "learned", "oracle"}
    assert floor["learned"] >= floor["laser_map"]  # the learned layer only adds obstacles
    assert [w["name"] for w in result["per_case"]] == ["bathroom_200"]
    assert result["segmentation_s"] >= 0.0
    table = format_scores(result)
    assert "occupancy only" in table and "1 test maps" in table


def test_evaluate_command_prints_the_table_and_writes_json(pipeline, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(sims.evaluation, "split_worlds", lambda split: TEST_WORLDS)
    out = tmp_path / "eval.json"
    rc = cli(
        "evaluate",
        "--model",
        pipeline["model"],
        "--split",
        "test",
        "--quiet",
        "--out",
        out,
    )
    assert rc == 0
    doc = json.loads(out.read_text())
    assert doc["cases"] == 1 and 0.0 <= doc["layer"]["ap"] <= 1.0
    assert "AP" in capsys.readouterr().out


def test_evaluate_on_a_map_and_its_truth_gives_what_the_split_gives_for_that_world(
    pipeline, tmp_path, monkeypatch
):
    monkeypatch.setattr(sims.evaluation, "split_worlds", lambda split: TEST_WORLDS)
    cat, seed = TEST_WORLDS[0]
    assert cli("world", "--category", cat, "--seed", seed, "--out", tmp_path / "w") == 0
    out = tmp_path / "map.json"
    rc = cli(
        "evaluate",
        "--model",
        pipeline["model"],
        "--map",
        tmp_path / "w" / "occupancy.yaml",
        "--truth",
        tmp_path / "w" / "collision.yaml",
        "--quiet",
        "--out",
        out,
    )
    assert rc == 0
    by_map = json.loads(out.read_text())
    by_split = evaluate_split(pipeline["model"], "test", worlds=TEST_WORLDS, progress=False)
    assert by_map["collision_cells"] == by_split["collision_cells"]
    assert by_map["layer"]["ap"] == pytest.approx(by_split["layer"]["ap"], abs=1e-6)
    assert by_map["occupancy_only"]["ap"] == pytest.approx(by_split["occupancy_only"]["ap"])
    # no --hidden map: no hidden cells to recall, said so rather than a recall of 0
    table = format_scores(by_map)
    assert by_map["hidden_collision_cells"] == 0 and "--hidden gives them" in table
    assert all(line.rstrip().endswith("n/a") for line in table.splitlines()[1:4])


def test_evaluate_needs_both_a_map_and_its_truth(pipeline, tmp_path, capsys):
    rc = cli("evaluate", "--model", pipeline["model"], "--map", tmp_path / "m.yaml", "--quiet")
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "--truth" in err


def test_a_corrupt_checkpoint_exits_2_with_one_line_naming_the_file(pipeline, tmp_path, capsys):
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "config.yml").write_text("input_size: 20\nmodel_type: dilated_fcn_lenet\n")
    (bad / "model.pkl").write_bytes(b"\x00garbage")
    rc = cli("segment", _map_yaml(pipeline), "--model", bad, "--out", tmp_path / "o.yaml")
    err = capsys.readouterr().err
    assert rc == 2
    assert err.count("\n") == 1 and err.startswith("navstack: error: ")
    assert str(bad / "model.pkl") in err
    assert not (tmp_path / "o.yaml").exists()


def test_a_bad_patch_size_exits_2_with_one_line(pipeline, tmp_path, capsys):
    rc = cli("train", pipeline["data"], "--patch", 18, "--out", tmp_path / "m")
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "input_size" in err


@pytest.mark.parametrize("command", ["collect", "train", "segment", "evaluate", "retrain"])
def test_every_learning_command_has_help(command, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main([command, "--help"])
    assert exit_info.value.code == 0
    assert f"usage: navstack {command}" in capsys.readouterr().out

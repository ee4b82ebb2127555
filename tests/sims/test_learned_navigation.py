"""The bundled model end to end: it beats occupancy only on the test split and steers the
Fig. 1 office around the tables the laser cannot see."""

from __future__ import annotations

import pytest

from navstack.config import load_config
from navstack.layers.learned import BUNDLED_MODEL
from navstack.learning.checkpoint import load_checkpoint
from sims.demo import REPO, run_demo
from sims.evaluation import evaluate_split


@pytest.fixture(scope="module")
def bundled():
    return load_checkpoint(BUNDLED_MODEL)


def test_the_bundled_model_ships_with_a_model_card() -> None:
    for name in ("config.yml", "model.pkl", "MODEL_CARD.md"):
        assert (BUNDLED_MODEL / name).is_file(), name


def test_the_bundled_model_beats_occupancy_only_on_the_test_split(bundled) -> None:
    _, cfg = bundled
    config = load_config(REPO / "configs" / "learned.yaml")
    result = evaluate_split(
        BUNDLED_MODEL, "test", config=config, resolution=cfg.resolution, progress=False
    )
    m, o = result["layer"], result["occupancy_only"]
    assert m["ap"] - o["ap"] >= 0.20  # issue 8's target: occupancy + 20 points
    assert m["ece"] <= 0.05  # calibrated: a threshold means what it says
    assert result["network"]["recall"] - o["recall"] >= 0.20  # it finds what the laser missed
    floor = result["forbidden_floor"]
    assert floor["learned"] <= floor["oracle"] + 0.10  # and does not wall the robot in


def test_the_learned_layer_goes_around_the_tables_where_the_baseline_collides(tmp_path) -> None:
    records = run_demo(
        configs=(REPO / "configs" / "baseline.yaml", REPO / "configs" / "learned.yaml"),
        out=tmp_path,
    )
    baseline, learned = records["baseline"], records["learned"]
    assert baseline.collisions > 0 and not baseline.reached_goal
    assert learned.reached_goal and learned.collisions == 0  # issue 9: the learned path safe
    # around the row, not under it: the driven path leaves the start-goal line by a metre
    assert abs(learned.trajectory[:, 1] - learned.start[1]).max() > 1.0
    assert (tmp_path / "fig1_demo.png").stat().st_size > 0


def test_after_one_pass_a_model_that_missed_part_of_the_row_goes_around_safely() -> None:
    """The student before its fine-tune on the truth (``model: null``) predicts the table
    row's outline only in part: it bumps the edge on the first pass, and the bumps it
    remembers take it round on the second."""
    import yaml

    from navstack.config import config_from_dict
    from sims.scenario import load_scenario, run_scenario

    data = yaml.safe_load((REPO / "configs" / "learned.yaml").read_text())
    learned = next(p for p in data["costmap"]["plugins"] if p["type"] == "learned")
    learned.update(model=None, threshold=0.45, doubt_max=0.55, relax_levels=[])
    spec, base = load_scenario(REPO / "scenarios" / "fig1_office.yaml")
    result = run_scenario(
        spec,
        base=base,
        config=config_from_dict(data, str(REPO / "configs" / "learned.yaml")),
        runs=2,
        progress=False,
    )
    first, second = result.records
    assert first.reached_goal and second.reached_goal
    assert second.collisions == 0 and first.collisions > 0  # confirmed by its own bumps


@pytest.mark.parametrize("doubt", [True, False])
def test_a_weak_prediction_across_a_doorway_is_tried_rather_than_detoured_round(
    tmp_path, doubt
) -> None:
    """Office 4002: weak predictions (0.46-0.56) close the doorway of a glass partition; the
    way round runs along glass the model does not predict, and the bumper stack drives
    through the doorway without a bump. Doubting them, the learned stack with the student
    before its fine-tune on the truth (``model: null``, for which the case was found) does
    too. (The fine-tuned default scores that doorway above doubt_max and goes round: 18.3 m
    and one bump, README "Navigation benchmark".)"""
    import yaml

    from navstack.config import config_from_dict
    from sims.scenario import load_scenario, run_scenario

    scenario = tmp_path / "office_4002.yaml"
    scenario.write_text(
        "{name: office_4002, world: {category: office, seed: 4002}, map: {source: exploration},"
        " sampler: {min_distance: 3.0}, runs: 1, seed: 0, time_limit: 90.0}\n"
    )
    data = yaml.safe_load((REPO / "configs" / "learned.yaml").read_text())
    learned = next(p for p in data["costmap"]["plugins"] if p["type"] == "learned")
    assert learned["doubt_max"] > learned["threshold"]  # the shipped config doubts
    learned.update(model=None, threshold=0.45, doubt_max=0.55, relax_levels=[])
    if not doubt:
        learned.pop("doubt_max")
    spec, base = load_scenario(scenario)
    (record,) = run_scenario(
        spec,
        base=base,
        config=config_from_dict(data, str(REPO / "configs" / "learned.yaml")),
        progress=False,
    ).records
    assert record.reached_goal
    if doubt:
        assert record.collisions == 0 and record.path_length_m < 9.0  # through the doorway
    else:
        assert record.collisions > 0 and record.path_length_m > 12.0  # round, into glass

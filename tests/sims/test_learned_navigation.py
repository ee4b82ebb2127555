"""The bundled model end to end: it beats occupancy only on the test split and steers the
Fig. 1 office around the tables the laser cannot see."""

from __future__ import annotations

import pytest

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
    result = evaluate_split(BUNDLED_MODEL, "test", resolution=cfg.resolution, progress=False)
    m, o = result["layer"], result["occupancy_only"]
    assert m["recall"] - o["recall"] >= 0.20
    assert m["ap"] - o["ap"] >= 0.05


def test_the_learned_layer_goes_around_the_tables_where_the_baseline_collides(tmp_path) -> None:
    records = run_demo(
        configs=(REPO / "configs" / "baseline.yaml", REPO / "configs" / "learned.yaml"),
        out=tmp_path,
    )
    baseline, learned = records["baseline"], records["learned"]
    assert baseline.collisions > 0 and not baseline.reached_goal
    assert learned.collisions == 0 and learned.reached_goal
    # around the row, not under it: the driven path leaves the start-goal line by a metre
    assert abs(learned.trajectory[:, 1] - learned.start[1]).max() > 1.0
    assert (tmp_path / "fig1_demo.png").stat().st_size > 0

"""Calibration: monotone maps from the network's output to collision rates, chosen on held-out
maps and stored in the checkpoint; and the learned layer's fused score."""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from learning_helpers import seeded_model

from navstack.errors import CheckpointError, ConfigError
from navstack.grid import GridInfo, OccupancyGrid
from navstack.learning.calibration import (
    Calibration,
    expected_calibration_error,
    fit_isotonic,
    fit_temperature,
    reliability,
)
from navstack.learning.checkpoint import ModelConfig, load_checkpoint, save_checkpoint
from navstack.learning.metrics import average_precision
from navstack.learning.scoring import (
    OCCUPIED_FLOOR,
    fit_calibration,
    fuse,
    layer_scores,
    score_map,
)


def _overconfident(n: int = 20000, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Scores whose true collision rate is score**3: a network that over-predicts."""
    rng = np.random.default_rng(seed)
    s = rng.random(n)
    y = (rng.random(n) < s**3).astype(np.int64)
    return s, y


def test_isotonic_calibration_removes_the_miscalibration_and_keeps_the_ranking():
    s, y = _overconfident()
    cal = fit_isotonic(s, y)
    s2, y2 = _overconfident(seed=1)
    assert expected_calibration_error(s2, y2) > 0.15
    assert expected_calibration_error(cal.apply(s2), y2) < 0.03
    assert average_precision(y2, cal.apply(s2)) == pytest.approx(
        average_precision(y2, s2), abs=0.01
    )
    assert np.all(np.diff(cal.apply(np.linspace(0, 1, 101))) >= 0)


def test_an_isotonic_fit_is_stored_in_at_most_256_knots():
    s, y = _overconfident(50000)
    cal = fit_isotonic(s, y)
    assert 2 <= len(cal.x) <= 256 and cal.x[0] == s.min() and cal.x[-1] == s.max()


def test_temperature_calibration_fits_a_tempered_sigmoid():
    rng = np.random.default_rng(0)
    z = rng.normal(0, 3, 40000)
    y = (rng.random(z.size) < 1 / (1 + np.exp(-z / 2.0))).astype(np.int64)
    raw = 1 / (1 + np.exp(-z))  # logits twice as sharp as the truth
    cal = fit_temperature(raw, y)
    assert cal.temperature == pytest.approx(2.0, rel=0.1)
    assert expected_calibration_error(cal.apply(raw), y) < 0.02


def test_calibration_keeps_unknown_cells_unknown():
    cal = Calibration("temperature", temperature=2.0)
    out = cal.apply(np.array([np.nan, 0.5, 0.9]))
    assert np.isnan(out[0]) and out[1] == pytest.approx(0.5) and 0.5 < out[2] < 0.9


def test_reliability_bins_count_every_score_once():
    s = np.array([0.0, 0.05, 0.5, 0.99, 1.0])
    mean, rate, count = reliability(s, np.array([0, 0, 1, 1, 1]), bins=10)
    assert count.sum() == 5 and count[0] == 2 and count[9] == 2
    assert rate[9] == 1.0 and mean[0] == pytest.approx(0.025)


@pytest.mark.parametrize(
    "doc",
    [
        {"method": "isotonic", "x": [0.2, 0.1], "y": [0.0, 1.0]},
        {"method": "isotonic", "x": [0.1, 0.2], "y": [0.5, 0.4]},
        {"method": "temperature", "temperature": 0},
        {"method": "platt"},
        {"method": "isotonic", "x": [0.1], "y": [0.2], "bins": 3},
    ],
)
def test_a_malformed_calibration_is_refused(doc):
    with pytest.raises(ConfigError, match="calibration"):
        Calibration.from_dict(doc)


def test_a_checkpoint_keeps_its_calibration(tmp_path):
    cal = fit_isotonic(*_overconfident(2000))
    model = seeded_model("dilated_fcn_lenet", 20)
    save_checkpoint(tmp_path / "m", model, ModelConfig.of_model(model, calibration=cal))
    _, cfg = load_checkpoint(tmp_path / "m")
    s = np.linspace(0, 1, 50)
    np.testing.assert_array_equal(cfg.calibration.apply(s), cal.apply(s))
    assert "calibration" not in cfg.extra


def test_a_broken_calibration_in_config_yml_names_the_file(tmp_path):
    model = seeded_model("dilated_fcn_lenet", 20)
    save_checkpoint(tmp_path / "m", model)
    path = tmp_path / "m" / "config.yml"
    doc = yaml.safe_load(path.read_text())
    doc["calibration"] = {"method": "isotonic", "x": [1, 0], "y": [0, 1]}
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(CheckpointError, match=r"config.yml: 'calibration'"):
        load_checkpoint(tmp_path / "m")


def test_occupied_cells_outrank_every_prediction_in_the_network_s_order():
    probs = np.array([[0.2, 0.999], [np.nan, 0.1], [0.7, 0.0]], dtype=np.float32)
    trinary = np.array([[1.0, 0.0], [0.5, 0.0], [1.0, 0.0]], dtype=np.float32)
    out = fuse(probs, trinary)
    assert out[0, 1] < OCCUPIED_FLOOR <= out[0, 0] < out[2, 0] <= 1.0  # ordered by the network
    assert out[1, 1] == pytest.approx(0.1) and np.isnan(out[1, 0])  # unknown stays unknown
    cal = Calibration("isotonic", (0.0, 1.0), (0.0, 0.5))
    lay = layer_scores(probs, trinary, cal)
    assert lay[0, 1] == pytest.approx(0.4995) and lay[1, 1] == pytest.approx(0.05)
    # occupied cells keep the network's own order, not the calibrated one
    want = OCCUPIED_FLOOR + (1 - OCCUPIED_FLOOR) * probs[[0, 2], 0]
    np.testing.assert_allclose(lay[[0, 2], 0], want, rtol=1e-6)


def test_score_map_is_the_fused_segmentation_and_raw_is_the_network_alone():
    from navstack.learning.segmentation import segment_map

    rng = np.random.default_rng(0)
    data = np.where(rng.random((30, 30)) < 0.1, 1.0, 0.0).astype(np.float32)
    data[:2] = np.nan
    grid = OccupancyGrid(GridInfo(0.05, 30, 30), data)
    model = seeded_model("dilated_fcn_lenet", 20)
    raw = segment_map(grid, model, 0.05).data
    np.testing.assert_array_equal(score_map(grid, model, raw=True), raw)
    np.testing.assert_array_equal(score_map(grid, model), fuse(raw, grid.trinary()))


def test_the_calibration_chosen_is_the_one_that_generalises_across_maps():
    s, y = _overconfident(20000)
    tri = np.zeros_like(s)
    groups = np.arange(s.size) % 4
    cal, errors = fit_calibration(y, s, tri, groups)
    assert set(errors) == {"isotonic", "temperature"}
    assert cal.method == min(errors, key=errors.get)
    assert expected_calibration_error(cal.apply(s), y) < 0.03


def test_thinned_knots_give_the_same_function_with_fewer_knots():
    from navstack.learning.calibration import thin_knots

    x = np.linspace(0.0, 1.0, 12)
    y = np.array([0.0, 0.0, 0.0, 0.1, 0.1, 0.1, 0.1, 0.4, 0.5, 0.5, 0.5, 1.0])
    tx, ty = thin_knots(x, y)
    assert len(tx) == 8 and tx[0] == 0.0 and tx[-1] == 1.0
    q = np.random.default_rng(0).random(10_000) * 1.2 - 0.1
    np.testing.assert_array_equal(np.interp(q, tx, ty), np.interp(q, x, y))
    assert thin_knots(x[:2], y[:2])[0].tolist() == x[:2].tolist()


def test_the_bundled_students_calibration_has_no_knot_inside_a_flat_run():
    from navstack.learning import BUNDLED_MODEL
    from navstack.learning.checkpoint import read_checkpoint

    cal = read_checkpoint(BUNDLED_MODEL)[0].calibration
    y = np.asarray(cal.y)
    assert not ((y[1:-1] == y[:-2]) & (y[1:-1] == y[2:])).any()

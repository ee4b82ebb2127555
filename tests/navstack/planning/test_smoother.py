"""Ruckig velocity smoother and back-up trajectory: limits respected, targets reached."""

from __future__ import annotations

import numpy as np
import pytest

from navstack.errors import ConfigError
from navstack.planning.smoother import SmootherParams, VelocitySmoother, backup_trajectory

EPS = 1e-6


def run(smoother: VelocitySmoother, target: tuple[float, float], steps: int) -> np.ndarray:
    """(steps + 1, 4) rows of (v, omega, a_v, a_omega), starting with the current state."""
    rows = [(*smoother.velocity, *smoother.acceleration)]
    for _ in range(steps):
        smoother.smooth(target)
        rows.append((*smoother.velocity, *smoother.acceleration))
    return np.array(rows)


def test_step_to_a_target_respects_acceleration_and_jerk_limits_and_reaches_it() -> None:
    p = SmootherParams(max_velocity=(0.5, 1.5), max_accel=(1.0, 3.0), max_jerk=(5.0, 15.0))
    sm = VelocitySmoother(params=p)
    dt = 1.0 / p.rate_hz
    states = run(sm, (0.5, -1.2), 30)
    np.testing.assert_allclose(states[-1, :2], (0.5, -1.2), atol=EPS)
    accel = np.abs(states[:, 2:])
    assert np.all(accel <= np.array(p.max_accel) + EPS)
    assert np.all(np.abs(np.diff(states[:, :2], axis=0)) / dt <= np.array(p.max_accel) + EPS)
    assert np.all(np.abs(np.diff(states[:, 2:], axis=0)) / dt <= np.array(p.max_jerk) + EPS)


def test_reversing_target_mid_ramp_keeps_acceleration_continuous() -> None:
    p = SmootherParams()
    sm = VelocitySmoother(params=p)
    dt = 1.0 / p.rate_hz
    first = run(sm, (0.5, 1.0), 3)
    second = run(sm, (0.0, -1.0), 30)
    states = np.concatenate([first, second[1:]])
    assert np.all(np.abs(np.diff(states[:, 2:], axis=0)) / dt <= np.array(p.max_jerk) + EPS)
    np.testing.assert_allclose(states[-1, :2], (0.0, -1.0), atol=EPS)


def test_targets_beyond_the_velocity_limits_are_clipped() -> None:
    sm = VelocitySmoother(params=SmootherParams(max_velocity=(0.5, 1.5), min_velocity=(-0.1, -1.5)))
    states = run(sm, (2.0, 5.0), 40)
    np.testing.assert_allclose(states[-1, :2], (0.5, 1.5), atol=EPS)
    states = run(sm, (-2.0, 0.0), 40)
    np.testing.assert_allclose(states[-1, :2], (-0.1, 0.0), atol=EPS)


def test_reset_restarts_from_the_given_velocity_at_rest_acceleration() -> None:
    sm = VelocitySmoother()
    run(sm, (0.5, 1.0), 5)
    sm.reset((0.2, -0.3))
    assert sm.velocity == (0.2, -0.3) and sm.acceleration == (0.0, 0.0)


@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("max_jerk", (-1.0, 15.0)),
        ("max_accel", (0.0, 3.0)),
        ("max_velocity", (0.5,)),
        ("rate_hz", 0.0),
        ("min_velocity", (0.1, -1.0)),
    ],
)
def test_invalid_limits_raise_config_error_naming_the_key(key: str, value: object) -> None:
    with pytest.raises(ConfigError, match=key):
        SmootherParams(**{key: value})


def test_backup_trajectory_moves_back_the_distance_within_limits_and_ends_at_rest() -> None:
    prof = backup_trajectory(0.3, max_velocity=0.15, max_accel=1.0, max_jerk=5.0, dt=0.05)
    assert prof.positions[0] == 0.0
    assert prof.positions[-1] == pytest.approx(-0.3, abs=1e-9)
    assert prof.velocities[-1] == pytest.approx(0.0, abs=1e-9)
    assert np.all(prof.velocities <= EPS)
    assert np.all(np.abs(prof.velocities) <= 0.15 + EPS)
    assert np.all(np.abs(prof.accelerations) <= 1.0 + EPS)
    assert np.all(np.abs(np.diff(prof.accelerations)) / 0.05 <= 5.0 + EPS)
    assert prof.duration == pytest.approx(0.3 / 0.15 + 0.15 / 1.0 + 1.0 / 5.0, rel=0.05)
    assert prof.velocity_at(prof.duration / 2) == pytest.approx(-0.15)
    assert prof.velocity_at(prof.duration + 1.0) == 0.0


def test_backup_trajectory_with_a_non_positive_distance_raises_config_error() -> None:
    with pytest.raises(ConfigError, match="distance"):
        backup_trajectory(0.0)

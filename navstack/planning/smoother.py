"""Jerk-limited velocity smoothing with ruckig (Nav2 velocity_smoother, done with Ruckig).

:class:`VelocitySmoother` takes the local planner's target ``(v, omega)`` once per control
period and returns the command ruckig's velocity interface reaches in that period under the
acceleration and jerk limits, keeping acceleration continuous across periods.
:func:`backup_trajectory` plans the behaviour tree's straight back-up as one time-optimal 1-DoF
position trajectory (rest to rest, no intermediate waypoints) and samples its velocity.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from ruckig import (
    ControlInterface,
    InputParameter,
    OutputParameter,
    Result,
    Ruckig,
    RuckigError,
    Trajectory,
)

from navstack.errors import ConfigError, FieldError

Pair = tuple[float, float]


def _check_pair(key: str, value: object, *, allow_zero: bool = False) -> tuple[float, float]:
    """A (linear, angular) pair of finite positive (or >= 0) numbers, else ConfigError."""
    try:
        a, b = (float(x) for x in value)  # type: ignore[union-attr]
    except (TypeError, ValueError) as e:
        raise FieldError(key, f"must be a (linear, angular) pair, got {value!r}") from e
    for x in (a, b):
        if not math.isfinite(x) or x < 0 or (x == 0 and not allow_zero):
            expected = ">= 0" if allow_zero else "> 0"
            raise FieldError(key, f"values must be finite and {expected}, got {value!r}")
    return a, b


@dataclass(frozen=True)
class SmootherParams:
    """Velocity smoother limits as (linear, angular) pairs, SI units."""

    max_velocity: Pair = (0.5, 1.5)
    #: Lowest velocities (<= 0); None = the negated max_velocity.
    min_velocity: Pair | None = None
    max_accel: Pair = (1.0, 3.0)
    max_jerk: Pair = (5.0, 15.0)
    #: Control rate (Hz): one ``smooth`` call advances 1 / rate_hz seconds.
    rate_hz: float = 10.0

    def __post_init__(self) -> None:
        vmax = _check_pair("max_velocity", self.max_velocity)
        _check_pair("max_accel", self.max_accel)
        _check_pair("max_jerk", self.max_jerk)
        if self.min_velocity is not None:
            vmin = _check_pair(
                "min_velocity", tuple(-float(x) for x in self.min_velocity), allow_zero=True
            )
            if any(-lo > hi for lo, hi in zip(vmin, vmax, strict=False)):
                raise FieldError(
                    "min_velocity", f"must be <= max_velocity, got {self.min_velocity!r}"
                )
        if not (math.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise FieldError("rate_hz", f"must be > 0, got {self.rate_hz!r}")

    @property
    def lower_velocity(self) -> Pair:
        """Lowest (linear, angular) velocities."""
        if self.min_velocity is None:
            return (-float(self.max_velocity[0]), -float(self.max_velocity[1]))
        return (float(self.min_velocity[0]), float(self.min_velocity[1]))


class VelocitySmoother:
    """Steps ruckig's velocity interface once per control period towards a target (v, omega)."""

    def __init__(self, *, params: SmootherParams | None = None) -> None:
        self.params = params if params is not None else SmootherParams()
        p = self.params
        self.dt = 1.0 / p.rate_hz
        self._otg = Ruckig(2, self.dt)
        self._inp = InputParameter(2)
        self._out = OutputParameter(2)
        self._inp.control_interface = ControlInterface.Velocity
        self._inp.max_velocity = [float(x) for x in p.max_velocity]
        self._inp.max_acceleration = [float(x) for x in p.max_accel]
        self._inp.max_jerk = [float(x) for x in p.max_jerk]
        self.reset()
        try:
            self._inp.validate(False, True)
        except RuckigError as e:
            raise ConfigError(f"smoother: ruckig rejected the limits: {e}") from e

    def reset(self, current: Pair = (0.0, 0.0)) -> None:
        """Restart from velocity ``current`` (v, omega) at zero acceleration."""
        self._inp.current_position = [0.0, 0.0]
        self._inp.current_velocity = [float(current[0]), float(current[1])]
        self._inp.current_acceleration = [0.0, 0.0]
        self._inp.target_velocity = [float(current[0]), float(current[1])]
        self._inp.target_acceleration = [0.0, 0.0]

    @property
    def velocity(self) -> Pair:
        """Current smoothed (v, omega)."""
        v = self._inp.current_velocity
        return (float(v[0]), float(v[1]))

    @property
    def acceleration(self) -> Pair:
        """Current (linear, angular) acceleration of the smoothed command."""
        a = self._inp.current_acceleration
        return (float(a[0]), float(a[1]))

    def smooth(self, target: Pair) -> Pair:
        """Advance one control period towards ``target`` (v, omega), clipped to the velocity
        limits; returns the smoothed (v, omega) to send."""
        lo = self.params.lower_velocity
        hi = self.params.max_velocity
        self._inp.target_velocity = [
            float(np.clip(target[0], lo[0], hi[0])),
            float(np.clip(target[1], lo[1], hi[1])),
        ]
        self._inp.target_acceleration = [0.0, 0.0]
        result = self._otg.update(self._inp, self._out)
        if result not in (Result.Working, Result.Finished):
            raise RuntimeError(f"ruckig velocity update failed: {result}")
        self._out.pass_to_input(self._inp)
        return self.velocity


@dataclass(frozen=True)
class BackupProfile:
    """A sampled straight back-up: (N,) ``times``, ``positions`` (m, negative = backwards),
    ``velocities`` and ``accelerations``, from rest to rest over ``duration`` seconds."""

    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    duration: float

    def velocity_at(self, t: float) -> float:
        """Linear velocity (m/s) at time ``t``; zero before the start and after the end."""
        if t <= 0.0 or t >= self.duration:
            return 0.0
        return float(np.interp(t, self.times, self.velocities))


def backup_trajectory(
    distance: float = 0.3,
    *,
    max_velocity: float = 0.15,
    max_accel: float = 1.0,
    max_jerk: float = 5.0,
    dt: float = 0.1,
) -> BackupProfile:
    """Time-optimal jerk-limited rest-to-rest back-up by ``distance`` metres, sampled every
    ``dt`` seconds (ruckig position interface, one DoF, no intermediate waypoints)."""
    for key, value in (
        ("distance", distance),
        ("max_velocity", max_velocity),
        ("max_accel", max_accel),
        ("max_jerk", max_jerk),
        ("dt", dt),
    ):
        if not (math.isfinite(value) and value > 0):
            raise ConfigError(f"backup.{key} must be > 0, got {value!r}")
    otg = Ruckig(1)
    inp = InputParameter(1)
    inp.current_position = [0.0]
    inp.current_velocity = [0.0]
    inp.current_acceleration = [0.0]
    inp.target_position = [-float(distance)]
    inp.target_velocity = [0.0]
    inp.target_acceleration = [0.0]
    inp.max_velocity = [float(max_velocity)]
    inp.max_acceleration = [float(max_accel)]
    inp.max_jerk = [float(max_jerk)]
    traj = Trajectory(1)
    try:
        result = otg.calculate(inp, traj)
    except RuckigError as e:
        raise ConfigError(f"backup: ruckig rejected the limits: {e}") from e
    if result not in (Result.Working, Result.Finished):
        raise RuntimeError(f"ruckig back-up calculation failed: {result}")
    duration = float(traj.duration)
    n = max(math.ceil(duration / dt), 1)
    times = np.minimum(np.arange(n + 1) * dt, duration)
    samples = np.array([[s[0] for s in traj.at_time(float(t))] for t in times])
    return BackupProfile(
        times=times,
        positions=samples[:, 0],
        velocities=samples[:, 1],
        accelerations=samples[:, 2],
        duration=duration,
    )

"""The behaviours the tree runs besides driving: back up after a bump, spin, check progress.

Small state machines (Nav2's behavior server and progress checker), each asked once per
control cycle by the navigator on the behaviour tree's behalf; none of them knows the tree.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from navstack.behavior import BehaviorParams
from navstack.geometry import Pose, wrap_angle
from navstack.observations import Bump
from navstack.planning.smoother import BackupProfile, SmootherParams, backup_trajectory


class BackUp:
    """Moves straight away from what was hit along a ruckig jerk-limited profile.

    Backwards after a bump in front, forwards after one behind; ``backup_distance`` at up to
    ``backup_speed``, with the smoother's linear acceleration and jerk limits. The navigator
    ends it early (:meth:`cancel`) when the costmap shows an obstacle in the way, as Nav2's
    BackUp checks the costmap ahead of its motion.
    """

    def __init__(self, *, params: BehaviorParams, smoother: SmootherParams) -> None:
        self.params = params
        self.smoother = smoother
        self._profile: BackupProfile | None = None
        self._start = 0.0
        self._sign = -1.0

    @property
    def active(self) -> bool:
        """Whether a back-up is under way."""
        return self._profile is not None

    def start(self, now: float, pose: Pose, bumps: Sequence[Bump]) -> None:
        """Begin backing up at time ``now`` from ``pose`` after ``bumps``."""
        heading = np.array([math.cos(pose[2]), math.sin(pose[2])])
        ahead = [float(np.dot(heading, b.direction)) for b in bumps] or [1.0]
        self._sign = -1.0 if np.mean(ahead) >= 0 else 1.0
        self._profile = backup_trajectory(
            self.params.backup_distance,
            max_velocity=self.params.backup_speed,
            max_accel=float(self.smoother.max_accel[0]),
            max_jerk=float(self.smoother.max_jerk[0]),
            dt=1.0 / self.smoother.rate_hz,
        )
        self._start = now

    def cancel(self) -> None:
        """End the back-up now (the way out is blocked)."""
        self._profile = None

    def step(self, now: float, *, interrupted: bool = False) -> float | None:
        """The linear speed to command at ``now``, or None once done (or ``interrupted`` by a
        new bump, which ends the back-up at once)."""
        if self._profile is None:
            return None
        t = now - self._start
        if t >= self._profile.duration or interrupted:
            self._profile = None
            return None
        # velocity_at gives the (negative) back-up speed; the sign flips it forwards if needed.
        return -self._sign * self._profile.velocity_at(t + 1.0 / self.smoother.rate_hz)


class Spin:
    """Turns in place by ``spin_angle`` at ``spin_speed`` (Nav2's Spin behaviour)."""

    def __init__(self, params: BehaviorParams) -> None:
        self.params = params
        self._left = 0.0
        self._last_yaw = 0.0

    def start(self, yaw: float) -> None:
        """Begin a spin from heading ``yaw``."""
        self._left = self.params.spin_angle
        self._last_yaw = yaw

    def step(self, yaw: float) -> bool:
        """Count the turn since the last call; True once the whole angle is done."""
        self._left -= abs(wrap_angle(yaw - self._last_yaw))
        self._last_yaw = yaw
        return self._left <= 0.0


class ProgressChecker:
    """Nav2's SimpleProgressChecker: the controller has failed when the robot has not moved
    ``progress_radius`` metres within ``progress_timeout`` seconds."""

    def __init__(self, params: BehaviorParams) -> None:
        self.params = params
        self._xy: tuple[float, float] = (0.0, 0.0)
        self._time: float | None = None

    def reset(self) -> None:
        """Start measuring afresh from the next check."""
        self._time = None

    def check(self, now: float, xy: tuple[float, float]) -> bool:
        """False when the robot at ``xy`` has made no progress in time (and start afresh)."""
        p = self.params
        if self._time is None or math.dist(xy, self._xy) >= p.progress_radius:
            self._xy, self._time = xy, now
        elif now - self._time > p.progress_timeout:
            self._time = None
            return False
        return True


__all__ = ["BackUp", "ProgressChecker", "Spin"]

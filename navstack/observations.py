"""What the robot tells the stack each control cycle, and what the stack answers.

These are the only types that cross between a robot (or the simulator) and the navigator, and
between the navigator and its costmap layers (:class:`navstack.costmap.Layer`'s hooks).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from navstack.geometry import Pose


@dataclass(frozen=True)
class Bump:
    """A bumper event: time, impact point on the shell, unit direction into the obstacle."""

    time: float
    point: tuple[float, float]
    direction: tuple[float, float]


@dataclass(frozen=True)
class LaserObservation:
    """A laser scan: (N,) beam angles from the heading, (N,) ranges, ``inf`` = no return."""

    angles: np.ndarray
    ranges: np.ndarray


@dataclass(frozen=True)
class Observation:
    """What the robot knows at one control cycle."""

    time: float
    pose: Pose
    velocity: tuple[float, float]
    scan: LaserObservation | None = None
    bumps: tuple[Bump, ...] = ()


@dataclass(frozen=True)
class Command:
    """A velocity command: linear ``v`` (m/s) and angular ``omega`` (rad/s)."""

    v: float
    omega: float


__all__ = ["Bump", "Command", "LaserObservation", "Observation"]

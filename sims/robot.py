"""The simulated robot: a round differential-drive base like the paper's Canny."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class LaserSpec:
    """A horizontal 2D laser rangefinder; angles in radians, ranges in metres."""

    height: float = 0.30
    fov: float = 4.71238898038469  # 270 degrees
    angle_step: float = 0.008726646259971648  # 0.5 degrees
    range_max: float = 10.0
    range_min: float = 0.05
    noise_std: float = 0.01

    @property
    def num_beams(self) -> int:
        return round(self.fov / self.angle_step) + 1


@dataclass(frozen=True)
class RobotSpec:
    """Body, sensor and drive limits of the simulated robot (DESIGN.md section 4)."""

    radius: float = 0.275
    body_z_min: float = 0.0
    body_z_max: float = 1.1
    mass: float = 40.0
    max_v: float = 0.5
    max_omega: float = 1.5
    max_acc: float = 1.0
    max_alpha: float = 3.0
    laser: LaserSpec = LaserSpec()

"""The simulated robot: a round differential-drive base like the paper's Canny."""

from __future__ import annotations

import math
from dataclasses import dataclass

from navstack.errors import FieldError
from navstack.limits import MAX_LASER_BEAMS, MAX_RANGE, check_finite_fields

#: Largest robot radius (m) the simulator takes.
MAX_ROBOT_RADIUS = 5.0


@dataclass(frozen=True)
class LaserSpec:
    """A horizontal 2D laser rangefinder; angles in radians, ranges in metres."""

    height: float = 0.30
    fov: float = 4.71238898038469  # 270 degrees
    angle_step: float = 0.008726646259971648  # 0.5 degrees
    range_max: float = 10.0
    range_min: float = 0.05
    noise_std: float = 0.01

    def __post_init__(self) -> None:
        check_finite_fields(self)
        if not 0 < self.fov <= 2 * math.pi + 1e-9:
            raise FieldError("fov", f"must be in (0, 2 pi] radians, got {self.fov}")
        if not self.angle_step > 0:
            raise FieldError("angle_step", f"must be > 0, got {self.angle_step}")
        if self.fov / self.angle_step > MAX_LASER_BEAMS:
            raise FieldError(
                "angle_step",
                f"gives {self.fov / self.angle_step:.0f} beams (fov / angle_step); the limit "
                f"is {MAX_LASER_BEAMS}",
            )
        if not 0 <= self.range_min < self.range_max <= MAX_RANGE:
            raise FieldError(
                "range_max",
                f"and range_min must satisfy 0 <= range_min < range_max <= {MAX_RANGE:g}, "
                f"got {self.range_min} and {self.range_max}",
            )
        if not self.noise_std >= 0:
            raise FieldError("noise_std", f"must be >= 0, got {self.noise_std}")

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

    def __post_init__(self) -> None:
        check_finite_fields(self)
        if not 0 < self.radius <= MAX_ROBOT_RADIUS:
            raise FieldError("radius", f"must be in (0, {MAX_ROBOT_RADIUS:g}] m, got {self.radius}")
        if not self.body_z_min < self.body_z_max:
            raise FieldError(
                "body_z_max", f"must be above body_z_min ({self.body_z_min}), got {self.body_z_max}"
            )
        for key in ("mass", "max_v", "max_omega", "max_acc", "max_alpha"):
            if not getattr(self, key) > 0:
                raise FieldError(key, f"must be > 0, got {getattr(self, key)}")

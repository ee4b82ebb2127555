"""Inflation layer: cost decaying away from lethal cells (Nav2 ``InflationLayer``)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import distance_transform_edt

from navstack.costmap import (
    FREE_SPACE,
    INSCRIBED_INFLATED_OBSTACLE,
    LETHAL_OBSTACLE,
    NO_INFORMATION,
    Bounds,
    Costmap,
    Layer,
)
from navstack.errors import ConfigError, FieldError
from navstack.geometry import Pose
from navstack.limits import check_finite_fields

# Distances within this of the inflation radius count as inside it (0.55 / 0.05 is 11.000...2).
_RADIUS_EPS = 1e-9


@dataclass(frozen=True)
class InflationParams:
    """Parameters of the inflation layer (Nav2 names and defaults).

    inflation_radius: metres around lethal cells that get a cost.
    cost_scaling_factor: exponential decay rate k beyond the inscribed radius, 1/m.
    inflate_unknown: unknown cells take any positive inflated cost (else only >= inscribed).
    inflate_around_unknown: unknown cells are inflated from like lethal ones.
    """

    inflation_radius: float = 0.55
    cost_scaling_factor: float = 10.0
    inflate_unknown: bool = False
    inflate_around_unknown: bool = False

    def __post_init__(self) -> None:
        check_finite_fields(self)
        if not self.inflation_radius > 0:
            raise FieldError("inflation_radius", f"must be > 0, got {self.inflation_radius}")
        if not self.cost_scaling_factor > 0:
            raise FieldError("cost_scaling_factor", f"must be > 0, got {self.cost_scaling_factor}")


def inflation_cost(
    distance: np.ndarray,
    *,
    inscribed_radius: float,
    inflation_radius: float = 0.55,
    cost_scaling_factor: float = 10.0,
) -> np.ndarray:
    """Distances (metres, any shape) to the nearest lethal cell -> uint8 costs (costmap_2d).

    0 -> LETHAL; <= inscribed radius -> INSCRIBED; else ``int(252 * exp(-k (d - r_in)))``
    up to the inflation radius, FREE_SPACE beyond it.
    """
    d = np.asarray(distance, dtype=np.float64)
    inside = d <= inflation_radius + _RADIUS_EPS
    with np.errstate(over="ignore"):
        decay = (INSCRIBED_INFLATED_OBSTACLE - 1) * np.exp(
            -cost_scaling_factor * (d - inscribed_radius)
        )
    cost = np.where(inside, np.floor(np.minimum(decay, INSCRIBED_INFLATED_OBSTACLE - 1)), 0)
    cost = np.where(inside & (d <= inscribed_radius), INSCRIBED_INFLATED_OBSTACLE, cost)
    cost = np.where(d == 0, LETHAL_OBSTACLE, cost)
    return cost.astype(np.uint8)


class InflationLayer(Layer):
    """Spreads cost around lethal cells so the planner keeps the robot's body clear.

    Reads the combined master, so it runs last. Distances come from an exact Euclidean distance
    transform over the updated window grown by the inflation radius; the result is max-combined
    into the master, except that NO_INFORMATION cells only take costs of at least INSCRIBED
    (any positive cost with ``inflate_unknown``), as in Nav2.
    """

    type_name = "inflation"
    Params = InflationParams
    runs_last = True

    @property
    def inscribed_radius(self) -> float:
        """The robot's inscribed radius (metres), from the layered costmap."""
        if self.layered is None:
            raise ConfigError(f"{self.name}: the inflation layer needs a LayeredCostmap")
        return self.layered.inscribed_radius

    def cost(self, distance: np.ndarray) -> np.ndarray:
        """Distances (metres) -> uint8 costs with this layer's parameters."""
        return inflation_cost(
            distance,
            inscribed_radius=self.inscribed_radius,
            inflation_radius=self.params.inflation_radius,
            cost_scaling_factor=self.params.cost_scaling_factor,
        )

    def update_bounds(self, robot_pose: Pose, bounds: Bounds) -> Bounds:
        """Grow the changed area by the inflation radius: a changed cell moves costs that far."""
        return super().update_bounds(robot_pose, bounds).grow(self.params.inflation_radius)

    def update_costs(self, master: Costmap, bounds: Bounds) -> None:
        win = master.window(bounds)
        if win.is_empty:
            return
        res = master.info.resolution
        reach = math.ceil(self.params.inflation_radius / res - _RADIUS_EPS) + 1
        outer = win.grow(reach, master.costs.shape)
        around = master.costs[outer.slices]
        seeds = around == LETHAL_OBSTACLE
        if self.params.inflate_around_unknown:
            seeds |= around == NO_INFORMATION
        if not seeds.any():
            return
        cells = distance_transform_edt(~seeds)  # cell units, like costmap_2d's hypot(dx, dy)
        new = self.cost(cells[win.relative_to(outer)] * res)
        old = master.costs[win.slices]
        unknown = old == NO_INFORMATION
        if self.params.inflate_unknown:
            takes_unknown = new > FREE_SPACE
        else:
            takes_unknown = new >= INSCRIBED_INFLATED_OBSTACLE
        old[...] = np.where(unknown, np.where(takes_unknown, new, old), np.maximum(old, new))

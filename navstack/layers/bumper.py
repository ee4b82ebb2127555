"""Bumper layer: persistent LETHAL marks where the robot hit something the laser missed."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from navstack.costmap import LETHAL_OBSTACLE, NO_INFORMATION, Bounds, CostLayer
from navstack.errors import FieldError
from navstack.geometry import Pose, disc_cells
from navstack.grid import GridInfo
from navstack.observations import Bump


@dataclass(frozen=True)
class BumperParams:
    """Parameters of the bumper layer.

    radius: metres around each impact point marked LETHAL (its cell is always marked).
    """

    radius: float = 0.05

    def __post_init__(self) -> None:
        if not (self.radius >= 0 and math.isfinite(self.radius)):
            raise FieldError("radius", f"must be a finite number >= 0, got {self.radius}")


class BumperLayer(CostLayer):
    """Marks each bump's impact point (x, y) as a LETHAL disc of ``radius``.

    The marks are memory, not observations: recoveries never clear them (the layer is not
    :attr:`clearable`), only :meth:`forget` does, and :meth:`state`/:meth:`restore` carry them
    across runs and restarts.
    """

    type_name = "bumper"
    Params = BumperParams

    def __init__(
        self,
        params: BumperParams | None = None,
        *,
        name: str | None = None,
        combination: str | None = None,
        enabled: bool = True,
    ) -> None:
        super().__init__(params, name=name, combination=combination, enabled=enabled)
        self._points: list[tuple[float, float]] = []

    @property
    def points(self) -> np.ndarray:
        """(N, 2) world (x, y) impact points recorded so far."""
        return np.array(self._points, dtype=np.float64).reshape(-1, 2)

    @property
    def radius(self) -> float:
        """Radius of the marks in metres."""
        return float(self.params.radius)

    def match_size(self, info: GridInfo) -> None:
        super().match_size(info)
        for xy in self._points:
            self._stamp(xy)

    def on_bump(self, bump: Bump, pose: Pose) -> None:
        self.add_point(float(bump.point[0]), float(bump.point[1]))

    def _stamp(self, xy: tuple[float, float]) -> Bounds:
        if self._costs is not None and self.info is not None:
            rc = disc_cells(self.info, xy, self.radius)
            self._costs[rc[:, 0], rc[:, 1]] = LETHAL_OBSTACLE
        return Bounds.around(np.array([xy]), self.radius + self._cell())

    def _cell(self) -> float:
        return self.info.resolution if self.info is not None else 0.0

    def add_point(self, x: float, y: float) -> Bounds:
        """Record an impact at world (x, y); return the world bounds that changed."""
        xy = (float(x), float(y))
        if not (math.isfinite(xy[0]) and math.isfinite(xy[1])):
            raise ValueError(f"impact point must be finite, got {xy}")
        self._points.append(xy)
        bounds = self._stamp(xy)
        self.touch(bounds)
        return bounds

    def forget(self) -> Bounds:
        """Remove every mark; return the world bounds that changed."""
        bounds = Bounds.around(self.points, self.radius + self._cell())
        self._points.clear()
        if self._costs is not None:
            self._costs[...] = NO_INFORMATION
        self.touch(bounds)
        return bounds

    def state(self) -> dict[str, Any] | None:
        """The impact points, ``{"points": [[x, y], ...]}``; None when there are none."""
        return {"points": [list(p) for p in self._points]} if self._points else None

    def restore(self, state: dict[str, Any]) -> None:
        """Replace the marks with those of :meth:`state` (ValueError on a malformed one)."""
        try:
            points = [(float(x), float(y)) for x, y in state["points"]]
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"bumper memory needs 'points' as [[x, y], ...]: {exc}") from None
        if not all(math.isfinite(v) for p in points for v in p):
            raise ValueError("bumper memory points must be finite")
        self.forget()
        for xy in points:
            self.add_point(*xy)

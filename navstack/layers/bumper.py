"""Bumper layer: persistent LETHAL marks where the robot hit something the laser missed."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from navstack.costmap import (
    LETHAL_OBSTACLE,
    MAX_NON_OBSTACLE,
    NO_INFORMATION,
    Bounds,
    CostLayer,
)
from navstack.errors import ConfigError, FieldError
from navstack.geometry import Pose, disc_cells
from navstack.grid import GridInfo
from navstack.observations import Bump


@dataclass(frozen=True)
class BumperParams:
    """Parameters of the bumper layer.

    radius: metres around each impact point marked LETHAL (its cell is always marked).
    face: metres of the obstacle's face marked on either side of the impact point, along the
      line through it square to the bump's direction (a face met at one point goes on: a
      table top's edge, a glass wall); 0 marks the point alone. The face beyond the point
      is belief, not proof: when the planner finds no way, :meth:`BumperLayer.relax` softens
      it to the highest cost short of an obstacle for the rest of the run.
    """

    radius: float = 0.05
    face: float = 0.0

    def __post_init__(self) -> None:
        for key in ("radius", "face"):
            value = getattr(self, key)
            if not (value >= 0 and math.isfinite(value)):
                raise FieldError(key, f"must be a finite number >= 0, got {value}")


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
        if self.params.face > 0 and self.combination in ("overwrite", "true_overwrite"):
            raise ConfigError(
                f"{self.name}.face: softened faces would overwrite the obstacles of the layers "
                f"below under combination {self.combination!r}; use max or max_skip_unknown"
            )
        self._points: list[tuple[float, float]] = []
        #: Unit direction into the obstacle of each point's bump; None when not known.
        self._directions: list[tuple[float, float] | None] = []
        #: Set by :meth:`relax`: the faces beyond the points cost MAX_NON_OBSTACLE.
        self._relaxed = False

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
        for xy, direction in zip(self._points, self._directions, strict=True):
            self._stamp(xy, direction)

    def on_bump(self, bump: Bump, pose: Pose) -> None:
        self.add_point(float(bump.point[0]), float(bump.point[1]), direction=bump.direction)

    def _centres(
        self, xy: tuple[float, float], direction: tuple[float, float] | None
    ) -> np.ndarray:
        """(K, 2) world centres of one mark's discs: the point, and with ``face`` and a known
        direction the points every half cell along the face through it."""
        face = float(self.params.face)
        if face <= 0.0 or direction is None:
            return np.array([xy], dtype=np.float64)
        step = 0.5 * (self.info.resolution if self.info is not None else 0.05)
        s = np.linspace(-face, face, 2 * math.ceil(face / step) + 1)
        tangent = np.array([-direction[1], direction[0]])
        return np.asarray(xy, dtype=np.float64) + s[:, None] * tangent

    def _stamp(self, xy: tuple[float, float], direction: tuple[float, float] | None) -> Bounds:
        centres = self._centres(xy, direction)
        if self._costs is not None and self.info is not None:
            face = np.concatenate([disc_cells(self.info, c, self.radius) for c in centres])
            if self._relaxed:  # softened, but never over a point another mark proved
                old = self._costs[face[:, 0], face[:, 1]]
                soft = np.where(old == LETHAL_OBSTACLE, LETHAL_OBSTACLE, MAX_NON_OBSTACLE)
                self._costs[face[:, 0], face[:, 1]] = soft
            else:
                self._costs[face[:, 0], face[:, 1]] = LETHAL_OBSTACLE
            rc = disc_cells(self.info, xy, self.radius)
            self._costs[rc[:, 0], rc[:, 1]] = LETHAL_OBSTACLE
        return Bounds.around(centres, self.radius + self._cell())

    def relax(self) -> bool:
        """No path: the faces marked beyond the impact points (``face``) cost the highest cost
        short of an obstacle from now on, also those of later bumps; the points stay LETHAL.
        For the rest of this layer's life (not memory). True when some cost changed."""
        if self._relaxed or self.params.face <= 0:
            return False
        self._relaxed = True
        if self._costs is None or all(d is None for d in self._directions):
            return False
        before = self._costs.copy()
        self._costs[...] = NO_INFORMATION
        for xy, direction in zip(self._points, self._directions, strict=True):
            self._stamp(xy, direction)
        if np.array_equal(before, self._costs):
            return False
        self.touch(self._marks_bounds())
        return True

    def _cell(self) -> float:
        return self.info.resolution if self.info is not None else 0.0

    def _marks_bounds(self) -> Bounds:
        """World bounds of every mark, faces included."""
        return Bounds.around(self.points, self.radius + float(self.params.face) + self._cell())

    def add_point(
        self, x: float, y: float, *, direction: tuple[float, float] | None = None
    ) -> Bounds:
        """Record an impact at world (x, y), met moving along ``direction`` (into the
        obstacle; marks its face with ``face``); return the world bounds that changed."""
        xy = (float(x), float(y))
        if not (math.isfinite(xy[0]) and math.isfinite(xy[1])):
            raise ValueError(f"impact point must be finite, got {xy}")
        unit = _unit(direction)
        self._points.append(xy)
        self._directions.append(unit)
        bounds = self._stamp(xy, unit)
        self.touch(bounds)
        return bounds

    def forget(self) -> Bounds:
        """Remove every mark; return the world bounds that changed."""
        bounds = self._marks_bounds()
        self._points.clear()
        self._directions.clear()
        if self._costs is not None:
            self._costs[...] = NO_INFORMATION
        self.touch(bounds)
        return bounds

    def state(self) -> dict[str, Any] | None:
        """The impact points and their bumps' directions (None where not known),
        ``{"points": [[x, y], ...], "directions": [[dx, dy] | None, ...]}``; None when there
        are none."""
        if not self._points:
            return None
        return {
            "points": [list(p) for p in self._points],
            "directions": [None if d is None else list(d) for d in self._directions],
        }

    def restore(self, state: dict[str, Any]) -> None:
        """Replace the marks with those of :meth:`state` (ValueError on a malformed one; a
        memory without ``directions``, from before they were kept, marks points alone)."""
        try:
            points = [(float(x), float(y)) for x, y in state["points"]]
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"bumper memory needs 'points' as [[x, y], ...]: {exc}") from None
        raw = state.get("directions")
        try:
            if raw is None:  # a memory from before directions were kept
                raw = [None] * len(points)
            directions = [None if d is None else _pair(d) for d in raw]
        except (TypeError, ValueError) as exc:
            raise ValueError(
                f"bumper memory needs 'directions' as [[dx, dy] or null, ...]: {exc}"
            ) from None
        if len(directions) != len(points):
            raise ValueError(
                f"bumper memory has {len(directions)} directions for {len(points)} points"
            )
        if not all(math.isfinite(v) for p in points for v in p):
            raise ValueError("bumper memory points must be finite")
        if not all(math.isfinite(v) for d in directions if d is not None for v in d):
            raise ValueError("bumper memory directions must be finite")
        self.forget()
        for xy, d in zip(points, directions, strict=True):
            self.add_point(*xy, direction=d)


def _pair(d: Any) -> tuple[float, float]:
    """A stored direction ``[dx, dy]`` as two floats (TypeError or ValueError otherwise)."""
    dx, dy = d
    if isinstance(dx, str | bool) or isinstance(dy, str | bool):
        raise TypeError(f"{d!r} is not two numbers")
    return float(dx), float(dy)


def _unit(direction: Any) -> tuple[float, float] | None:
    """``direction`` scaled to length 1; None for None or a zero or non-finite vector."""
    if direction is None:
        return None
    dx, dy = float(direction[0]), float(direction[1])
    norm = math.hypot(dx, dy)
    if not (math.isfinite(norm) and norm > 0.0):
        return None
    return dx / norm, dy / norm

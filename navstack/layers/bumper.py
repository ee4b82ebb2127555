"""Bumper layer: persistent LETHAL marks where the robot hit something the laser missed."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from navstack.costmap import (
    LETHAL_OBSTACLE,
    NO_INFORMATION,
    Bounds,
    Costmap,
    Layer,
)
from navstack.errors import ConfigError, MapFormatError
from navstack.fileio import atomic_write
from navstack.grid import GridInfo

#: Version of the JSON file written by :meth:`BumperLayer.save`.
FILE_VERSION = 1


@dataclass(frozen=True)
class BumperParams:
    """Parameters of the bumper layer.

    radius: metres around each impact point marked LETHAL (its cell is always marked).
    """

    radius: float = 0.05

    def __post_init__(self) -> None:
        if not self.radius >= 0:
            raise ConfigError(f"radius must be >= 0, got {self.radius}")


def disc_cells(info: GridInfo, xy: tuple[float, float], radius: float) -> np.ndarray:
    """(M, 2) [row, col] on-grid cells whose centre lies within ``radius`` of world ``xy``.

    The cell containing ``xy`` is always included.
    """
    centre = np.asarray(xy, dtype=np.float64).reshape(1, 2)
    reach = math.ceil(radius / info.resolution) + 1
    c = info.world_to_cell(centre)[0]
    dr, dc = np.mgrid[-reach : reach + 1, -reach : reach + 1]
    rc = np.stack([c[0] + dr.ravel(), c[1] + dc.ravel()], axis=-1)
    near = np.hypot(*(info.cell_to_world(rc) - centre).T) <= radius + 1e-9
    near |= (dr.ravel() == 0) & (dc.ravel() == 0)
    rc = rc[near]
    return rc[info.in_bounds(rc)]


class BumperLayer(Layer):
    """Marks each recorded impact point (x, y) as a LETHAL disc of ``radius``.

    The marks persist: ``clear()``/``reset()`` (recoveries) keep them, only :meth:`forget`
    removes them. :meth:`save`/:meth:`load` keep them across runs next to the map (JSON).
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
        self._radius = float(self.params.radius)
        self._costs: np.ndarray | None = None

    @property
    def points(self) -> np.ndarray:
        """(N, 2) world (x, y) impact points recorded so far."""
        return np.array(self._points, dtype=np.float64).reshape(-1, 2)

    @property
    def radius(self) -> float:
        """Radius of the marks in metres (from the params, or from a loaded file)."""
        return self._radius

    @property
    def costs(self) -> np.ndarray | None:
        """(rows, cols) uint8: LETHAL on the marks, NO_INFORMATION elsewhere."""
        return self._costs

    def on_map(self, info: GridInfo) -> None:
        super().on_map(info)
        self._rasterize()

    def _rasterize(self) -> None:
        if self.info is None:
            return
        self._costs = np.full(self.info.shape, NO_INFORMATION, dtype=np.uint8)
        for xy in self._points:
            self._stamp(xy)

    def _stamp(self, xy: tuple[float, float]) -> Bounds:
        if self._costs is not None and self.info is not None:
            rc = disc_cells(self.info, xy, self._radius)
            self._costs[rc[:, 0], rc[:, 1]] = LETHAL_OBSTACLE
        return Bounds.around(np.array([xy]), self._radius + self._cell())

    def add_point(self, x: float, y: float) -> Bounds:
        """Record an impact at world (x, y); return the world bounds that changed."""
        xy = (float(x), float(y))
        if not (math.isfinite(xy[0]) and math.isfinite(xy[1])):
            raise ValueError(f"impact point must be finite, got {xy}")
        self._points.append(xy)
        bounds = self._stamp(xy)
        self.touch(bounds)
        return bounds

    def reset(self) -> None:
        """Recoveries do not clear bumper marks: a no-op. Use :meth:`forget`."""

    def forget(self) -> Bounds:
        """Remove every mark; return the world bounds that changed."""
        bounds = Bounds.around(self.points, self._radius + self._cell())
        self._points.clear()
        self._rasterize()
        self.touch(bounds)
        return bounds

    def _cell(self) -> float:
        return self.info.resolution if self.info is not None else 0.0

    def save(self, path: str | Path) -> None:
        """Write the marks as JSON ``{version, radius, points}``, atomically (temp + rename)."""
        path = Path(path)
        data = {"version": FILE_VERSION, "radius": self._radius, "points": self._points}
        atomic_write(path, json.dumps(data, indent=1) + "\n")

    def load(self, path: str | Path, *, missing_ok: bool = False) -> Bounds:
        """Replace the marks (and radius) with those saved at ``path``; return changed bounds.

        A missing file is a MapFormatError unless ``missing_ok`` (then nothing changes).
        """
        path = Path(path)
        try:
            text = path.read_text(encoding="utf-8")
        except FileNotFoundError:
            if missing_ok:
                return Bounds.empty()
            raise MapFormatError(f"{path}: no such bumper file") from None
        try:
            data = json.loads(text)
            radius = float(data["radius"])
            points = [(float(x), float(y)) for x, y in data["points"]]
        except (ValueError, KeyError, TypeError) as exc:
            raise MapFormatError(
                f"{path}: not a bumper file (expected JSON with 'radius' and 'points' "
                f"as [[x, y], ...]): {exc}"
            ) from None
        if not radius >= 0 or not all(math.isfinite(v) for p in points for v in p):
            raise MapFormatError(f"{path}: radius must be >= 0 and points finite")
        before = Bounds.around(self.points, self._radius + self._cell())
        self._radius = radius
        self._points = points
        self._rasterize()
        bounds = before.union(Bounds.around(self.points, self._radius + self._cell()))
        self.touch(bounds)
        return bounds

    def update_costs(self, master: Costmap, bounds: Bounds) -> None:
        if self._costs is not None and self._costs.shape == master.costs.shape:
            self.combine_into(master, bounds, self._costs)

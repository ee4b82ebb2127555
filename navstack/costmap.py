"""Layered costmap in costmap_2d semantics: uint8 costs, the layer contract, bounds, registry.

A :class:`LayeredCostmap` owns the master :class:`Costmap` and an ordered list of
:class:`Layer` plugins. Each :meth:`LayeredCostmap.update` asks every layer which world area it
changed (``update_bounds``), clears the cell window of their union to ``FREE_SPACE`` and lets the
layers write into it in order (``update_costs``), so only what changed is recomputed. Layer types
are found by name through the ``navstack.layers`` entry-point group. The hooks through which a
layer receives the map, scans, bumps, the robot's motion and experience, and keeps its memory,
are documented on :class:`Layer` (and in docs/architecture.md).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, is_dataclass
from typing import TYPE_CHECKING, Any, ClassVar, Literal

import numpy as np

from navstack.errors import ConfigError
from navstack.geometry import Pose
from navstack.grid import GridInfo, OccupancyGrid, sample_grid
from navstack.schema import from_dict

if TYPE_CHECKING:
    from importlib.metadata import EntryPoint

    from navstack.experience import CollisionExample
    from navstack.observations import Bump, LaserObservation

#: Cost values of costmap_2d (they fit uint8; cost arrays are uint8).
FREE_SPACE = 0
INSCRIBED_INFLATED_OBSTACLE = 253
LETHAL_OBSTACLE = 254
NO_INFORMATION = 255
#: Highest cost that is not an obstacle; travel and obstacle costs are normalised by it.
MAX_NON_OBSTACLE = 252

#: Entry-point group that layer plugins register under.
LAYER_ENTRY_POINT_GROUP = "navstack.layers"

#: How a layer's own costs combine into the master (costmap_2d ``CostmapLayer`` methods), per
#: cell of the updated window. A layer cell at NO_INFORMATION is "no opinion":
#:
#: ``max``: skipped; otherwise the master takes the larger cost, and a master cell at
#:   NO_INFORMATION takes the layer's (``updateWithMax``);
#: ``max_skip_unknown``: as ``max``, but master NO_INFORMATION cells stay unknown
#:   (``updateWithMaxWithoutUnknownOverwrite``);
#: ``overwrite``: skipped; otherwise the layer's cost replaces the master's
#:   (``updateWithOverwrite``);
#: ``true_overwrite``: every cell of the layer replaces the master's, NO_INFORMATION included
#:   (``updateWithTrueOverwrite``): the static layer's default, whose unknown is information.
Combination = Literal["max", "max_skip_unknown", "overwrite", "true_overwrite"]
COMBINATIONS: tuple[str, ...] = ("max", "max_skip_unknown", "overwrite", "true_overwrite")

_EPS = 1e-6


@dataclass(frozen=True)
class Bounds:
    """Axis-aligned world rectangle in metres; empty when ``min > max`` (see :meth:`empty`)."""

    min_x: float
    min_y: float
    max_x: float
    max_y: float

    @classmethod
    def empty(cls) -> Bounds:
        """The neutral element of :meth:`union`: covers nothing."""
        return cls(math.inf, math.inf, -math.inf, -math.inf)

    @classmethod
    def around(cls, xy: np.ndarray, margin: float = 0.0) -> Bounds:
        """Bounds of (N, 2) world points grown by ``margin`` metres; empty for N = 0."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        if len(xy) == 0:
            return cls.empty()
        lo, hi = xy.min(axis=0), xy.max(axis=0)
        return cls(
            float(lo[0] - margin),
            float(lo[1] - margin),
            float(hi[0] + margin),
            float(hi[1] + margin),
        )

    @classmethod
    def of_info(cls, info: GridInfo) -> Bounds:
        """World bounds of the whole grid (its rotated outline's bounding box)."""
        return window_to_bounds(info, CellWindow(0, info.height, 0, info.width))

    @property
    def is_empty(self) -> bool:
        return self.min_x > self.max_x or self.min_y > self.max_y

    def union(self, other: Bounds) -> Bounds:
        """Smallest bounds covering both; an empty side is ignored."""
        if other.is_empty:
            return self
        if self.is_empty:
            return other
        return Bounds(
            min(self.min_x, other.min_x),
            min(self.min_y, other.min_y),
            max(self.max_x, other.max_x),
            max(self.max_y, other.max_y),
        )

    def grow(self, margin: float) -> Bounds:
        """Bounds grown by ``margin`` metres on every side; empty stays empty."""
        if self.is_empty:
            return self
        return Bounds(
            self.min_x - margin, self.min_y - margin, self.max_x + margin, self.max_y + margin
        )


@dataclass(frozen=True)
class CellWindow:
    """Rows ``row0:row1`` and columns ``col0:col1`` (ends exclusive) of a grid."""

    row0: int
    row1: int
    col0: int
    col1: int

    @classmethod
    def around(cls, cells: np.ndarray) -> CellWindow:
        """The smallest window holding every one of the (N >= 1, 2) [row, col] ``cells``."""
        rc = np.asarray(cells)
        return cls(
            int(rc[:, 0].min()),
            int(rc[:, 0].max()) + 1,
            int(rc[:, 1].min()),
            int(rc[:, 1].max()) + 1,
        )

    @property
    def is_empty(self) -> bool:
        return self.row1 <= self.row0 or self.col1 <= self.col0

    @property
    def slices(self) -> tuple[slice, slice]:
        """``[row, col]`` index of the window into a grid array."""
        return (slice(self.row0, self.row1), slice(self.col0, self.col1))

    @property
    def shape(self) -> tuple[int, int]:
        return (max(self.row1 - self.row0, 0), max(self.col1 - self.col0, 0))

    def grow(self, cells: int, shape: tuple[int, int]) -> CellWindow:
        """Window grown by ``cells`` on every side, clipped to a grid of ``shape`` (rows, cols)."""
        if self.is_empty:
            return self
        return CellWindow(
            max(self.row0 - cells, 0),
            min(self.row1 + cells, shape[0]),
            max(self.col0 - cells, 0),
            min(self.col1 + cells, shape[1]),
        )

    def relative_to(self, outer: CellWindow) -> tuple[slice, slice]:
        """Index of this window inside an array holding ``outer``'s cells."""
        return (
            slice(self.row0 - outer.row0, self.row1 - outer.row0),
            slice(self.col0 - outer.col0, self.col1 - outer.col0),
        )


def bounds_to_window(info: GridInfo, bounds: Bounds) -> CellWindow:
    """Cells whose area meets ``bounds``, clipped to the grid (empty bounds -> empty window)."""
    if bounds.is_empty:
        return CellWindow(0, 0, 0, 0)
    corners = np.array(
        [
            [bounds.min_x, bounds.min_y],
            [bounds.max_x, bounds.min_y],
            [bounds.min_x, bounds.max_y],
            [bounds.max_x, bounds.max_y],
        ]
    )
    m = info.world_to_map(corners) / info.resolution  # continuous (col, row)
    lo, hi = m.min(axis=0), m.max(axis=0)
    c0, r0 = (math.floor(v + _EPS) for v in lo)
    c1, r1 = (math.ceil(v - _EPS) for v in hi)
    c1, r1 = max(c1, c0 + 1), max(r1, r0 + 1)  # a point still covers its cell
    return CellWindow(max(r0, 0), min(r1, info.height), max(c0, 0), min(c1, info.width))


def window_to_bounds(info: GridInfo, window: CellWindow) -> Bounds:
    """World bounds covering the cells of ``window`` (edges, not centres)."""
    if window.is_empty:
        return Bounds.empty()
    rc = np.array(
        [
            [window.row0, window.col0],
            [window.row0, window.col1],
            [window.row1, window.col0],
            [window.row1, window.col1],
        ],
        dtype=np.float64,
    )
    return Bounds.around(info.cell_to_world(rc - 0.5))


@dataclass
class Costmap:
    """uint8 costs on a grid, indexed ``[row, col]``, with costmap_2d cost values."""

    info: GridInfo
    costs: np.ndarray

    def __post_init__(self) -> None:
        costs = np.asarray(self.costs)
        if costs.shape != self.info.shape:
            raise ValueError(f"costs shape {costs.shape} != grid shape {self.info.shape}")
        if costs.dtype != np.uint8:
            raise ValueError(f"costs must be uint8, got {costs.dtype}")
        self.costs = costs

    @classmethod
    def filled(cls, info: GridInfo, value: int = FREE_SPACE) -> Costmap:
        """A costmap of ``info``'s shape with every cell ``value``."""
        return cls(info, np.full(info.shape, value, dtype=np.uint8))

    @property
    def bounds(self) -> Bounds:
        """World bounds of the whole costmap."""
        return Bounds.of_info(self.info)

    def world_to_cell(self, xy: np.ndarray) -> np.ndarray:
        """(N, 2) world points -> (N, 2) integer [row, col] cells."""
        return self.info.world_to_cell(xy)

    def cell_to_world(self, rc: np.ndarray) -> np.ndarray:
        """(N, 2) [row, col] cells -> (N, 2) world (x, y) of the cell centres."""
        return self.info.cell_to_world(rc)

    def in_bounds(self, rc: np.ndarray) -> np.ndarray:
        """(N, 2) [row, col] -> (N,) bool, True on the grid."""
        return self.info.in_bounds(rc)

    def cost_at(self, xy: np.ndarray) -> np.ndarray:
        """(N, 2) world points -> (N,) uint8 costs; NO_INFORMATION off the grid."""
        return sample_grid(self.costs, self.info, np.asarray(xy).reshape(-1, 2), NO_INFORMATION)

    def window(self, bounds: Bounds) -> CellWindow:
        """Cell window of ``bounds`` on this grid (see :func:`bounds_to_window`)."""
        return bounds_to_window(self.info, bounds)

    def copy(self) -> Costmap:
        return Costmap(self.info, self.costs.copy())


def as_costs(costmap: Any) -> tuple[np.ndarray, GridInfo]:
    """(costs uint8 [row, col], info) of a costmap (``.costs`` and ``.info``) or a
    ``(costs, info)`` tuple: what the planners accept."""
    if isinstance(costmap, tuple):
        if len(costmap) != 2:
            raise TypeError("costmap tuple must be (costs, info)")
        costs, info = costmap
        if isinstance(costs, GridInfo):
            costs, info = info, costs
    else:
        costs, info = costmap.costs, costmap.info
    costs = np.asarray(costs)
    if costs.shape != info.shape:
        raise ValueError(f"costs shape {costs.shape} != grid shape {info.shape}")
    if costs.dtype != np.uint8:
        costs = costs.astype(np.uint8)
    return costs, info


def blocked_mask(costs: np.ndarray, *, allow_unknown: bool = True) -> np.ndarray:
    """(rows, cols) bool: cells the robot centre may not occupy (inscribed, lethal, unknown?)."""
    blocked = (costs == INSCRIBED_INFLATED_OBSTACLE) | (costs == LETHAL_OBSTACLE)
    if not allow_unknown:
        blocked |= costs == NO_INFORMATION
    return blocked


def combine(method: str, master: np.ndarray, layer: np.ndarray) -> None:
    """Combine a layer's uint8 window into the master's same-shape window, in place, by one of
    :data:`COMBINATIONS` (see there for what each means)."""
    if method == "true_overwrite":
        master[...] = layer
        return
    known = layer != NO_INFORMATION
    if method == "overwrite":
        take = known
    elif method == "max":
        take = known & ((master == NO_INFORMATION) | (master < layer))
    elif method == "max_skip_unknown":
        take = known & (master != NO_INFORMATION) & (master < layer)
    else:
        raise ConfigError(f"combination must be one of {', '.join(COMBINATIONS)}, got {method!r}")
    master[take] = layer[take]


@dataclass(frozen=True)
class NoParams:
    """Parameters of a layer that has none."""


class Layer:
    """Base class of costmap layers (costmap_2d ``Layer``); subclasses set ``type_name``.

    A subclass declares its parameters as a frozen dataclass ``Params`` (validated from the
    config by :mod:`navstack.schema`) and overrides the hooks it needs; every hook is optional.
    The navigator calls each hook on every layer alike and never asks for a layer's type:

    - once: :meth:`initialize` (joins the costmap, calls :meth:`match_size`), then
      :meth:`on_map` with the static map, and again whenever the map is replaced;
    - each control cycle, in this order:

      1. :meth:`on_pose`: the robot's pose, velocity and the time (the learned layer swaps in
         a fine-tuned model here; a layer could also clear what the body has swept);
      2. :meth:`on_scan`: the laser scan, when there is one;
      3. the costmap update, at ``update_frequency``: :meth:`update_bounds` on every enabled
         layer, then :meth:`update_costs`;
      4. the behaviour tree, on a bump: :meth:`on_experience` with the bump's collision
         example, then :meth:`on_bump`, then at once a costmap update when some layer
         :attr:`consumes_bumps`; while driving without
         a bump, :meth:`on_experience` with each free example (labelled only when some layer
         :attr:`consumes_experience`);

    - the controller, each cycle it drives: :meth:`speed_limit` at the robot's pose (the
      lowest limit of all layers caps the forward speed, as Nav2's speed filter);
    - recoveries: :meth:`reset` on the :attr:`clearable` layers (transient observations);
      when the planner found no path (or the goal or start blocked), :meth:`relax` on every
      layer: what is belief rather than proof (a prediction) is softened to a cost the planner
      may cross, for the rest of the run;
    - memory: :meth:`state` gives what the layer would keep across runs and restarts (JSON
      types and numpy arrays, or None), :meth:`restore` takes it back, in a fresh layer of
      the same type, maybe in another process (``Navigator.snapshot`` / ``restore``);
    - shutdown: :meth:`close`.

    :meth:`touch` records world areas whose costs changed; the default :meth:`update_bounds`
    reports and forgets them. Layers that own a cost grid derive from :class:`CostLayer`.
    """

    type_name: ClassVar[str] = ""
    Params: ClassVar[type] = NoParams
    default_combination: ClassVar[str] = "max"
    #: Layers that read the combined master (inflation) run after all others.
    runs_last: ClassVar[bool] = False
    #: A recovery's "clear the costmap" resets this layer (Nav2 ``isClearable``).
    clearable: ClassVar[bool] = False

    def __init__(
        self,
        params: Any = None,
        *,
        name: str | None = None,
        combination: str | None = None,
        enabled: bool = True,
    ) -> None:
        if params is None:
            params = self.Params()
        if not isinstance(params, self.Params):
            raise TypeError(
                f"{type(self).__name__} params must be {self.Params.__name__}, "
                f"got {type(params).__name__}"
            )
        if combination is not None and self.runs_last:
            raise ConfigError(
                f"{name or self.type_name}: a layer that runs last ({type(self).__name__}) "
                "reads the combined costs and has no combination method"
            )
        combination = combination or self.default_combination
        if combination not in COMBINATIONS:
            raise ConfigError(
                f"{name or self.type_name}.combination must be one of "
                f"{', '.join(COMBINATIONS)}, got {combination!r}"
            )
        self.params = params
        self.name: str = name or self.type_name or type(self).__name__
        self.combination: str = combination
        self._enabled = enabled
        self.layered: LayeredCostmap | None = None
        self.info: GridInfo | None = None
        self._dirty = Bounds.empty()

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r}, params={self.params!r})"

    @property
    def enabled(self) -> bool:
        return self._enabled

    @enabled.setter
    def enabled(self, value: bool) -> None:
        """Switching a layer on or off refreshes the whole costmap on the next update."""
        if value != self._enabled and self.layered is not None:
            self.layered.request_full_update()
        self._enabled = value

    @property
    def consumes_scans(self) -> bool:
        """Whether this layer uses laser scans (a robot may skip scanning when none does)."""
        return type(self).on_scan is not Layer.on_scan

    @property
    def consumes_bumps(self) -> bool:
        """Whether this layer uses bumps (the costmap is updated at once after one)."""
        return type(self).on_bump is not Layer.on_bump

    @property
    def consumes_experience(self) -> bool:
        """Whether this layer learns from experience (free examples are labelled only then)."""
        return type(self).on_experience is not Layer.on_experience

    # -- lifecycle -----------------------------------------------------------------------------
    def initialize(self, layered: LayeredCostmap) -> None:
        """Called once when the layer joins ``layered``; sizes it to the master grid."""
        self.layered = layered
        self.match_size(layered.info)

    def match_size(self, info: GridInfo) -> None:
        """The master grid was set or changed to ``info``: resize private state."""
        self.info = info
        self.touch(Bounds.of_info(info))

    def close(self) -> None:
        """Release what the layer holds (threads, files); called once, when the robot stops."""

    # -- inputs --------------------------------------------------------------------------------
    def on_map(self, grid: OccupancyGrid) -> None:
        """The static (occupancy) map was set or replaced."""

    def on_pose(self, pose: Pose, velocity: tuple[float, float], time: float) -> None:
        """The robot's pose (x, y, theta), velocity (v, omega) and time, once per cycle."""

    def on_scan(self, pose: Pose, scan: LaserObservation) -> None:
        """A laser scan taken at ``pose``."""

    def on_bump(self, bump: Bump, pose: Pose) -> None:
        """The bumper fired at ``bump.point``; the robot stood at ``pose``."""

    def on_experience(
        self, example: CollisionExample, experience: Sequence[CollisionExample]
    ) -> None:
        """A labelled example was recorded; ``experience`` is every example so far, it included
        (the navigator's store, read-only)."""

    def speed_limit(self, pose: Pose) -> float | None:
        """The highest forward speed (m/s) this layer allows the robot at ``pose``, or None
        for no limit (Nav2's speed filter); the controller takes the lowest of all layers."""
        return None

    # -- memory --------------------------------------------------------------------------------
    def state(self) -> dict[str, Any] | None:
        """What this layer remembers (JSON types and numpy arrays), or None for nothing."""
        return None

    def restore(self, state: dict[str, Any]) -> None:
        """Take back what :meth:`state` gave (possibly in another process)."""

    # -- costs ---------------------------------------------------------------------------------
    def touch(self, bounds: Bounds) -> None:
        """Record that the layer's costs changed inside ``bounds`` (reported on next update)."""
        self._dirty = self._dirty.union(bounds)

    def update_bounds(self, robot_pose: Pose, bounds: Bounds) -> Bounds:
        """Return ``bounds`` grown by the area this layer changed since the last update."""
        dirty, self._dirty = self._dirty, Bounds.empty()
        return bounds.union(dirty)

    def update_costs(self, master: Costmap, bounds: Bounds) -> None:
        """Write this layer's costs into ``master`` inside the cell window of ``bounds``."""

    def reset(self) -> None:
        """Drop transient observations (a recovery's clearing of a :attr:`clearable` layer)."""

    def relax(self) -> bool:
        """The planner found no way to the goal: soften the obstacles this layer only believes
        in (predictions, not proof: a mark it saw or hit stays) to the highest cost short of
        one, so the planner crosses them when nothing else leads there. Lasts until the layer
        is made afresh (not memory). True when some cost changed."""
        return False

    def relaxes_further(self) -> bool:
        """Whether :meth:`relax` would soften more in a next step (a layer that softens its
        beliefs in steps, weakest first): the navigator plans between steps."""
        return False

    # -- doubt: a short way through beliefs -----------------------------------------------------
    def doubt_detour(self) -> tuple[float, float] | None:
        """``(ratio, margin_m)``: when the first plan to a goal is longer than ``ratio`` times
        the plan through the beliefs this layer would doubt, plus ``margin_m`` metres, the
        navigator doubts the ones the short plan crosses (:meth:`doubt`). None: this layer
        doubts nothing."""
        return None

    def what_if_doubted(self, on: bool) -> bool:
        """Soften (``on``) or restore the beliefs this layer would doubt, for a trial plan.
        True when some cost changed."""
        return False

    def doubt(self, path: np.ndarray) -> bool:
        """Doubt the beliefs the (K, 2) world ``path`` crosses for the rest of this layer's
        life (not memory): they cost what :meth:`relax` makes them, until the robot's passage
        clears them or a bump confirms them. True when some cost changed."""
        return False

    # -- helpers -------------------------------------------------------------------------------
    def combine_into(self, master: Costmap, bounds: Bounds, own: np.ndarray) -> None:
        """Combine the layer's full-grid uint8 ``own`` costs into ``master`` within ``bounds``."""
        win = master.window(bounds)
        if not win.is_empty:
            combine(self.combination, master.costs[win.slices], own[win.slices])


class CostLayer(Layer):
    """A layer that owns a uint8 cost grid on the master's cells (costmap_2d ``CostmapLayer``).

    :attr:`costs` starts as NO_INFORMATION ("no opinion") whenever the grid is resized and is
    combined into the master by the layer's :attr:`combination`; subclasses write into it and
    :meth:`touch` what they changed.
    """

    _costs: np.ndarray | None = None

    @property
    def costs(self) -> np.ndarray | None:
        """(rows, cols) uint8 costs of this layer on the master grid (None before it has one)."""
        return self._costs

    def match_size(self, info: GridInfo) -> None:
        super().match_size(info)
        self._costs = np.full(info.shape, NO_INFORMATION, dtype=np.uint8)

    def update_costs(self, master: Costmap, bounds: Bounds) -> None:
        if self._costs is not None and self._costs.shape == master.costs.shape:
            self.combine_into(master, bounds, self._costs)


class LayeredCostmap:
    """The master costmap and its ordered layers (costmap_2d ``LayeredCostmap``).

    Layers combine in the given order, except that ``runs_last`` layers (inflation) go after all
    others. ``robot_radius`` (metres) gives the inscribed radius the inflation layer uses.
    ``occupancy`` sets the map and its grid.
    """

    def __init__(
        self,
        info: GridInfo,
        layers: Sequence[Layer] = (),
        *,
        robot_radius: float = 0.275,
        occupancy: OccupancyGrid | None = None,
    ) -> None:
        if robot_radius <= 0:
            raise ConfigError(f"costmap.robot_radius must be > 0, got {robot_radius}")
        seen: set[str] = set()
        for layer in layers:
            if layer.name in seen:
                raise ConfigError(f"costmap: two layers are named {layer.name!r}")
            seen.add(layer.name)
        self.robot_radius = float(robot_radius)
        self._layers: list[Layer] = sorted(layers, key=lambda layer: layer.runs_last)
        self._master = Costmap.filled(info, FREE_SPACE)
        self._occupancy: OccupancyGrid | None = None
        self._full = True
        self.revision = 0
        self.last_window = CellWindow(0, 0, 0, 0)
        for layer in self._layers:
            layer.initialize(self)
        if occupancy is not None:
            self.set_map(occupancy)

    @property
    def info(self) -> GridInfo:
        return self._master.info

    @property
    def master(self) -> Costmap:
        """The combined costmap (updated in place by :meth:`update`)."""
        return self._master

    @property
    def costs(self) -> np.ndarray:
        """(rows, cols) uint8 combined costs."""
        return self._master.costs

    @property
    def layers(self) -> tuple[Layer, ...]:
        """Layers in the order they combine."""
        return tuple(self._layers)

    @property
    def inscribed_radius(self) -> float:
        """Radius of the largest circle inside the (circular) footprint, metres."""
        return self.robot_radius

    @property
    def occupancy(self) -> OccupancyGrid | None:
        """The occupancy map last given to :meth:`set_map`, if any."""
        return self._occupancy

    def layer(self, name: str) -> Layer:
        """The layer called ``name``; KeyError listing the names otherwise."""
        for layer in self._layers:
            if layer.name == name:
                return layer
        names = ", ".join(layer.name for layer in self._layers)
        raise KeyError(f"no layer named {name!r} (layers: {names})")

    def request_full_update(self) -> None:
        """Make the next :meth:`update` recompute every cell."""
        self._full = True

    def resize(self, info: GridInfo) -> None:
        """Put the master and every layer on a new grid; the next update is a full one."""
        self._master = Costmap.filled(info, FREE_SPACE)
        for layer in self._layers:
            layer.match_size(info)
        self._full = True

    def set_map(self, grid: OccupancyGrid) -> None:
        """Set or replace the occupancy map; the master takes its grid. Next update is full."""
        if grid.info != self.info:
            self.resize(grid.info)
        self._occupancy = grid
        for layer in self._layers:
            layer.on_map(grid)
        self._full = True

    def clear(self) -> None:
        """Recovery clearing (Nav2 ``clear_entirely``): :meth:`Layer.reset` every
        :attr:`Layer.clearable` layer. Memory (bumper marks) is not clearable."""
        for layer in self._layers:
            if layer.clearable:
                layer.reset()

    def relax(self) -> list[str]:
        """:meth:`Layer.relax` on every layer; the names of those whose costs changed."""
        return [layer.name for layer in self._layers if layer.relax()]

    def relaxes_further(self) -> bool:
        """Whether some layer's :meth:`Layer.relax` has another step to take."""
        return any(layer.relaxes_further() for layer in self._layers)

    def doubt_detour(self) -> tuple[float, float] | None:
        """The first enabled layer's :meth:`Layer.doubt_detour` that is not None."""
        for layer in self._layers:
            policy = layer.doubt_detour() if layer.enabled else None
            if policy is not None:
                return policy
        return None

    @contextmanager
    def doubted(self, robot_pose: Pose = (0.0, 0.0, 0.0)) -> Iterator[bool]:
        """The master as it would be with every layer's doubtable beliefs softened
        (:meth:`Layer.what_if_doubted`), restored on exit; yields whether it differs."""
        changed: list[Layer] = []
        try:
            for layer in self._layers:
                if layer.enabled and layer.what_if_doubted(True):
                    changed.append(layer)
            if changed:
                self.update(robot_pose)
            yield bool(changed)
        finally:
            for layer in changed:
                layer.what_if_doubted(False)
            if changed:
                self.update(robot_pose)

    def doubt(self, path: np.ndarray) -> list[str]:
        """:meth:`Layer.doubt` on every enabled layer; the names of those whose costs changed."""
        return [layer.name for layer in self._layers if layer.enabled and layer.doubt(path)]

    def close(self) -> None:
        """Close every layer (:meth:`Layer.close`)."""
        for layer in self._layers:
            layer.close()

    def update(self, robot_pose: Pose = (0.0, 0.0, 0.0)) -> Bounds:
        """Recompute the cells of the union of the layers' bounds; return the bounds updated.

        The window is cleared to FREE_SPACE, then each enabled layer writes into it in order.
        Returns empty bounds (and leaves the master as it was) when nothing changed.
        """
        bounds = Bounds.of_info(self.info) if self._full else Bounds.empty()
        self._full = False
        active = [layer for layer in self._layers if layer.enabled]
        for layer in active:
            bounds = layer.update_bounds(robot_pose, bounds)
        win = self._master.window(bounds)
        self.last_window = win
        if win.is_empty:
            return Bounds.empty()
        self._master.costs[win.slices] = FREE_SPACE
        for layer in active:
            layer.update_costs(self._master, bounds)
        self.revision += 1
        return window_to_bounds(self.info, win)


# -- registry ----------------------------------------------------------------------------------
@functools.cache
def layer_registry() -> dict[str, EntryPoint]:
    """Layer types by name from the ``navstack.layers`` entry points (read once, cached).

    Call ``layer_registry.cache_clear()`` after installing a plugin in a running process.
    """
    from importlib.metadata import entry_points  # 13 ms to import: only when layers are built

    found: dict[str, EntryPoint] = {}
    for ep in entry_points(group=LAYER_ENTRY_POINT_GROUP):
        found.setdefault(ep.name, ep)
    return found


def layer_class(type_name: str, source: str = "<config>") -> type[Layer]:
    """The Layer subclass registered as ``type_name``; ConfigError listing known names."""
    registry = layer_registry()
    ep = registry.get(type_name)
    if ep is None:
        known = ", ".join(sorted(registry)) or "none"
        raise ConfigError(f"{source}: unknown layer type {type_name!r} (known types: {known})")
    try:
        cls = ep.load()
    except Exception as exc:  # a broken plugin install is the user's to fix
        raise ConfigError(
            f"{source}: layer type {type_name!r} ({ep.value}) failed to load: {exc}"
        ) from exc
    if not (isinstance(cls, type) and issubclass(cls, Layer)):
        raise ConfigError(f"{source}: layer type {type_name!r} ({ep.value}) is not a Layer")
    if not is_dataclass(cls.Params):
        raise ConfigError(f"{source}: layer type {type_name!r}: Params must be a dataclass")
    return cls


def create_layer(
    type_name: str,
    name: str,
    params: Any = None,
    source: str = "<config>",
    *,
    combination: str | None = None,
    enabled: bool = True,
) -> Layer:
    """Instantiate the registered layer ``type_name`` called ``name``.

    ``params`` is the layer's ``Params`` instance, a mapping validated against it (errors name
    ``source`` and ``name``), or None for the defaults.
    """
    cls = layer_class(type_name, source)
    if isinstance(params, Mapping):
        params = from_dict(cls.Params, params, path=name, source=source)
    return cls(params, name=name, combination=combination, enabled=enabled)

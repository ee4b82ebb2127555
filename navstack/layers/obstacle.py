"""Obstacle layer: live laser marking and ray-trace clearing (Nav2 ``ObstacleLayer``)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from navstack.costmap import (
    FREE_SPACE,
    LETHAL_OBSTACLE,
    NO_INFORMATION,
    Bounds,
    CellWindow,
    CostLayer,
    window_to_bounds,
)
from navstack.errors import FieldError
from navstack.geometry import Pose
from navstack.grid import GridInfo
from navstack.limits import MAX_RANGE, quote
from navstack.observations import LaserObservation


@dataclass(frozen=True)
class ObstacleParams:
    """Parameters of the obstacle layer (Nav2 observation-source names and defaults, metres).

    Returns with ``obstacle_min_range <= r < obstacle_max_range`` are marked LETHAL; each beam
    clears the cells from ``raytrace_min_range`` up to its return (exclusive), or up to
    ``raytrace_max_range`` when it returned nothing (``inf``) or further away.
    """

    obstacle_max_range: float = 2.5
    obstacle_min_range: float = 0.0
    raytrace_max_range: float = 3.0
    raytrace_min_range: float = 0.0
    marking: bool = True
    clearing: bool = True

    def __post_init__(self) -> None:
        for key in (
            "obstacle_max_range",
            "obstacle_min_range",
            "raytrace_max_range",
            "raytrace_min_range",
        ):
            v = getattr(self, key)
            if not 0 <= v <= MAX_RANGE:
                raise FieldError(key, f"must be in [0, {MAX_RANGE:g}] m, got {quote(v)}")


def trace_cells(info: GridInfo, origin: np.ndarray, ends: np.ndarray) -> tuple[np.ndarray, ...]:
    """Cells on the lines from ``origin`` (2,) to each of (N, 2) world ``ends``, end excluded.

    Returns (rows, cols, beam, fraction): flat arrays of the on-grid cells visited, the beam
    each belongs to and how far along its line it lies (0 at the origin, 1 at the end cell).
    A vectorised DDA over integer cells, equivalent to costmap_2d's Bresenham ray trace.
    """
    a = info.world_to_cell(np.asarray(origin, dtype=np.float64).reshape(1, 2))[0]
    b = info.world_to_cell(np.asarray(ends, dtype=np.float64).reshape(-1, 2))
    delta = b - a
    steps = np.abs(delta).max(axis=1)  # cells per line, end excluded
    if len(steps) == 0 or steps.max() == 0:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty, empty, np.zeros(0)
    k = np.arange(int(steps.max()))
    frac = k[None, :] / np.maximum(steps, 1)[:, None]  # (N, K)
    rows = a[0] + np.floor(frac * delta[:, 0:1] + 0.5).astype(np.int64)
    cols = a[1] + np.floor(frac * delta[:, 1:2] + 0.5).astype(np.int64)
    beam = np.broadcast_to(np.arange(len(b))[:, None], frac.shape)
    keep = (k[None, :] < steps[:, None]) & info.in_bounds(np.stack([rows, cols], axis=-1))
    return rows[keep], cols[keep], beam[keep], frac[keep]


class ObstacleLayer(CostLayer):
    """Marks laser returns as LETHAL and clears the free space the beams crossed.

    Its own grid starts as NO_INFORMATION (no opinion); it reports only the area each scan
    touched. It is :attr:`clearable`: a recovery's reset forgets everything it has seen.
    """

    type_name = "obstacle"
    Params = ObstacleParams
    clearable = True

    def on_scan(self, pose: Pose, scan: LaserObservation) -> None:
        self.mark(pose, scan.angles, scan.ranges)

    def mark(self, pose: Pose, angles: np.ndarray, ranges: np.ndarray) -> Bounds:
        """Integrate one scan: sensor pose (x, y, theta), (N,) beam angles, (N,) ranges.

        Angles are relative to the sensor heading (radians); ranges are metres, ``inf`` for
        no return, NaN ignored. Clears first, then marks. Returns the world bounds touched.
        """
        if self._costs is None or self.info is None:
            raise RuntimeError(f"{self.name}: mark() before the layer is on a costmap")
        p = self.params
        x, y, theta = (float(v) for v in pose)
        angles = np.asarray(angles, dtype=np.float64).ravel()
        ranges = np.asarray(ranges, dtype=np.float64).ravel()
        if angles.shape != ranges.shape:
            raise ValueError(f"angles {angles.shape} and ranges {ranges.shape} differ")
        valid = ~np.isnan(ranges)
        angles, ranges = angles[valid], ranges[valid]
        direction = np.stack([np.cos(theta + angles), np.sin(theta + angles)], axis=-1)
        origin = np.array([x, y])
        touched_r: list[np.ndarray] = []
        touched_c: list[np.ndarray] = []

        if p.clearing and len(ranges):
            length = np.minimum(ranges, p.raytrace_max_range)  # inf -> raytrace range
            rows, cols, beam, frac = trace_cells(
                self.info, origin, origin + direction * length[:, None]
            )
            near = frac * length[beam] < p.raytrace_min_range
            rows, cols = rows[~near], cols[~near]
            self._costs[rows, cols] = FREE_SPACE
            touched_r.append(rows)
            touched_c.append(cols)

        if p.marking:
            hit = (
                np.isfinite(ranges)
                & (ranges >= p.obstacle_min_range)
                & (ranges < p.obstacle_max_range)
            )
            ends = origin + direction[hit] * ranges[hit, None]
            rc = self.info.world_to_cell(ends)
            rc = rc[self.info.in_bounds(rc)]
            self._costs[rc[:, 0], rc[:, 1]] = LETHAL_OBSTACLE
            touched_r.append(rc[:, 0])
            touched_c.append(rc[:, 1])

        rows = np.concatenate(touched_r) if touched_r else np.zeros(0, dtype=np.int64)
        cols = np.concatenate(touched_c) if touched_c else np.zeros(0, dtype=np.int64)
        if len(rows) == 0:
            return Bounds.empty()
        bounds = window_to_bounds(
            self.info,
            CellWindow(int(rows.min()), int(rows.max()) + 1, int(cols.min()), int(cols.max()) + 1),
        )
        self.touch(bounds)
        return bounds

    def reset(self) -> None:
        """Forget every observation (recovery clearing); the whole grid is refreshed."""
        if self.info is not None:
            self._costs = np.full(self.info.shape, NO_INFORMATION, dtype=np.uint8)
            self.touch(Bounds.of_info(self.info))

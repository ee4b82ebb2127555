"""Grid geometry and occupancy grids in ROS map semantics.

Arrays are indexed ``[row, col] = [y, x]``; cell ``(0, 0)`` is the lower-left cell and the
origin is the world pose ``(x, y, yaw)`` of that cell's lower-left corner, as in map_server.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: Trinary values of the network's view of a map.
FREE = 0.0
UNKNOWN = 0.5
OCCUPIED = 1.0


@dataclass(frozen=True)
class GridInfo:
    """Size and placement of a grid: ``height`` rows by ``width`` columns of square cells."""

    resolution: float
    width: int
    height: int
    origin_x: float = 0.0
    origin_y: float = 0.0
    origin_yaw: float = 0.0

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, cols) of arrays on this grid."""
        return (self.height, self.width)

    @property
    def size_m(self) -> tuple[float, float]:
        """(width, height) of the grid in metres."""
        return (self.width * self.resolution, self.height * self.resolution)

    def world_to_map(self, xy: np.ndarray) -> np.ndarray:
        """(N, 2) world points -> (N, 2) continuous map-frame (x, y) in metres from the origin."""
        xy = np.asarray(xy, dtype=np.float64)
        d = xy - (self.origin_x, self.origin_y)
        if self.origin_yaw == 0.0:
            return d
        c, s = np.cos(self.origin_yaw), np.sin(self.origin_yaw)
        return np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]], axis=-1)

    def world_to_cell(self, xy: np.ndarray) -> np.ndarray:
        """(N, 2) world points -> (N, 2) integer [row, col] cells; rows grow with y."""
        m = self.world_to_map(xy) / self.resolution
        return np.floor(m[..., ::-1]).astype(np.int64)

    def cell_to_world(self, rc: np.ndarray) -> np.ndarray:
        """(N, 2) [row, col] cells (int or float) -> (N, 2) world (x, y) of the cell centres."""
        rc = np.asarray(rc, dtype=np.float64)
        mx = (rc[..., 1] + 0.5) * self.resolution
        my = (rc[..., 0] + 0.5) * self.resolution
        c, s = np.cos(self.origin_yaw), np.sin(self.origin_yaw)
        return np.stack([self.origin_x + c * mx - s * my, self.origin_y + s * mx + c * my], axis=-1)

    def in_bounds(self, rc: np.ndarray) -> np.ndarray:
        """(N, 2) [row, col] -> (N,) bool, True where the cell lies on the grid."""
        rc = np.asarray(rc)
        return (
            (rc[..., 0] >= 0)
            & (rc[..., 0] < self.height)
            & (rc[..., 1] >= 0)
            & (rc[..., 1] < self.width)
        )

    def cell_centres(self) -> tuple[np.ndarray, np.ndarray]:
        """(rows, cols) arrays of the world x and y of every cell centre."""
        rows, cols = np.mgrid[0 : self.height, 0 : self.width]
        xy = self.cell_to_world(np.stack([rows, cols], axis=-1))
        return xy[..., 0], xy[..., 1]


@dataclass
class OccupancyGrid:
    """Occupancy probabilities (float32 in [0, 1], NaN = unknown) on a grid."""

    info: GridInfo
    data: np.ndarray
    occupied_thresh: float = 0.65
    free_thresh: float = 0.196
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.data = np.asarray(self.data, dtype=np.float32)
        if self.data.shape != self.info.shape:
            raise ValueError(f"data shape {self.data.shape} != grid shape {self.info.shape}")

    @property
    def unknown(self) -> np.ndarray:
        """(rows, cols) bool: cells never observed."""
        return np.isnan(self.data)

    @property
    def occupied(self) -> np.ndarray:
        """(rows, cols) bool: cells at or above the occupied threshold."""
        with np.errstate(invalid="ignore"):
            return self.data >= self.occupied_thresh

    @property
    def free(self) -> np.ndarray:
        """(rows, cols) bool: cells at or below the free threshold."""
        with np.errstate(invalid="ignore"):
            return self.data <= self.free_thresh

    def trinary(self) -> np.ndarray:
        """(rows, cols) float32 view FREE 0 / UNKNOWN 0.5 / OCCUPIED 1, as the network sees it."""
        out = np.full(self.info.shape, UNKNOWN, dtype=np.float32)
        out[self.free] = FREE
        out[self.occupied] = OCCUPIED
        return out

    def classified(self) -> OccupancyGrid:
        """A copy holding only 1 (occupied), 0 (free) and NaN (unknown), with map_server's
        default thresholds: how a map is saved once its own thresholds have been applied."""
        data = np.full(self.info.shape, np.nan, dtype=np.float32)
        data[self.free] = 0.0
        data[self.occupied] = 1.0
        return OccupancyGrid(info=self.info, data=data, meta=dict(self.meta))

    def copy(self) -> OccupancyGrid:
        return OccupancyGrid(
            info=self.info,
            data=self.data.copy(),
            occupied_thresh=self.occupied_thresh,
            free_thresh=self.free_thresh,
            meta=dict(self.meta),
        )


def sample_grid(values: np.ndarray, info: GridInfo, xy: np.ndarray, outside: float) -> np.ndarray:
    """(..., 2) world points -> (...) entries of a (rows, cols) per-cell array at the cells
    they lie in; ``outside`` for points off the grid (in ``values``' dtype)."""
    xy = np.asarray(xy, dtype=np.float64)
    if info.origin_yaw == 0.0 and values.shape == info.shape:
        return sample_grid_xy(values, info, xy[..., 0], xy[..., 1], outside)
    rc = info.world_to_cell(xy.reshape(-1, 2))
    inside = info.in_bounds(rc)
    out = np.full(len(rc), outside, dtype=values.dtype)
    out[inside] = values[rc[inside, 0], rc[inside, 1]]
    return out.reshape(xy.shape[:-1])


def sample_grid_xy(
    values: np.ndarray, info: GridInfo, x: np.ndarray, y: np.ndarray, outside: float
) -> np.ndarray:
    """:func:`sample_grid` for world x and y given apart, (...) each: no (N, 2) packing, and on
    an unrotated grid one floor per axis and, when every point is on the grid (as rollouts
    and paths mostly are), a single gather. The same cells as ``world_to_cell``."""
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if info.origin_yaw != 0.0 or values.shape != info.shape:
        return sample_grid(values, info, np.stack([x, y], axis=-1), outside)
    col = np.floor((x - info.origin_x) / info.resolution).astype(np.int64)
    row = np.floor((y - info.origin_y) / info.resolution).astype(np.int64)
    if (
        row.size
        and row.min() >= 0
        and row.max() < info.height
        and col.min() >= 0
        and col.max() < info.width
    ):
        return values[row, col]
    if values.size == 0:
        return np.full(row.shape, outside, dtype=values.dtype)
    inside = (row >= 0) & (row < info.height) & (col >= 0) & (col < info.width)
    out = values.reshape(-1)[np.where(inside, row * info.width + col, 0)]
    out[~inside] = outside
    return out

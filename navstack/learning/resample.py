"""Nearest-neighbour resampling of trinary maps between map and model resolution (no torch).

A collision network works at the resolution it was trained at (``resolution`` in its
checkpoint). :func:`resample_trinary` brings a map to it, keeping the origin; after
segmentation :func:`resample_back` returns the probabilities to the map's own grid, taking the
max over the model cells inside each map cell (conservative for collisions).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from navstack.errors import MapFormatError
from navstack.grid import GridInfo, OccupancyGrid
from navstack.learning.patches import gather_cells_framed, padded_map, unknown_cells
from navstack.limits import MAX_MAP_CELLS


def _same_resolution(a: float, b: float) -> bool:
    return abs(a - b) <= 1e-9 * max(a, b)


def resampled_info(info: GridInfo, resolution: float, *, source: str | None = None) -> GridInfo:
    """The grid at ``resolution`` with the same origin covering (at least) ``info``'s extent.

    MapFormatError naming ``source`` (the map file) when it would have more than
    MAX_MAP_CELLS cells: checked before anything is allocated."""
    if not (math.isfinite(resolution) and resolution > 0):
        raise ValueError(f"resolution must be > 0, got {resolution!r}")
    scale = info.resolution / resolution
    w, h = info.width * scale, info.height * scale
    if not (math.isfinite(w * h) and w * h <= MAX_MAP_CELLS * (1 + 1e-9)):
        raise MapFormatError(
            f"{source or 'map'}: 'resolution' {info.resolution:g} m resampled to the model's "
            f"{resolution:g} m gives {w:.0f} x {h:.0f} cells, over the limit of "
            f"{MAX_MAP_CELLS} cells"
        )
    width = max(1, math.ceil(w - 1e-9))
    height = max(1, math.ceil(h - 1e-9))
    if width * height > MAX_MAP_CELLS:
        raise MapFormatError(
            f"{source or 'map'}: 'resolution' {info.resolution:g} m resampled to the model's "
            f"{resolution:g} m gives {width} x {height} cells, over the limit of "
            f"{MAX_MAP_CELLS} cells"
        )
    return GridInfo(
        resolution=float(resolution),
        width=width,
        height=height,
        origin_x=info.origin_x,
        origin_y=info.origin_y,
        origin_yaw=info.origin_yaw,
    )


def resample_trinary(
    trinary: np.ndarray, info: GridInfo, resolution: float, *, source: str | None = None
) -> tuple[np.ndarray, GridInfo]:
    """(float32 map, its grid) of a trinary map resampled to ``resolution`` by nearest
    neighbour: each new cell takes the old cell containing its centre (UNKNOWN past the old
    extent). Exact duplication when the old resolution is an integer multiple of the new
    one; a copy when they are the same. MapFormatError naming ``source`` past MAX_MAP_CELLS."""
    new = resampled_info(info, resolution, source=source)
    if _same_resolution(info.resolution, resolution):
        return np.asarray(trinary, dtype=np.float32).copy(), new
    ratio = resolution / info.resolution
    y = (np.arange(new.height) + 0.5) * ratio
    x = (np.arange(new.width) + 0.5) * ratio
    out = gather_cells_framed(padded_map(trinary), x[None, :] + 1.0, y[:, None] + 1.0)
    return out, new


def resample_back(values: np.ndarray, new: GridInfo, info: GridInfo) -> np.ndarray:
    """(new rows, new cols) probabilities on ``new`` -> (rows, cols) on ``info`` (same origin):
    each cell takes the max over the ``new`` cells whose centres fall inside it (conservative
    for collisions), or, where none does, the ``new`` cell containing its centre."""
    v = np.asarray(values, dtype=np.float32)
    if _same_resolution(info.resolution, new.resolution) and v.shape == info.shape:
        return v.copy()
    ratio = new.resolution / info.resolution
    # nearest: the new cell containing each old centre
    ry = np.minimum(((np.arange(info.height) + 0.5) / ratio).astype(np.int64), new.height - 1)
    rx = np.minimum(((np.arange(info.width) + 0.5) / ratio).astype(np.int64), new.width - 1)
    out = v[ry[:, None], rx[None, :]].copy()
    # max over new centres inside each old cell
    oy = ((np.arange(new.height) + 0.5) * ratio).astype(np.int64)
    ox = ((np.arange(new.width) + 0.5) * ratio).astype(np.int64)
    keep_y, keep_x = oy < info.height, ox < info.width
    vv = v[np.ix_(keep_y, keep_x)]
    oyy, oxx = np.meshgrid(oy[keep_y], ox[keep_x], indexing="ij")
    acc = np.full(info.shape, -np.inf, dtype=np.float32)
    np.fmax.at(acc, (oyy.ravel(), oxx.ravel()), vv.ravel())
    hit = np.zeros(info.shape, dtype=bool)
    hit[oyy.ravel(), oxx.ravel()] = True
    out[hit] = acc[hit]
    out[np.isneginf(out)] = np.nan
    return out


def on_model_grid(
    grid: OccupancyGrid,
    model_resolution: float,
    run: Callable[[np.ndarray, GridInfo], np.ndarray],
) -> np.ndarray:
    """``run(trinary, info)`` on the map's trinary view at ``model_resolution``
    (:func:`resample_trinary`), brought back to the map's grid (:func:`resample_back`), NaN
    where the map is unknown: how every runtime segments a map."""
    trinary = grid.trinary()
    work, work_info = resample_trinary(
        trinary, grid.info, model_resolution, source=grid.meta.get("yaml")
    )
    probs = resample_back(run(work, work_info), work_info, grid.info)
    probs[unknown_cells(trinary)] = np.nan
    return probs

"""The few geometric primitives every part of the stack shares: pose, angle wrap, disc cells.

One definition of each, so that the planner, the controller, the layers and the simulator
agree on what a pose is, how an angle wraps and which cells a disc covers.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from navstack.grid import GridInfo

#: A pose ``(x, y, theta)`` in the map frame: metres, metres, radians (DESIGN.md 3).
Pose = tuple[float, float, float]


def wrap_angle(a: Any) -> Any:
    """Angle(s) in radians wrapped into [-pi, pi); floats stay floats, arrays stay arrays."""
    if isinstance(a, np.ndarray):
        return (a + np.pi) % (2.0 * np.pi) - np.pi
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def disc_cells(info: GridInfo, xy: Any, radius: float) -> np.ndarray:
    """(M, 2) [row, col] on-grid cells whose centre lies within ``radius`` m of world ``xy``.

    The cell containing ``xy`` is always included; cells come in row-major order.
    """
    centre = np.asarray(xy, dtype=np.float64).reshape(1, 2)
    reach = math.ceil(radius / info.resolution) + 1
    res = info.resolution
    cx, cy = float(centre[0, 0]), float(centre[0, 1])
    row, col = (cy - info.origin_y) / res, (cx - info.origin_x) / res
    if info.origin_yaw != 0.0 or not (abs(row) < 2.0**52 and abs(col) < 2.0**52):
        return _disc_cells_any(info, centre, radius, reach)
    # An unrotated grid: cell centres are separable, x by column and y by row.
    k = np.arange(-reach, reach + 1)
    rows = math.floor(row) + k
    cols = math.floor(col) + k
    dx = info.origin_x + (cols + 0.5) * res - cx
    dy = info.origin_y + (rows + 0.5) * res - cy
    near = np.hypot(dx[None, :], dy[:, None]) <= radius + 1e-9
    near[reach, reach] = True
    near &= ((rows >= 0) & (rows < info.height))[:, None] & ((cols >= 0) & (cols < info.width))
    i, j = np.nonzero(near)
    return np.stack([rows[i], cols[j]], axis=-1)


def _disc_cells_any(info: GridInfo, centre: np.ndarray, radius: float, reach: int) -> np.ndarray:
    """:func:`disc_cells` on any grid (rotated too) for the (1, 2) world point ``centre``."""
    c = info.world_to_cell(centre)[0]
    dr, dc = np.mgrid[-reach : reach + 1, -reach : reach + 1]
    rc = np.stack([c[0] + dr.ravel(), c[1] + dc.ravel()], axis=-1)
    near = np.hypot(*(info.cell_to_world(rc) - centre).T) <= radius + 1e-9
    near |= (dr.ravel() == 0) & (dc.ravel() == 0)
    rc = rc[near]
    return rc[info.in_bounds(rc)]


__all__ = ["Pose", "disc_cells", "wrap_angle"]

"""Ground-truth collision maps: which cells the robot would hit, found by a wavefront.

A cell is an obstacle when its area intersects a robot-collidable part. Collisions happen only
at object borders, so a wavefront from the reachable free space labels (DESIGN.md 4): obstacle
cells touching reachable free space COLLISION, reachable free cells FREE, and everything else
(object interiors, space the robot can never get to) IGNORE, left out of evaluation.
"""

from __future__ import annotations

import numpy as np
import scipy.ndimage as ndi

from navstack.grid import GridInfo, OccupancyGrid
from sims.geometry import rasterize
from sims.robot import RobotSpec
from sims.world import World

FREE = 0
COLLISION = 1
IGNORE = -1

_EIGHT = np.ones((3, 3), dtype=bool)


def world_grid(world: World, resolution: float = 0.05, margin: float = 0.5) -> GridInfo:
    """The map grid of a world: its extent plus ``margin`` metres on every side."""
    w = int(np.ceil((world.width + 2 * margin) / resolution - 1e-9))
    h = int(np.ceil((world.height + 2 * margin) / resolution - 1e-9))
    return GridInfo(resolution, w, h, -margin, -margin, 0.0)


def obstacle_cells(world: World, info: GridInfo, robot: RobotSpec = RobotSpec()) -> np.ndarray:
    """(rows, cols) bool: cells whose area intersects a part the robot body can hit."""
    parts = [p for p in world.parts() if p.robot_collidable(robot.body_z_min, robot.body_z_max)]
    return rasterize(parts, info)


def reachable_from(
    info: GridInfo,
    obstacles: np.ndarray,
    point: tuple[float, float],
    radius: float,
    *,
    clearance: float = 0.0,
) -> np.ndarray:
    """(rows, cols) bool: cells the centre of a round robot of ``radius`` can reach from the
    world point ``point``, keeping ``clearance`` metres beyond its radius from every obstacle
    cell; all False when the point is off the grid or too close to an obstacle."""
    distance = ndi.distance_transform_edt(~obstacles) * info.resolution
    cfree = distance > radius + clearance
    labels, _ = ndi.label(cfree, structure=_EIGHT)
    r, c = info.world_to_cell(np.array([point]))[0]
    if not info.in_bounds(np.array([r, c])) or labels[r, c] == 0:
        return np.zeros(info.shape, dtype=bool)
    return labels == labels[r, c]


def reachable_free(
    world: World,
    info: GridInfo,
    obstacles: np.ndarray,
    robot: RobotSpec = RobotSpec(),
    *,
    clearance: float = 0.0,
) -> np.ndarray:
    """(rows, cols) bool: cells the robot centre can reach from the world's free point,
    keeping ``clearance`` metres beyond its radius from every obstacle."""
    return reachable_from(info, obstacles, world.free_point, robot.radius, clearance=clearance)


def wavefront_labels(obstacles: np.ndarray, seeds: np.ndarray) -> np.ndarray:
    """(rows, cols) int8 labels by the wavefront rule from an obstacle mask and seed cells:
    every obstacle-free cell 8-connected to a seed is FREE, the obstacle cells touching that
    free space (8-connected) are COLLISION, everything else is IGNORE."""
    labels, _ = ndi.label(~obstacles, structure=_EIGHT)
    ids = np.unique(labels[seeds])
    ids = ids[ids > 0]
    free = np.isin(labels, ids)
    border = obstacles & ndi.binary_dilation(free, structure=_EIGHT)
    out = np.full(obstacles.shape, IGNORE, dtype=np.int8)
    out[free] = FREE
    out[border] = COLLISION
    return out


def collision_labels(world: World, info: GridInfo, robot: RobotSpec = RobotSpec()) -> np.ndarray:
    """(rows, cols) int8 labels COLLISION 1 / FREE 0 / IGNORE -1 by the wavefront rule."""
    obstacles = obstacle_cells(world, info, robot)
    return wavefront_labels(obstacles, reachable_free(world, info, obstacles, robot))


def labels_to_grid(labels: np.ndarray, info: GridInfo) -> OccupancyGrid:
    """Labels as a ROS-savable map: COLLISION occupied, FREE free, IGNORE unknown."""
    data = np.full(info.shape, np.nan, dtype=np.float32)
    data[labels == FREE] = 0.0
    data[labels == COLLISION] = 1.0
    return OccupancyGrid(info=info, data=data, meta={"kind": "ground_truth_collision"})


def grid_to_labels(grid: OccupancyGrid) -> np.ndarray:
    """Inverse of :func:`labels_to_grid` for a loaded collision map."""
    out = np.full(grid.info.shape, IGNORE, dtype=np.int8)
    out[grid.free] = FREE
    out[grid.occupied] = COLLISION
    return out

"""Occupancy maps from simulated exploration, integrated with the counting model.

The robot visits poses spread over the free space it can reach, takes laser scans there, and
each cell keeps two counts: how often a beam ended in it (hits) and how often a beam passed
through it (misses). The maximum-likelihood occupancy is ``hits / (hits + misses)``; a cell no
beam ever touched stays unknown (NaN). This is the map a 2D-laser robot really has: it shows
a table's legs but not its top.

Two choices follow real mappers. The last ``miss_margin`` metres before a return are not
counted as misses: with range noise they are as likely to be the obstacle's own cell (the
inverse sensor model's obstacle band). And the hit ratio is classified as in Karto/slam_toolbox,
whose counting-model maps call a cell occupied above a low hit ratio: a 4 cm leg in a 5 cm cell
stops only about half the beams that cross its cell, so the map-server threshold of 0.65 would
erase every leg. The grid keeps the ratios; its thresholds say how to read them.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np

from navstack.grid import GridInfo, OccupancyGrid

ScanFn = Callable[[tuple[float, float, float]], tuple[np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class ExplorationParams:
    """How densely the exploration sweep covers the free space."""

    spacing: float = 0.5
    jitter: float = 0.15
    headings: int = 2
    batch: int = 16
    miss_margin: float = 0.03
    occupied_thresh: float = 0.25
    free_thresh: float = 0.1


class CountingMap:
    """Hit and miss counts per cell; the counting model of occupancy mapping."""

    def __init__(self, info: GridInfo, *, miss_margin: float = 0.0) -> None:
        self.info = info
        self.miss_margin = float(miss_margin)
        n = info.width * info.height
        self.hits = np.zeros(n, dtype=np.int64)
        self.misses = np.zeros(n, dtype=np.int64)

    def integrate(
        self,
        poses: np.ndarray,
        angles: np.ndarray,
        ranges: np.ndarray,
        range_max: float,
    ) -> None:
        """Add scans: poses (S, 3), beam angles (B,) from the heading, ranges (S, B).

        A finite range is a hit in its end cell and a miss in every cell before it; an
        infinite range (no return) is a miss along the whole beam up to ``range_max``.
        """
        info = self.info
        poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
        ranges = np.asarray(ranges, dtype=np.float64).reshape(len(poses), -1)
        hit = np.isfinite(ranges)
        length = np.where(hit, ranges, range_max)
        if length.size == 0:
            return
        a = poses[:, 2:3] + np.asarray(angles)[None, :]
        dx, dy = np.cos(a).ravel(), np.sin(a).ravel()
        ox = np.repeat(poses[:, 0], ranges.shape[1])
        oy = np.repeat(poses[:, 1], ranges.shape[1])
        length, hit = length.ravel(), hit.ravel()
        # End cells of the beams that returned: one hit each.
        end = self._flat_cells(ox + dx * length, oy + dy * length)
        end = np.where(hit, end, -2)
        hits = end[end >= 0]
        # Samples every half cell before the end point (less the noise band for returns).
        # A straight beam visits each cell in one run, so a cell differing from the previous
        # sample's is a new visit: no sort needed to count each cell once per beam.
        step = info.resolution / 2.0
        free_len = np.where(hit, length - self.miss_margin, length)
        n_steps = int(np.ceil(free_len.max() / step)) + 1
        t = (np.arange(n_steps, dtype=np.float64) * step)[None, :]
        cells = self._flat_cells(ox[:, None] + dx[:, None] * t, oy[:, None] + dy[:, None] * t)
        valid = t < free_len[:, None]
        new_visit = np.ones_like(valid)
        new_visit[:, 1:] = cells[:, 1:] != cells[:, :-1]
        keep = valid & new_visit & (cells >= 0) & (cells != end[:, None])
        ncell = info.width * info.height
        self.hits += np.bincount(hits, minlength=ncell)
        self.misses += np.bincount(cells[keep], minlength=ncell)

    def _flat_cells(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Flat cell indices of points, -1 for points off the grid."""
        info = self.info
        mx, my = x - info.origin_x, y - info.origin_y
        if info.origin_yaw != 0.0:
            c, s = np.cos(info.origin_yaw), np.sin(info.origin_yaw)
            mx, my = c * mx + s * my, -s * mx + c * my
        col = np.floor(mx / info.resolution).astype(np.int64)
        row = np.floor(my / info.resolution).astype(np.int64)
        ok = (col >= 0) & (col < info.width) & (row >= 0) & (row < info.height)
        return np.where(ok, row * info.width + col, -1)

    def occupancy(
        self, *, occupied_thresh: float = 0.25, free_thresh: float = 0.1
    ) -> OccupancyGrid:
        """Maximum-likelihood occupancy grid; cells never observed are NaN (unknown)."""
        total = self.hits + self.misses
        with np.errstate(invalid="ignore", divide="ignore"):
            p = np.where(total > 0, self.hits / np.maximum(total, 1), np.nan)
        return OccupancyGrid(
            info=self.info,
            data=p.reshape(self.info.shape).astype(np.float32),
            occupied_thresh=occupied_thresh,
            free_thresh=free_thresh,
            meta={"kind": "counting_model"},
        )


def exploration_poses(
    reachable: np.ndarray,
    info: GridInfo,
    rng: np.random.Generator,
    params: ExplorationParams = ExplorationParams(),
) -> np.ndarray:
    """(P, 3) poses on a jittered lattice over the reachable cells, random headings."""
    gx = np.arange(
        info.origin_x + params.spacing / 2, info.origin_x + info.size_m[0], params.spacing
    )
    gy = np.arange(
        info.origin_y + params.spacing / 2, info.origin_y + info.size_m[1], params.spacing
    )
    xx, yy = np.meshgrid(gx, gy)
    pts = np.stack([xx.ravel(), yy.ravel()], axis=1)
    pts = pts + rng.uniform(-params.jitter, params.jitter, pts.shape)
    rc = info.world_to_cell(pts)
    ok = info.in_bounds(rc)
    ok[ok] = reachable[rc[ok, 0], rc[ok, 1]]
    pts = pts[ok]
    base = rng.uniform(0, 2 * np.pi, len(pts))
    k = np.arange(params.headings)
    heads = base[:, None] + k[None, :] * (2 * np.pi / params.headings)
    poses = np.concatenate([np.repeat(pts, params.headings, axis=0), heads.reshape(-1, 1)], axis=1)
    return poses


def build_map(
    info: GridInfo,
    poses: Iterable[tuple[float, float, float]] | np.ndarray,
    scan: ScanFn,
    *,
    range_max: float,
    params: ExplorationParams = ExplorationParams(),
) -> OccupancyGrid:
    """Counting-model occupancy grid from scans taken at ``poses`` by ``scan(pose)``."""
    cmap = CountingMap(info, miss_margin=params.miss_margin)
    batch = params.batch
    poses = np.asarray(list(poses) if not isinstance(poses, np.ndarray) else poses)
    for i in range(0, len(poses), batch):
        chunk = poses[i : i + batch]
        angles, rows = None, []
        for pose in chunk:
            angles, r = scan(tuple(pose))
            rows.append(r)
        cmap.integrate(chunk, angles, np.stack(rows), range_max)
    return cmap.occupancy(occupied_thresh=params.occupied_thresh, free_thresh=params.free_thresh)


def explore_world(
    world,
    *,
    seed: int = 0,
    resolution: float = 0.05,
    robot=None,
    params: ExplorationParams = ExplorationParams(),
) -> OccupancyGrid:
    """The occupancy map a 2D-laser robot builds by sweeping the free space it can reach."""
    from sims.ground_truth import obstacle_cells, reachable_free, world_grid
    from sims.laser import Laser
    from sims.physics import Simulator
    from sims.robot import RobotSpec

    robot = robot or RobotSpec()
    info = world_grid(world, resolution)
    pose_rng, noise_rng = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(2))
    reachable = reachable_free(world, info, obstacle_cells(world, info, robot), robot)
    poses = exploration_poses(reachable, info, pose_rng, params)
    sim = Simulator(world=world, robot=robot)
    laser = Laser(spec=robot.laser, rng=noise_rng)

    def scan(pose):
        s = laser.scan(sim.space, pose)
        return s.angles, s.ranges

    grid = build_map(info, poses, scan, range_max=robot.laser.range_max, params=params)
    grid.meta.update({"world": world.name, "exploration_poses": len(poses), "seed": int(seed)})
    return grid

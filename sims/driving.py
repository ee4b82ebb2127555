"""Teleport-and-drive labelling of one world (paper IV-A, DESIGN.md 6).

Teleport the robot to a random collision-free pose in the reachable free space (uniform over
the reachable cells, random heading) and drive straight ahead at full speed until it bumps
into something. The bump is a collision example at the impact point, oriented into the
obstacle; every ``sample_period`` seconds of collision-free driving give the two free examples
of ``navstack.experience.free_points`` with the robot's heading. A drive that has not bumped
after ``time_cap`` seconds ends there and the robot is teleported again.

Straight-line driving is computed exactly instead of stepped: the robot disc swept along the
heading first touches the robot-collidable geometry where pymunk's fat segment query
``space.segment_query_first(start, end, radius, filter)`` says, which gives the impact point
and normal at once. Timing follows the simulator's speed profile (accelerate at ``max_acc``
from rest, then cruise at ``max_v``). ``tests/sims/test_driving.py`` checks impact points
and poses against ``sims.physics.Simulator``. Writing datasets over many worlds is
``sims.collection``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from navstack.errors import ConfigError, FieldError, NavstackError
from navstack.experience import FREE_SAMPLE_PERIOD, free_points
from sims.mapping import ExplorationParams
from sims.physics import COLLISION_QUERY_FILTER, Simulator
from sims.robot import RobotSpec
from sims.world import World


@dataclass(frozen=True, kw_only=True)
class CollectionParams:
    """How examples are collected and how the worlds are mapped."""

    sample_period: float = FREE_SAMPLE_PERIOD  # s of free driving between pairs of free examples
    time_cap: float = 20.0  # s of driving without a bump before teleporting again
    start_margin: float = 0.01  # m of clearance around the footprint at teleport poses
    resolution: float = 0.05  # m per map cell
    #: Harder free examples, beyond the paper's labels (0 = the paper's alone). Per bump:
    #: the impact point as it was ``approach_range`` metres earlier on the drive, oriented like
    #: the bump: the obstacle just ahead, not yet touched.
    approach_free: int = 0
    approach_range: tuple[float, float] = (0.02, 0.3)
    #: Per sample period: points on the front half of the robot's shell, oriented outwards
    #: (as a bump at that point would be), kept when at least ``shell_clearance`` metres clear
    #: of every obstacle: drives that graze furniture without touching it.
    shell_free: int = 0
    shell_clearance: float = 0.01
    exploration: ExplorationParams = field(default_factory=ExplorationParams)
    robot: RobotSpec = field(default_factory=RobotSpec)

    def __post_init__(self) -> None:
        for key in ("sample_period", "time_cap", "resolution"):
            v = getattr(self, key)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise FieldError(key, f"must be a positive number, got {v!r}")
        if not self.start_margin >= 0:
            raise FieldError("start_margin", f"must be >= 0, got {self.start_margin!r}")
        for key in ("approach_free", "shell_free"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise FieldError(key, f"must be an int >= 0, got {v!r}")
        lo, hi = self.approach_range
        if not (0 < lo <= hi and math.isfinite(hi)):
            raise FieldError("approach_range", f"must be 0 < lo <= hi, got {(lo, hi)!r}")
        if not (math.isfinite(self.shell_clearance) and self.shell_clearance >= 0):
            raise FieldError("shell_clearance", f"must be >= 0, got {self.shell_clearance!r}")
        if not (self.robot.max_v > 0 and self.robot.max_acc > 0):
            raise ConfigError("collect: robot max_v and max_acc must be > 0")

    def to_dict(self) -> dict:
        """JSON-able parameters, as recorded in the manifest."""
        return dataclasses.asdict(self)


def distance_at(t: np.ndarray | float, v: float, a: float) -> np.ndarray | float:
    """Distance driven after ``t`` s from rest: accelerate at ``a`` to ``v``, then cruise."""
    t_ramp = v / a
    t = np.asarray(t, dtype=np.float64)
    s = np.where(t < t_ramp, 0.5 * a * t * t, 0.5 * v * t_ramp + v * (t - t_ramp))
    return float(s) if s.ndim == 0 else s


def time_at(s: float, v: float, a: float) -> float:
    """Time from rest to cover ``s`` m under the profile of :func:`distance_at`."""
    s_ramp = 0.5 * v * v / a
    if s < s_ramp:
        return math.sqrt(2.0 * s / a)
    return v / a + (s - s_ramp) / v


@dataclass(frozen=True)
class Contact:
    """Where a straight drive first touches a robot-collidable part.

    ``distance`` is how far the centre travelled; ``point`` lies on the robot's shell and
    ``direction`` is the unit vector from the centre into the obstacle, as in ``BumpEvent``.
    """

    distance: float
    point: tuple[float, float]
    direction: tuple[float, float]
    part: str


class StraightDriver:
    """Exact straight-line drives in a simulator's space by swept-circle casts."""

    def __init__(self, sim: Simulator) -> None:
        self.sim = sim
        self.radius = sim.robot.radius
        self._part_of = {shape: part.name for shape, part in sim._part_of.items()}

    def clearance(self, x: float, y: float, limit: float) -> float:
        """Distance (m) from (x, y) to the nearest robot-collidable part, up to ``limit``
        (``limit`` when none is nearer; negative inside a part)."""
        hit = self.sim.space.point_query_nearest((x, y), limit, COLLISION_QUERY_FILTER)
        return limit if hit is None else float(hit.distance)

    def cast(self, x: float, y: float, theta: float, max_distance: float) -> Contact | None:
        """First contact of the robot disc driven from (x, y) along ``theta``, or None."""
        c, s = math.cos(theta), math.sin(theta)
        end = (x + c * max_distance, y + s * max_distance)
        hit = self.sim.space.segment_query_first((x, y), end, self.radius, COLLISION_QUERY_FILTER)
        if hit is None:
            return None
        # hit.point is on the obstacle surface, hit.normal points out of it towards the disc.
        nx, ny = -hit.normal.x, -hit.normal.y
        d = hit.alpha * max_distance
        cx, cy = x + c * d, y + s * d
        return Contact(
            distance=float(d),
            point=(float(cx + self.radius * nx), float(cy + self.radius * ny)),
            direction=(float(nx), float(ny)),
            part=self._part_of.get(hit.shape, "?"),
        )


@dataclass
class WorldExamples:
    """Examples of one world: (N, 3) poses, (N,) labels, and what it took to get them."""

    poses: np.ndarray
    labels: np.ndarray
    drives: int
    timeouts: int
    driving_time: float


def _start_cells(world: World, params: CollectionParams):
    from sims.ground_truth import obstacle_cells, reachable_free, world_grid

    info = world_grid(world, params.resolution)
    reach = reachable_free(world, info, obstacle_cells(world, info, params.robot), params.robot)
    return info, np.argwhere(reach)


def collect_world(
    world: World,
    examples: int,
    rng: np.random.Generator,
    params: CollectionParams = CollectionParams(),
) -> WorldExamples:
    """Teleport and drive in ``world`` until ``examples`` examples are labelled.

    Examples come in drive order: each drive's free pairs (front point, footprint point, then
    any ``shell_free`` grazing points) at 1, 2, ... sample periods, then any ``approach_free``
    examples and its bump. The last drive is cut to give exactly ``examples``.
    """
    robot = params.robot
    sim = Simulator(world=world, robot=robot)
    driver = StraightDriver(sim)
    info, cells = _start_cells(world, params)
    if examples > 0 and len(cells) == 0:
        raise NavstackError(f"world {world.name}: no reachable free space to teleport to")
    v, a, r = robot.max_v, robot.max_acc, robot.radius
    cap_distance = distance_at(params.time_cap, v, a)
    res = info.resolution
    poses: list[tuple[float, float, float]] = []
    labels: list[int] = []
    drives = timeouts = 0
    driving = 0.0
    while len(labels) < examples:
        for _attempt in range(1000):
            row, col = cells[int(rng.integers(len(cells)))]
            x, y = info.cell_to_world(np.array([row, col], dtype=np.float64))
            x += float(rng.uniform(-res / 2, res / 2))
            y += float(rng.uniform(-res / 2, res / 2))
            theta = float(rng.uniform(-math.pi, math.pi))
            if not sim.pose_collides(x, y, theta, margin=params.start_margin):
                break
        else:
            raise NavstackError(f"world {world.name}: found no collision-free teleport pose")
        contact = driver.cast(x, y, theta, cap_distance)
        t_end = params.time_cap if contact is None else time_at(contact.distance, v, a)
        drives += 1
        timeouts += contact is None
        driving += min(t_end, params.time_cap)
        c, s = math.cos(theta), math.sin(theta)
        k = 1
        while k * params.sample_period < t_end or (
            contact is None and k * params.sample_period <= params.time_cap
        ):
            d = distance_at(k * params.sample_period, v, a)
            front, inside = free_points(x + c * d, y + s * d, theta, r, rng)
            poses += [(*front, theta), (*inside, theta)]
            labels += [0, 0]
            for _ in range(params.shell_free):
                phi = theta + float(rng.uniform(-math.pi / 2, math.pi / 2))
                px, py = x + c * d + r * math.cos(phi), y + s * d + r * math.sin(phi)
                if driver.clearance(px, py, params.shell_clearance) >= params.shell_clearance:
                    poses.append((px, py, phi))
                    labels.append(0)
            k += 1
        if contact is not None:
            px, py = contact.point
            bump_theta = math.atan2(contact.direction[1], contact.direction[0])
            lo, hi = params.approach_range
            for _ in range(params.approach_free):
                back = float(rng.uniform(lo, hi))
                if back < contact.distance:  # the robot was there on this drive
                    poses.append((px - c * back, py - s * back, bump_theta))
                    labels.append(0)
            poses.append((px, py, bump_theta))
            labels.append(1)
    return WorldExamples(
        poses=np.asarray(poses[:examples], dtype=np.float64).reshape(-1, 3),
        labels=np.asarray(labels[:examples], dtype=np.int64),
        drives=drives,
        timeouts=timeouts,
        driving_time=driving,
    )

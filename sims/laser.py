"""A horizontal 2D laser rangefinder that sees only the laser-visible parts of a world.

Conventions (REP 117, like ``sensor_msgs/LaserScan``): beam ``k`` points at
``angle_min + k * angle_increment`` relative to the robot's heading, from ``-fov / 2`` to
``+fov / 2``. A beam that hits nothing within ``range_max`` reads ``+inf`` and is never given a
fake range; ``hit`` marks the beams that returned. Hit ranges get Gaussian noise
(``noise_std``) and are clipped to ``[range_min, range_max]``. The laser sits at the robot's
centre; if that point lies inside a visible part (a robot teleported into furniture) every
beam hits at range 0, i.e. reads ``range_min``.

Two ray casters give the same ranges: a vectorised numpy one (default) over the visible edges
and circles, snapshotted once per pymunk space, and pymunk's ``segment_query_first`` in a
Python loop (the reference, kept for tests and benchmarks). Both ignore the robot's own shape
and every shape without the ``LASER_VISIBLE`` category (glass, table tops). They agree to
~1e-11 m except on measure-zero ties: a beam passing exactly through a corner, or running
exactly along an edge's line, counts as a hit at the corner for the numpy caster, while
pymunk's rounding may let it pass.
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass
from typing import Literal

import numpy as np
import pymunk

from navstack.geometry import Pose, wrap_angle
from sims.physics import LASER_QUERY_FILTER, LASER_VISIBLE, Simulator
from sims.robot import LaserSpec

Method = Literal["numpy", "pymunk"]

_TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class Scan:
    """One laser scan: (N,) beam angles relative to the heading and their ranges.

    ``ranges`` is float32 metres, ``+inf`` where ``hit`` is False (no return within
    ``range_max``); ``pose`` is the laser's (x, y, theta) in the world frame.
    """

    angles: np.ndarray
    ranges: np.ndarray
    hit: np.ndarray
    range_min: float
    range_max: float
    pose: Pose

    @property
    def angle_min(self) -> float:
        return float(self.angles[0])

    @property
    def angle_increment(self) -> float:
        return float(self.angles[1] - self.angles[0]) if len(self.angles) > 1 else 0.0

    def hit_points(self) -> np.ndarray:
        """(M, 2) world-frame [x, y] end points of the beams that hit something."""
        x, y, th = self.pose
        a = th + self.angles[self.hit]
        r = self.ranges[self.hit].astype(np.float64)
        return np.stack([x + r * np.cos(a), y + r * np.sin(a)], axis=1)


@dataclass(frozen=True)
class LaserGeometry:
    """Laser-visible geometry as arrays: (E, 4) edges [ax, ay, bx, by] of convex polygons,
    counter-clockwise, with (P + 1,) offsets of each polygon's first edge, and (C, 3) circles
    [cx, cy, r]."""

    edges: np.ndarray
    poly_start: np.ndarray
    circles: np.ndarray

    @classmethod
    def from_polygons(
        cls, polygons: list[np.ndarray], circles: list[tuple[float, float, float]]
    ) -> LaserGeometry:
        """Geometry from (K, 2) convex vertex arrays (any winding) and (cx, cy, r) circles."""
        edges = []
        starts = [0]
        for pts in polygons:
            pts = np.asarray(pts, dtype=np.float64)
            x, y = pts[:, 0], pts[:, 1]
            area2 = float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))
            if area2 == 0.0 or len(pts) < 3:
                continue  # degenerate: pymunk would not report hits on it either
            if area2 < 0.0:
                pts = pts[::-1]
            edges.append(np.concatenate([pts, np.roll(pts, -1, axis=0)], axis=1))
            starts.append(starts[-1] + len(pts))
        e = np.concatenate(edges) if edges else np.zeros((0, 4))
        c = np.asarray(circles, dtype=np.float64).reshape(-1, 3)
        return cls(edges=e, poly_start=np.asarray(starts, dtype=np.intp), circles=c)

    @classmethod
    def from_space(cls, space: pymunk.Space) -> LaserGeometry:
        """The static shapes of ``space`` whose filter carries ``LASER_VISIBLE``."""
        polys: list[np.ndarray] = []
        circles: list[tuple[float, float, float]] = []
        for shape in space.shapes:
            if shape.body.body_type != pymunk.Body.STATIC:
                continue
            if not shape.filter.categories & LASER_VISIBLE:
                continue
            if isinstance(shape, pymunk.Circle):
                p = shape.body.local_to_world(shape.offset)
                circles.append((float(p.x), float(p.y), float(shape.radius)))
            elif isinstance(shape, pymunk.Poly):
                body = shape.body
                polys.append(
                    np.array([tuple(body.local_to_world(v)) for v in shape.get_vertices()])
                )
        return cls.from_polygons(polys, circles)


def beam_angles(spec: LaserSpec) -> np.ndarray:
    """(N,) beam angles relative to the heading, ``-fov / 2`` upwards in ``angle_step``."""
    return -0.5 * spec.fov + spec.angle_step * np.arange(spec.num_beams, dtype=np.float64)


def _index_ranges(
    lo: np.ndarray, span: np.ndarray, angle_min: float, inc: float, n: int
) -> tuple[np.ndarray, np.ndarray]:
    """For angular intervals [lo, lo + span] (relative, lo in [-pi, pi)), the (item, beam)
    pairs of every beam within one beam of the interval, wrapping once around 2 pi."""
    items, beams = [], []
    for shift in (0.0, -_TWO_PI):
        k0 = np.floor((lo + shift - angle_min) / inc).astype(np.intp)
        k1 = np.ceil((lo + shift + span - angle_min) / inc).astype(np.intp)
        k0 = np.maximum(k0, 0)
        k1 = np.minimum(k1, n - 1)
        cnt = np.maximum(k1 - k0 + 1, 0)
        total = int(cnt.sum())
        if total == 0:
            continue
        idx = np.repeat(np.arange(len(lo)), cnt)
        first = np.cumsum(cnt) - cnt
        items.append(idx)
        beams.append(k0[idx] + (np.arange(total) - first[idx]))
    if not items:
        empty = np.zeros(0, dtype=np.intp)
        return empty, empty
    return np.concatenate(items), np.concatenate(beams)


def cast_numpy(geom: LaserGeometry, pose: Pose, angles: np.ndarray, range_max: float) -> np.ndarray:
    """(N,) exact distances along beams at ``angles`` (relative to pose's heading) to the first
    visible geometry, ``inf`` where none lies within ``range_max``."""
    ox, oy, th = (float(v) for v in pose)
    n = len(angles)
    out = np.full(n, np.inf)
    if n == 0:
        return out
    angle_min = float(angles[0])
    inc = float(angles[1] - angles[0]) if n > 1 else 1.0
    ts: list[np.ndarray] = []
    bs: list[np.ndarray] = []

    e = geom.edges
    if len(e):
        ax, ay, bx, by = e[:, 0] - ox, e[:, 1] - oy, e[:, 2] - ox, e[:, 3] - oy
        ex, ey = bx - ax, by - ay
        side = ex * ay - ey * ax  # = -cross(b - a, o - a) > 0: origin outside the edge's line
        inside = np.maximum.reduceat(side, geom.poly_start[:-1]) <= 0.0
        if inside.any():
            out[:] = 0.0
            return out
        # Front-facing edges whose nearest point may lie within range.
        mx, my = 0.5 * (ax + bx), 0.5 * (ay + by)
        keep = (side > 0.0) & (np.hypot(mx, my) - 0.5 * np.hypot(ex, ey) <= range_max)
        if keep.any():
            ax, ay, bx, by, ex, ey = ax[keep], ay[keep], bx[keep], by[keep], ex[keep], ey[keep]
            ang_a = np.arctan2(ay, ax) - th
            ang_b = np.arctan2(by, bx) - th
            lo = wrap_angle(ang_b)  # seen from outside, b -> a is CCW
            span = (ang_a - ang_b) % _TWO_PI
            ei, bi = _index_ranges(lo, span, angle_min, inc, n)
            if len(ei):
                phi = th + angles[bi]
                dx, dy = np.cos(phi), np.sin(phi)
                exi, eyi, axi, ayi = ex[ei], ey[ei], ax[ei], ay[ei]
                den = dx * eyi - dy * exi
                with np.errstate(divide="ignore", invalid="ignore"):
                    t = (axi * eyi - ayi * exi) / den
                    u = (axi * dy - ayi * dx) / den
                ok = (den != 0.0) & (u >= -1e-12) & (u <= 1.0 + 1e-12) & (t >= 0.0)
                ts.append(t[ok])
                bs.append(bi[ok])

    c = geom.circles
    if len(c):
        cx, cy, r = c[:, 0] - ox, c[:, 1] - oy, c[:, 2]
        d = np.hypot(cx, cy)
        if (d <= r).any():
            out[:] = 0.0
            return out
        keep = d - r <= range_max
        if keep.any():
            cx, cy, r, d = cx[keep], cy[keep], r[keep], d[keep]
            half = np.arcsin(r / d)
            lo = wrap_angle(np.arctan2(cy, cx) - th - half)
            ci, bi = _index_ranges(lo, 2.0 * half, angle_min, inc, n)
            if len(ci):
                phi = th + angles[bi]
                dx, dy = np.cos(phi), np.sin(phi)
                cxi, cyi, ri = cx[ci], cy[ci], r[ci]
                tp = cxi * dx + cyi * dy
                disc = ri * ri - (cxi * cxi + cyi * cyi - tp * tp)
                ok = (disc >= 0.0) & (tp > 0.0)
                t = tp[ok] - np.sqrt(disc[ok])
                ts.append(t)
                bs.append(bi[ok])

    if ts:
        t = np.concatenate(ts)
        b = np.concatenate(bs)
        sel = t <= range_max
        np.minimum.at(out, b[sel], t[sel])
    return out


def cast_pymunk(
    space: pymunk.Space, pose: Pose, angles: np.ndarray, range_max: float
) -> np.ndarray:
    """(N,) like ``cast_numpy`` but with pymunk's ``segment_query_first``, one beam at a time."""
    ox, oy, th = (float(v) for v in pose)
    out = np.full(len(angles), np.inf)
    query = space.segment_query_first
    for k, a in enumerate(angles):
        phi = th + float(a)
        end = (ox + range_max * math.cos(phi), oy + range_max * math.sin(phi))
        info = query((ox, oy), end, 0.0, LASER_QUERY_FILTER)
        if info is not None:
            out[k] = info.alpha * range_max
    return out


class Laser:
    """A noisy 2D laser rangefinder (``LaserSpec``) that scans a ``Simulator`` or a space.

    ``rng`` drives the range noise only. Static laser-visible geometry is read once per pymunk
    space and cached (the world's static parts do not change after the simulator is built).
    """

    def __init__(
        self, *, spec: LaserSpec, rng: np.random.Generator, method: Method = "numpy"
    ) -> None:
        if method not in ("numpy", "pymunk"):
            raise ValueError(f"Laser method must be 'numpy' or 'pymunk', got {method!r}")
        self.spec = spec
        self.rng = rng
        self.method: Method = method
        self.angles = beam_angles(spec)
        self._geom: weakref.WeakKeyDictionary[pymunk.Space, LaserGeometry] = (
            weakref.WeakKeyDictionary()
        )

    def geometry(self, space: pymunk.Space) -> LaserGeometry:
        """The cached numpy geometry of ``space``'s laser-visible static shapes."""
        g = self._geom.get(space)
        if g is None:
            g = LaserGeometry.from_space(space)
            self._geom[space] = g
        return g

    def exact_ranges(self, source: Simulator | pymunk.Space, pose: Pose) -> np.ndarray:
        """(N,) noise-free float64 ranges from ``pose``, ``inf`` for no return."""
        space = source.space if isinstance(source, Simulator) else source
        if self.method == "pymunk":
            return cast_pymunk(space, pose, self.angles, self.spec.range_max)
        return cast_numpy(self.geometry(space), pose, self.angles, self.spec.range_max)

    def scan(self, source: Simulator | pymunk.Space, pose: Pose | None = None) -> Scan:
        """One noisy scan from ``pose`` (default: the simulator's robot pose)."""
        if pose is None:
            if not isinstance(source, Simulator):
                raise ValueError("Laser.scan needs a pose when given a bare pymunk.Space")
            pose = source.pose
        pose = (float(pose[0]), float(pose[1]), float(pose[2]))
        spec = self.spec
        r = self.exact_ranges(source, pose)
        hit = np.isfinite(r)
        if spec.noise_std > 0.0:
            r = r + self.rng.normal(0.0, spec.noise_std, size=r.shape)  # every beam: stable stream
        r = np.where(hit, np.clip(r, spec.range_min, spec.range_max), np.inf)
        return Scan(
            angles=self.angles.copy(),
            ranges=r.astype(np.float32),
            hit=hit,
            range_min=float(spec.range_min),
            range_max=float(spec.range_max),
            pose=pose,
        )

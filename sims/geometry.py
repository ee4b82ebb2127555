"""Parts of obstacles: a convex 2D shape with a height range, and how sensors see it.

A part is a convex polygon (vertices counter-clockwise, world frame) or a circle, with the
height range ``[z_min, z_max]`` it occupies and whether it is transparent (glass). Non-convex
shapes (L-shaped desks) are built from several convex parts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from navstack.grid import GridInfo

ShapeKind = Literal["polygon", "circle"]


@dataclass(frozen=True)
class Part:
    """One rigid piece of an obstacle: a convex polygon or a circle over a height range."""

    name: str
    kind: ShapeKind
    points: tuple[tuple[float, float], ...]
    z_min: float
    z_max: float
    radius: float = 0.0
    transparent: bool = False

    def laser_visible(self, laser_height: float) -> bool:
        """True when a horizontal laser at ``laser_height`` sees this part."""
        return (not self.transparent) and self.z_min <= laser_height <= self.z_max

    def robot_collidable(self, body_z_min: float, body_z_max: float) -> bool:
        """True when the robot body's height range overlaps this part."""
        return self.z_min <= body_z_max and self.z_max >= body_z_min

    @property
    def centre(self) -> tuple[float, float]:
        pts = np.asarray(self.points)
        return (float(pts[:, 0].mean()), float(pts[:, 1].mean()))

    def vertices(self, circle_segments: int = 16) -> np.ndarray:
        """(K, 2) outline of the part, circles approximated by a regular polygon."""
        if self.kind == "polygon":
            return np.asarray(self.points, dtype=np.float64)
        cx, cy = self.points[0]
        a = np.linspace(0.0, 2.0 * math.pi, circle_segments, endpoint=False)
        return np.stack([cx + self.radius * np.cos(a), cy + self.radius * np.sin(a)], axis=1)

    def distance(self, x: float, y: float) -> float:
        """Metres from the world point (x, y) to this part's outline (0 inside it)."""
        q = np.array([x, y], dtype=np.float64)
        if self.kind == "circle":
            return max(0.0, float(np.hypot(*(q - np.asarray(self.points[0])))) - self.radius)
        a = np.asarray(self.points, dtype=np.float64)
        ab = np.roll(a, -1, axis=0) - a
        t = np.clip(((q - a) * ab).sum(axis=1) / np.maximum((ab * ab).sum(axis=1), 1e-18), 0, 1)
        edge = float(np.min(np.linalg.norm(a + t[:, None] * ab - q, axis=1)))
        # inside a convex polygon (of some area): on the same side of every edge
        area = 0.5 * abs(float(np.sum(a[:, 0] * ab[:, 1] - a[:, 1] * ab[:, 0])))
        if len(a) < 3 or area < 1e-12:
            return edge
        cross = ab[:, 0] * (q[1] - a[:, 1]) - ab[:, 1] * (q[0] - a[:, 0])
        inside = bool(np.all(cross >= 0) or np.all(cross <= 0))
        return 0.0 if inside else edge

    def bbox(self) -> tuple[float, float, float, float]:
        """(x_min, y_min, x_max, y_max) of the part."""
        if self.kind == "circle":
            cx, cy = self.points[0]
            r = self.radius
            return (cx - r, cy - r, cx + r, cy + r)
        pts = np.asarray(self.points)
        return (
            float(pts[:, 0].min()),
            float(pts[:, 1].min()),
            float(pts[:, 0].max()),
            float(pts[:, 1].max()),
        )

    def to_dict(self) -> dict:
        d = {
            "name": self.name,
            "kind": self.kind,
            "points": [[round(float(x), 6), round(float(y), 6)] for x, y in self.points],
            "z_min": round(float(self.z_min), 6),
            "z_max": round(float(self.z_max), 6),
            "transparent": bool(self.transparent),
        }
        if self.kind == "circle":
            d["radius"] = round(float(self.radius), 6)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> Part:
        return cls(
            name=str(d["name"]),
            kind=d["kind"],
            points=tuple((float(x), float(y)) for x, y in d["points"]),
            z_min=float(d["z_min"]),
            z_max=float(d["z_max"]),
            radius=float(d.get("radius", 0.0)),
            transparent=bool(d.get("transparent", False)),
        )


def box(
    name: str,
    cx: float,
    cy: float,
    sx: float,
    sy: float,
    z_min: float,
    z_max: float,
    *,
    transparent: bool = False,
) -> Part:
    """An axis-aligned box part of size ``sx`` x ``sy`` centred at (cx, cy) in the local frame."""
    hx, hy = sx / 2.0, sy / 2.0
    pts = ((cx - hx, cy - hy), (cx + hx, cy - hy), (cx + hx, cy + hy), (cx - hx, cy + hy))
    return Part(name, "polygon", pts, z_min, z_max, transparent=transparent)


def cylinder(name: str, cx: float, cy: float, r: float, z_min: float, z_max: float) -> Part:
    """A vertical cylinder part of radius ``r`` at (cx, cy) in the local frame."""
    return Part(name, "circle", ((cx, cy),), z_min, z_max, radius=r)


def transform(part: Part, x: float, y: float, theta: float) -> Part:
    """The part moved from its item's local frame to the world pose (x, y, theta)."""
    c, s = math.cos(theta), math.sin(theta)
    pts = tuple((x + c * px - s * py, y + s * px + c * py) for px, py in part.points)
    return Part(part.name, part.kind, pts, part.z_min, part.z_max, part.radius, part.transparent)


def rasterize(parts: list[Part], info: GridInfo) -> np.ndarray:
    """(rows, cols) bool: cells of grid ``info`` whose square area intersects any part.

    Exact for convex polygons and circles (separating-axis test per candidate cell), so a
    2 cm leg is never lost between sample points.
    """
    out = np.zeros(info.shape, dtype=bool)
    res = info.resolution
    # Touching is not intersecting: the overlap must exceed a micrometre, so a wall face on a
    # cell boundary does not claim the free cell beside it through rounding.
    h = res / 2.0 - 1e-6
    for part in parts:
        x0, y0, x1, y1 = part.bbox()
        lo = info.world_to_cell(np.array([[x0, y0]]))[0]
        hi = info.world_to_cell(np.array([[x1, y1]]))[0]
        r0, c0 = max(lo[0], 0), max(lo[1], 0)
        r1, c1 = min(hi[0], info.height - 1), min(hi[1], info.width - 1)
        if r0 > r1 or c0 > c1:
            continue
        rows, cols = np.mgrid[r0 : r1 + 1, c0 : c1 + 1]
        ctr = info.cell_to_world(np.stack([rows, cols], axis=-1))
        cx, cy = ctr[..., 0], ctr[..., 1]
        if part.kind == "circle":
            px, py = part.points[0]
            dx = np.maximum(np.abs(px - cx) - h, 0.0)
            dy = np.maximum(np.abs(py - cy) - h, 0.0)
            hit = dx * dx + dy * dy <= part.radius**2
        else:
            pts = np.asarray(part.points)
            # Axis-aligned separating axes (the cell's own) first.
            hit = (
                (pts[:, 0].min() <= cx + h)
                & (pts[:, 0].max() >= cx - h)
                & (pts[:, 1].min() <= cy + h)
                & (pts[:, 1].max() >= cy - h)
            )
            # Then each polygon edge normal.
            nxt = np.roll(pts, -1, axis=0)
            for (ax, ay), (bx, by) in zip(pts, nxt, strict=True):
                nx, ny = by - ay, ax - bx  # outward normal for counter-clockwise vertices
                norm = math.hypot(nx, ny)
                if norm == 0.0:
                    continue
                nx, ny = nx / norm, ny / norm
                poly_max = float(np.max(pts @ np.array([nx, ny])))
                cell_min = cx * nx + cy * ny - h * (abs(nx) + abs(ny))
                hit &= cell_min <= poly_max
        out[rows[hit], cols[hit]] = True
    return out


def convex_overlap(a: Part, b: Part, *, tolerance: float = 1e-6) -> bool:
    """True when two parts' shapes overlap by more than ``tolerance`` metres (touching is not)."""
    pa, pb = a.vertices(24), b.vertices(24)
    for poly in (pa, pb):
        nxt = np.roll(poly, -1, axis=0)
        edges = nxt - poly
        normals = np.stack([edges[:, 1], -edges[:, 0]], axis=1)
        lens = np.linalg.norm(normals, axis=1)
        normals = normals[lens > 0] / lens[lens > 0, None]
        proj_a, proj_b = pa @ normals.T, pb @ normals.T
        sep = np.maximum(proj_b.min(0) - proj_a.max(0), proj_a.min(0) - proj_b.max(0))
        if np.any(sep >= -tolerance):
            return False
    return True

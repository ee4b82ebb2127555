"""Small hand-built worlds for the physics and laser tests."""

from __future__ import annotations

from sims.geometry import Part, box, cylinder, transform
from sims.world import Item


def room_walls(width: float, height: float) -> list[Part]:
    """Four 0.1 m walls just outside a ``width`` x ``height`` room at the origin."""
    return [
        box("wall_s", width / 2, -0.05, width + 0.2, 0.1, 0.0, 2.5),
        box("wall_n", width / 2, height + 0.05, width + 0.2, 0.1, 0.0, 2.5),
        box("wall_w", -0.05, height / 2, 0.1, height, 0.0, 2.5),
        box("wall_e", width + 0.05, height / 2, 0.1, height, 0.0, 2.5),
    ]


def place(kind: str, pose: tuple[float, float, float], local: list[Part]) -> Item:
    """An item of local-frame parts moved to ``pose``."""
    return Item(kind, pose, [transform(p, *pose) for p in local])


def table(x: float, y: float, theta: float = 0.0) -> Item:
    """1.2 x 0.8 m table: four 2 cm legs (visible) and a top at 0.72..0.75 m (invisible)."""
    legs = [
        cylinder(f"table/leg{i}", sx * 0.55, sy * 0.35, 0.02, 0.0, 0.72)
        for i, (sx, sy) in enumerate([(-1, -1), (1, -1), (1, 1), (-1, 1)])
    ]
    return place("table", (x, y, theta), [*legs, box("table/top", 0, 0, 1.2, 0.8, 0.72, 0.75)])

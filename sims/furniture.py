"""Furniture catalogue: each type is a set of parts with height ranges and realistic sizes.

Every type builds its parts in a local frame: x along the item's width, y along its depth,
origin at the centre of its footprint, back at ``y = -depth / 2`` (the side that goes against
a wall). Heights follow DESIGN.md section 4: the laser at 0.30 m sees only parts whose height
range contains it, the robot body (0 to 1.1 m) hits everything below 1.1 m.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np

from sims.geometry import Part, box, cylinder

Placement = Literal["wall", "free", "corner"]


@dataclass(frozen=True)
class Built:
    """A built item in its local frame: parts, footprint size (width, depth) and the sizes drawn."""

    parts: list[Part]
    width: float
    depth: float
    params: dict


@dataclass(frozen=True)
class FurnitureType:
    """A catalogue entry: where it goes, in which rooms, and how to build a random instance."""

    name: str
    categories: tuple[str, ...]
    placement: Placement
    build: Callable[[np.random.Generator], Built]
    description: str


def _u(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(rng.uniform(lo, hi))


def _legs(
    w: float, d: float, inset: float, r: float, z_max: float, prefix: str = "leg"
) -> list[Part]:
    hx, hy = w / 2 - inset - r, d / 2 - inset - r
    return [
        cylinder(f"{prefix}_{i}", sx * hx, sy * hy, r, 0.0, z_max)
        for i, (sx, sy) in enumerate(((-1, -1), (1, -1), (1, 1), (-1, 1)))
    ]


def table(rng: np.random.Generator) -> Built:
    """Four-legged table: four thin legs seen by the laser, a top at 0.72 m it never sees."""
    w, d, h = _u(rng, 1.2, 1.8), _u(rng, 0.7, 0.9), _u(rng, 0.72, 0.76)
    r = _u(rng, 0.02, 0.03)
    parts = [*_legs(w, d, 0.04, r, h - 0.03), box("top", 0, 0, w, d, h - 0.03, h)]
    return Built(parts, w, d, {"width": w, "depth": d, "height": h, "leg_radius": r})


def dining_table(rng: np.random.Generator) -> Built:
    """Smaller square four-legged table for kitchens."""
    w = _u(rng, 0.8, 1.1)
    d = w * _u(rng, 0.9, 1.1)
    h = _u(rng, 0.72, 0.76)
    r = _u(rng, 0.02, 0.03)
    parts = [*_legs(w, d, 0.04, r, h - 0.03), box("top", 0, 0, w, d, h - 0.03, h)]
    return Built(parts, w, d, {"width": w, "depth": d, "height": h, "leg_radius": r})


def pedestal_table(rng: np.random.Generator) -> Built:
    """Round table on one column: the laser sees a 5 cm post under a 0.8 m top."""
    rt, h = _u(rng, 0.35, 0.5), _u(rng, 0.72, 0.76)
    rc = _u(rng, 0.03, 0.05)
    parts = [
        cylinder("base", 0, 0, _u(rng, 0.22, 0.28), 0.0, 0.03),
        cylinder("column", 0, 0, rc, 0.03, h - 0.03),
        cylinder("top", 0, 0, rt, h - 0.03, h),
    ]
    return Built(parts, 2 * rt, 2 * rt, {"top_radius": rt, "height": h, "column_radius": rc})


def chair(rng: np.random.Generator) -> Built:
    """Four-legged chair: legs visible, seat at 0.45 m and back above the laser are not."""
    s = _u(rng, 0.42, 0.5)
    hs = _u(rng, 0.43, 0.48)
    r = _u(rng, 0.012, 0.018)
    parts = [
        *_legs(s, s, 0.02, r, hs - 0.04),
        box("seat", 0, 0, s, s, hs - 0.04, hs),
        box("back", 0, -s / 2 + 0.02, s, 0.04, hs, hs + _u(rng, 0.35, 0.45)),
    ]
    return Built(parts, s, s, {"size": s, "seat_height": hs, "leg_radius": r})


def office_chair(rng: np.random.Generator) -> Built:
    """Office chair: five-star base under the laser, a column it sees, a seat above it."""
    reach = _u(rng, 0.3, 0.34)
    hs = _u(rng, 0.45, 0.52)
    phase = _u(rng, 0.0, 2 * math.pi / 5)
    parts: list[Part] = []
    for k in range(5):
        a = phase + k * 2 * math.pi / 5
        c, s_ = math.cos(a), math.sin(a)
        # Each arm of the star is a thin box from the centre out to ``reach``.
        arm = box(f"base_arm_{k}", reach / 2, 0, reach, 0.05, 0.02, 0.09)
        pts = tuple((c * x - s_ * y, s_ * x + c * y) for x, y in arm.points)
        parts.append(Part(arm.name, "polygon", pts, arm.z_min, arm.z_max))
        parts.append(cylinder(f"caster_{k}", c * reach, s_ * reach, 0.025, 0.0, 0.06))
    parts.append(cylinder("column", 0, 0, 0.03, 0.09, hs - 0.06))
    parts.append(cylinder("seat", 0, 0, _u(rng, 0.24, 0.27), hs - 0.06, hs))
    parts.append(box("back", 0, -0.22, 0.44, 0.05, hs + 0.05, hs + 0.55))
    # The footprint bounds the casters too (they stand 2.5 cm beyond the arms' reach).
    size = 2 * (reach + 0.025)
    return Built(parts, size, size, {"base_reach": reach, "seat_height": hs})


def desk(rng: np.random.Generator) -> Built:
    """Desk with side panels to the floor and a modesty panel above the laser."""
    w, d, h = _u(rng, 1.2, 1.6), _u(rng, 0.6, 0.8), _u(rng, 0.72, 0.76)
    t = 0.025
    parts = [
        box("top", 0, 0, w, d, h - 0.03, h),
        box("panel_left", -w / 2 + t / 2, 0, t, d, 0.0, h - 0.03),
        box("panel_right", w / 2 - t / 2, 0, t, d, 0.0, h - 0.03),
        box("modesty_panel", 0, -d / 2 + 0.05, w - 2 * t, 0.02, 0.35, h - 0.03),
    ]
    return Built(parts, w, d, {"width": w, "depth": d, "height": h})


def coffee_table(rng: np.random.Generator) -> Built:
    """Low table whose top (0.35-0.45 m) sits just above the laser plane."""
    w, d = _u(rng, 0.9, 1.2), _u(rng, 0.5, 0.7)
    h = _u(rng, 0.36, 0.45)
    r = _u(rng, 0.02, 0.03)
    parts = [*_legs(w, d, 0.03, r, h - 0.04), box("top", 0, 0, w, d, h - 0.04, h)]
    return Built(parts, w, d, {"width": w, "depth": d, "height": h})


def sofa(rng: np.random.Generator) -> Built:
    """Sofa: a solid body the laser sees whole, with arms and back."""
    w, d = _u(rng, 1.6, 2.2), _u(rng, 0.85, 0.95)
    a = 0.2
    parts = [
        box("seat", 0, 0.1, w - 2 * a, d - 0.2, 0.1, 0.45),
        box("back", 0, -d / 2 + 0.1, w, 0.2, 0.1, 0.85),
        box("arm_left", -w / 2 + a / 2, 0.1, a, d - 0.2, 0.1, 0.65),
        box("arm_right", w / 2 - a / 2, 0.1, a, d - 0.2, 0.1, 0.65),
    ]
    return Built(parts, w, d, {"width": w, "depth": d})


def armchair(rng: np.random.Generator) -> Built:
    """Upholstered armchair, seen whole."""
    w, d = _u(rng, 0.75, 0.9), _u(rng, 0.75, 0.9)
    return Built(
        [box("body", 0, 0, w, d, 0.1, 0.45), box("back", 0, -d / 2 + 0.1, w, 0.2, 0.1, 0.9)],
        w,
        d,
        {"width": w, "depth": d},
    )


def bed(rng: np.random.Generator) -> Built:
    """Bed frame and mattress 0.1-0.55 m with a headboard, seen whole."""
    w, d = _u(rng, 0.9, 1.8), _u(rng, 1.95, 2.1)
    return Built(
        [
            box("frame", 0, 0.03, w, d - 0.06, 0.1, 0.55),
            box("headboard", 0, -d / 2 + 0.03, w, 0.06, 0.0, 1.0),
        ],
        w,
        d,
        {"width": w, "length": d},
    )


def nightstand(rng: np.random.Generator) -> Built:
    """Bedside cabinet on slim legs: the laser passes under its body (0.32-0.6 m)."""
    w, d = _u(rng, 0.4, 0.55), _u(rng, 0.35, 0.45)
    parts = [*_legs(w, d, 0.02, 0.015, 0.32), box("body", 0, 0, w, d, 0.32, 0.6)]
    return Built(parts, w, d, {"width": w, "depth": d})


def wardrobe(rng: np.random.Generator) -> Built:
    """Tall wardrobe or cabinet to the floor."""
    w, d = _u(rng, 0.8, 2.0), _u(rng, 0.55, 0.65)
    return Built([box("body", 0, 0, w, d, 0.0, 2.0)], w, d, {"width": w, "depth": d})


def shelf(rng: np.random.Generator) -> Built:
    """Shelf on a recessed plinth: the laser sees the plinth, the shelves overhang it."""
    w, d = _u(rng, 0.8, 1.6), _u(rng, 0.35, 0.45)
    o = _u(rng, 0.08, 0.15)
    return Built(
        [
            box("plinth", 0, -o / 2, w - 0.1, d - o, 0.0, 0.34),
            box("shelves", 0, 0, w, d, 0.34, _u(rng, 1.6, 2.0)),
        ],
        w,
        d,
        {"width": w, "depth": d, "overhang": o},
    )


def kitchen_counter(rng: np.random.Generator) -> Built:
    """Counter: recessed toe kick, cabinets the laser sees, and a worktop overhanging them."""
    w = _u(rng, 1.2, 2.6)
    d_cab, over = _u(rng, 0.52, 0.58), _u(rng, 0.04, 0.08)
    d = d_cab + over
    return Built(
        [
            box("toe_kick", 0, -d / 2 + (d_cab - 0.07) / 2, w, d_cab - 0.07, 0.0, 0.1),
            box("cabinets", 0, -d / 2 + d_cab / 2, w, d_cab, 0.1, 0.88),
            box("worktop", 0, 0, w, d, 0.88, 0.92),
        ],
        w,
        d,
        {"width": w, "depth": d, "overhang": over},
    )


def bar_stool(rng: np.random.Generator) -> Built:
    """Bar stool: a thin post seen by the laser, a flat base below it and a seat above."""
    rb, rs = _u(rng, 0.18, 0.22), _u(rng, 0.16, 0.2)
    return Built(
        [
            cylinder("base", 0, 0, rb, 0.0, 0.03),
            cylinder("column", 0, 0, _u(rng, 0.025, 0.035), 0.03, 0.65),
            cylinder("seat", 0, 0, rs, 0.65, 0.75),
        ],
        2 * max(rb, rs),
        2 * max(rb, rs),
        {"base_radius": rb, "seat_radius": rs},
    )


def sink(rng: np.random.Generator) -> Built:
    """Wall-hung sink: a basin at 0.7-0.85 m, hit by the robot but never seen."""
    w, d = _u(rng, 0.45, 0.65), _u(rng, 0.35, 0.48)
    return Built([box("basin", 0, 0, w, d, 0.68, 0.86)], w, d, {"width": w, "depth": d})


def toilet(rng: np.random.Generator) -> Built:
    """Toilet: a narrow pedestal the laser sees, the bowl rim overhanging it, a cistern."""
    w, d = _u(rng, 0.36, 0.42), _u(rng, 0.6, 0.7)
    return Built(
        [
            box("pedestal", 0, -0.05, w * 0.6, d * 0.6, 0.0, 0.36),
            box("bowl", 0, 0.02, w, d - 0.04, 0.36, 0.42),
            box("cistern", 0, -d / 2 + 0.09, w * 1.05, 0.18, 0.42, 0.85),
        ],
        w * 1.05,  # the footprint bounds the cistern, 5 % wider than the bowl
        d,
        {"width": w, "depth": d},
    )


def bathtub(rng: np.random.Generator) -> Built:
    """Bathtub, seen whole."""
    w, d = _u(rng, 1.5, 1.8), _u(rng, 0.7, 0.8)
    return Built([box("tub", 0, 0, w, d, 0.0, 0.58)], w, d, {"width": w, "depth": d})


def glass_partition(rng: np.random.Generator) -> Built:
    """Glass partition or shower screen: full height, transparent to the laser."""
    w = _u(rng, 0.9, 1.8)
    return Built(
        [box("glass", 0, 0, w, 0.02, 0.0, 2.0, transparent=True)],
        w,
        0.02,
        {"width": w},
    )


def sideboard(rng: np.random.Generator) -> Built:
    """TV stand or sideboard on short legs: the body (0.15-0.6 m) is what the laser sees."""
    w, d = _u(rng, 1.0, 1.8), _u(rng, 0.4, 0.5)
    r = 0.02
    parts = [*_legs(w, d, 0.03, r, 0.15), box("body", 0, 0, w, d, 0.15, 0.6)]
    return Built(parts, w, d, {"width": w, "depth": d})


def fridge(rng: np.random.Generator) -> Built:
    """Fridge or tall appliance, seen whole."""
    w, d = _u(rng, 0.6, 0.75), _u(rng, 0.6, 0.7)
    return Built([box("body", 0, 0, w, d, 0.0, 1.85)], w, d, {"width": w, "depth": d})


CATALOGUE: dict[str, FurnitureType] = {
    t.name: t
    for t in (
        FurnitureType(
            "table",
            ("office", "living_room", "kitchen"),
            "free",
            table,
            "four-legged table, top invisible",
        ),
        FurnitureType(
            "dining_table",
            ("kitchen", "living_room"),
            "free",
            dining_table,
            "square four-legged table",
        ),
        FurnitureType(
            "pedestal_table",
            ("office", "kitchen", "living_room"),
            "free",
            pedestal_table,
            "round top on one column",
        ),
        FurnitureType(
            "chair",
            ("office", "kitchen", "living_room", "bedroom"),
            "free",
            chair,
            "four legs, seat and back invisible",
        ),
        FurnitureType(
            "office_chair",
            ("office", "bedroom"),
            "free",
            office_chair,
            "five-star base below, seat above the laser",
        ),
        FurnitureType("desk", ("office", "bedroom"), "wall", desk, "side panels to the floor"),
        FurnitureType(
            "coffee_table", ("living_room",), "free", coffee_table, "top just above the laser"
        ),
        FurnitureType("sofa", ("living_room",), "wall", sofa, "solid, seen whole"),
        FurnitureType("armchair", ("living_room",), "free", armchair, "solid, seen whole"),
        FurnitureType("bed", ("bedroom",), "wall", bed, "solid, seen whole"),
        FurnitureType(
            "nightstand", ("bedroom",), "wall", nightstand, "body on legs above the laser"
        ),
        FurnitureType("wardrobe", ("bedroom", "office"), "wall", wardrobe, "solid, tall"),
        FurnitureType(
            "shelf",
            ("office", "living_room", "bedroom", "kitchen"),
            "wall",
            shelf,
            "overhang above a recessed plinth",
        ),
        FurnitureType(
            "kitchen_counter",
            ("kitchen",),
            "wall",
            kitchen_counter,
            "worktop overhangs the cabinets",
        ),
        FurnitureType(
            "bar_stool", ("kitchen",), "free", bar_stool, "thin post, base and seat invisible"
        ),
        FurnitureType("sink", ("bathroom", "kitchen"), "wall", sink, "wall-hung, never seen"),
        FurnitureType("toilet", ("bathroom",), "wall", toilet, "bowl overhangs pedestal"),
        FurnitureType("bathtub", ("bathroom",), "corner", bathtub, "solid, seen whole"),
        FurnitureType(
            "glass_partition",
            ("office", "bathroom"),
            "free",
            glass_partition,
            "transparent, never seen",
        ),
        FurnitureType(
            "sideboard", ("living_room", "office"), "wall", sideboard, "body on short legs"
        ),
        FurnitureType("fridge", ("kitchen",), "wall", fridge, "solid, tall"),
    )
}


def build(type_name: str, rng: np.random.Generator) -> Built:
    """A random instance of catalogue type ``type_name`` in its local frame."""
    try:
        return CATALOGUE[type_name].build(rng)
    except KeyError:
        raise KeyError(
            f"unknown furniture type {type_name!r}; known: {', '.join(sorted(CATALOGUE))}"
        ) from None

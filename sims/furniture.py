"""Furniture catalogue: each type is a set of parts with height ranges and realistic sizes.

Every type builds its parts in a local frame: x along the item's width, y along its depth,
origin at the centre of its footprint, back at ``y = -depth / 2`` (the side that goes against
a wall). Heights follow DESIGN.md section 4: the laser at 0.30 m sees only parts whose height
range contains it, the robot body (0 to 1.1 m) hits everything below 1.1 m.

Besides the usual tables, chairs, beds and cabinets, the catalogue has what real buildings
hide from a 2D laser: tables and desks from 0.4 to 2.4 m, shallow wall tables and benches whose
back legs merge into the wall, narrow consoles on thin legs, stools, L-shaped corner desks,
counters and islands with overhanging tops, wall-hung cabinets, low platforms, ottomans and
bed bases entirely below the laser, open racks with nothing but thin posts at laser height,
corner showers with a glass screen, and open door leaves (``door``, ``glass_door``) sized to
their doorway by ``width``.

The Fig. 1 office (``sims.worlds.fig1_office``) draws its desks, shelves, chairs and office
chairs from ``desk``, ``shelf``, ``chair`` and ``office_chair``: changing how those four draw
changes that world (``tests/sims/test_worlds.py`` pins its bytes).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np

from sims.geometry import Part, box, cylinder

Placement = Literal["wall", "free", "corner", "door"]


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


def _leg(name: str, x: float, y: float, r: float, z_max: float, square: bool) -> Part:
    """A round leg of radius ``r`` or a square one of side ``2 r`` centred at (x, y)."""
    return (
        box(name, x, y, 2 * r, 2 * r, 0.0, z_max) if square else cylinder(name, x, y, r, 0.0, z_max)
    )


def _legs_at(
    w: float,
    d: float,
    r: float,
    z_max: float,
    *,
    side: float,
    front: float,
    back: float,
    square: bool = False,
    prefix: str = "leg",
) -> list[Part]:
    """Four legs of radius ``r``, ``side`` / ``front`` / ``back`` metres in from the edges.

    ``back = 0`` puts the back legs flush with the back edge: against a wall they merge
    with it in a 2D map.
    """
    xs = (-w / 2 + side + r, w / 2 - side - r)
    yb, yf = -d / 2 + back + r, d / 2 - front - r
    pts = ((xs[0], yb), (xs[1], yb), (xs[1], yf), (xs[0], yf))
    return [_leg(f"{prefix}_{i}", x, y, r, z_max, square) for i, (x, y) in enumerate(pts)]


def table(rng: np.random.Generator) -> Built:
    """Four-legged table 0.6-2.4 m long: thin legs seen by the laser, a top at 0.72 m it
    never sees. Legs round or square."""
    w, h = _u(rng, 0.6, 2.4), _u(rng, 0.72, 0.76)
    d = min(_u(rng, 0.6, 1.0), w)
    r = _u(rng, 0.015, 0.035)
    square = bool(rng.random() < 0.4)
    inset = _u(rng, 0.02, 0.08)
    legs = _legs_at(w, d, r, h - 0.03, side=inset, front=inset, back=inset, square=square)
    parts = [*legs, box("top", 0, 0, w, d, h - 0.03, h)]
    return Built(
        parts, w, d, {"width": w, "depth": d, "height": h, "leg_radius": r, "square": square}
    )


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


def wall_table(rng: np.random.Generator) -> Built:
    """Table 0.4-0.5 m deep for a wall: its back legs are flush with the back edge, so
    against a wall they merge with it in the map and only the front legs stand out."""
    w, d, h = _u(rng, 0.6, 2.4), _u(rng, 0.4, 0.5), _u(rng, 0.72, 0.76)
    r = _u(rng, 0.015, 0.03)
    square = bool(rng.random() < 0.5)
    legs = _legs_at(
        w, d, r, h - 0.03, side=_u(rng, 0.0, 0.04), front=_u(rng, 0.02, 0.05), back=0.0,
        square=square,
    )  # fmt: skip
    return Built(
        [*legs, box("top", 0, 0, w, d, h - 0.03, h)],
        w,
        d,
        {"width": w, "depth": d, "height": h, "leg_radius": r, "square": square},
    )


def console(rng: np.random.Generator) -> Built:
    """Console: a narrow wall table 0.25-0.4 m deep on thin legs; half of them stand on two
    front legs only, the back fixed to the wall by a rail above the laser."""
    w, d, h = _u(rng, 0.8, 1.6), _u(rng, 0.25, 0.4), _u(rng, 0.76, 0.86)
    r = _u(rng, 0.01, 0.018)
    legs = _legs_at(w, d, r, h - 0.03, side=0.02, front=0.02, back=0.0)
    two_legs = bool(rng.random() < 0.5)
    if two_legs:  # the front legs, and a rail on the wall under the back of the top
        legs = [*legs[2:], box("rail", 0, -d / 2 + 0.01, w, 0.02, h - 0.15, h - 0.03)]
    parts = [*legs, box("top", 0, 0, w, d, h - 0.03, h)]
    return Built(parts, w, d, {"width": w, "depth": d, "height": h, "legs": 2 if two_legs else 4})


def bench(rng: np.random.Generator) -> Built:
    """Bench 1.0-2.0 x 0.3-0.45 m, seat at 0.42-0.48 m: on four thin legs (back legs flush
    with its back) or two solid end panels; some have a shoe shelf below the laser."""
    w, d, h = _u(rng, 1.0, 2.0), _u(rng, 0.3, 0.45), _u(rng, 0.42, 0.48)
    seat = _u(rng, 0.04, 0.06)
    panels = bool(rng.random() < 0.4)
    if panels:
        t = _u(rng, 0.03, 0.05)
        parts = [
            box("panel_left", -w / 2 + t / 2, 0, t, d, 0.0, h - seat),
            box("panel_right", w / 2 - t / 2, 0, t, d, 0.0, h - seat),
        ]
        inner = w - 2 * t
    else:
        r = _u(rng, 0.015, 0.025)
        parts = _legs_at(w, d, r, h - seat, side=0.02, front=0.02, back=0.0, square=True)
        inner = w - 0.04 - 4 * r
    if rng.random() < 0.3:
        z = _u(rng, 0.06, 0.12)
        parts.append(box("shoe_shelf", 0, 0, inner, d - 0.06, z, z + 0.02))
    parts.append(box("seat", 0, 0, w, d, h - seat, h))
    return Built(parts, w, d, {"width": w, "depth": d, "height": h, "panels": panels})


def side_table(rng: np.random.Generator) -> Built:
    """Side table 0.4-0.6 m on four thin legs, top at 0.45-0.65 m."""
    w = _u(rng, 0.4, 0.6)
    d, h = w * _u(rng, 0.8, 1.0), _u(rng, 0.45, 0.65)
    r = _u(rng, 0.01, 0.02)
    legs = _legs_at(w, d, r, h - 0.025, side=0.02, front=0.02, back=0.02)
    return Built(
        [*legs, box("top", 0, 0, w, d, h - 0.025, h)], w, d, {"width": w, "depth": d, "height": h}
    )


def stool(rng: np.random.Generator) -> Built:
    """Stool: four thin legs the laser sees, a seat at 0.45-0.65 m and, on some, a footrest
    frame below the laser."""
    s, h = _u(rng, 0.3, 0.4), _u(rng, 0.45, 0.65)
    r = _u(rng, 0.01, 0.015)
    a = s / 2 - 0.03 - r
    parts = [
        cylinder(f"leg_{i}", sx * a, sy * a, r, 0.0, h - 0.03)
        for i, (sx, sy) in enumerate(((-1, -1), (1, -1), (1, 1), (-1, 1)))
    ]
    if rng.random() < 0.5:
        z, t = _u(rng, 0.15, 0.25), 0.015
        span = 2 * a - 2 * r
        parts += [
            box("footrest_0", 0, -a, span, t, z, z + 0.02),
            box("footrest_1", 0, a, span, t, z, z + 0.02),
        ]
    parts.append(box("seat", 0, 0, s, s, h - 0.03, h))
    return Built(parts, s, s, {"size": s, "height": h})


def low_platform(rng: np.random.Generator) -> Built:
    """Low platform, step or plinth 0.08-0.26 m high: hit by the robot, below the laser."""
    w, d, h = _u(rng, 0.6, 2.0), _u(rng, 0.5, 1.5), _u(rng, 0.08, 0.26)
    return Built([box("platform", 0, 0, w, d, 0.0, h)], w, d, {"width": w, "depth": d, "height": h})


def ottoman(rng: np.random.Generator) -> Built:
    """Floor cushion or low ottoman 0.15-0.28 m high, round or square: below the laser."""
    h = _u(rng, 0.15, 0.28)
    if rng.random() < 0.5:
        r = _u(rng, 0.2, 0.35)
        return Built([cylinder("body", 0, 0, r, 0.0, h)], 2 * r, 2 * r, {"radius": r, "height": h})
    w, d = _u(rng, 0.4, 0.7), _u(rng, 0.4, 0.7)
    return Built([box("body", 0, 0, w, d, 0.0, h)], w, d, {"width": w, "depth": d, "height": h})


def low_bed(rng: np.random.Generator) -> Built:
    """Platform bed without a headboard: a base and a mattress, all below 0.30 m."""
    w, d = _u(rng, 0.9, 1.8), _u(rng, 1.95, 2.1)
    zb, zm = _u(rng, 0.1, 0.16), _u(rng, 0.22, 0.28)
    inset = _u(rng, 0.03, 0.08)
    return Built(
        [
            box("base", 0, 0, w - 2 * inset, d - 2 * inset, 0.0, zb),
            box("mattress", 0, 0, w, d, zb, zm),
        ],
        w,
        d,
        {"width": w, "length": d, "height": zm},
    )


def open_rack(rng: np.random.Generator) -> Built:
    """Open shelf frame with a gap at laser height: thin corner posts (all the laser sees),
    a bottom shelf below the laser and shelves above it."""
    w, d = _u(rng, 0.6, 1.4), _u(rng, 0.3, 0.45)
    r = _u(rng, 0.01, 0.015)
    top = _u(rng, 0.8, 1.9)
    posts = _legs_at(w, d, r, top, side=0.0, front=0.0, back=0.0, square=True, prefix="post")
    zb = _u(rng, 0.05, 0.2)
    boards = [box("board_0", 0, 0, w - 4 * r, d, zb, zb + 0.025)]
    n = 1 + int(rng.integers(0, 3))
    z1 = _u(rng, 0.36, 0.5)
    for k, z in enumerate(np.linspace(z1, top - 0.025, n)):
        boards.append(box(f"board_{k + 1}", 0, 0, w - 4 * r, d, float(z), float(z) + 0.025))
    return Built([*posts, *boards], w, d, {"width": w, "depth": d, "height": top})


def kitchen_island(rng: np.random.Generator) -> Built:
    """Kitchen island: cabinets the laser sees on a recessed toe kick, a worktop that
    overhangs them 0.25-0.35 m on the front (the bar side) and a little elsewhere."""
    w, dc = _u(rng, 1.2, 2.4), _u(rng, 0.6, 0.9)
    over, edge = _u(rng, 0.25, 0.35), 0.03
    wt, d = w, dc + over + edge
    cx, cy = 0.0, -d / 2 + edge + dc / 2  # the cabinets' centre, nearer the back
    return Built(
        [
            box("toe_kick", cx, cy, wt - 2 * edge - 0.14, dc - 0.14, 0.0, 0.1),
            box("cabinets", cx, cy, wt - 2 * edge, dc, 0.1, 0.88),
            box("worktop", 0, 0, wt, d, 0.88, 0.92),
        ],
        wt,
        d,
        {"width": wt, "depth": d, "overhang": over},
    )


def counter(rng: np.random.Generator) -> Built:
    """Reception or bar counter: a solid body on a recessed plinth and a top at 1.0-1.08 m
    that overhangs it 0.2-0.3 m at the front."""
    w, db = _u(rng, 1.2, 2.4), _u(rng, 0.45, 0.7)
    over, h = _u(rng, 0.2, 0.3), _u(rng, 1.0, 1.08)
    d = db + over
    cy = -d / 2 + db / 2
    return Built(
        [
            box("plinth", 0, cy, w - 0.1, db - 0.1, 0.0, 0.1),
            box("body", 0, cy, w, db, 0.1, h - 0.04),
            box("top", 0, 0, w, d, h - 0.04, h),
        ],
        w,
        d,
        {"width": w, "depth": d, "height": h, "overhang": over},
    )


def wall_cabinet(rng: np.random.Generator) -> Built:
    """Wall-hung cabinet or vanity unit from 0.4-0.6 m up: hit by the robot, never seen."""
    w, d = _u(rng, 0.4, 1.2), _u(rng, 0.2, 0.4)
    z0 = _u(rng, 0.4, 0.6)
    z1 = z0 + _u(rng, 0.3, 0.5)
    return Built([box("body", 0, 0, w, d, z0, z1)], w, d, {"width": w, "depth": d, "bottom": z0})


def corner_desk(rng: np.random.Generator) -> Built:
    """L-shaped corner desk: a main top along the wall and a return along the other wall
    (on the left or the right), side panels at the two free ends and a thin leg at the inner
    corner; the tops are unseen."""
    w, d = _u(rng, 1.2, 1.8), _u(rng, 0.6, 0.75)
    depth, d2 = _u(rng, 1.0, 1.6), _u(rng, 0.5, 0.7)
    h, t = _u(rng, 0.72, 0.76), 0.025
    s = -1.0 if rng.random() < 0.5 else 1.0  # the side of the return
    y_main = -depth / 2 + d / 2
    x_ret = s * (w / 2 - d2 / 2)
    ret_len = depth - d
    y_ret = depth / 2 - ret_len / 2
    parts = [
        box("top_main", 0, y_main, w, d, h - 0.03, h),
        box("top_return", x_ret, y_ret, d2, ret_len, h - 0.03, h),
        box("panel_end", -s * (w / 2 - t / 2), y_main, t, d, 0.0, h - 0.03),
        box("panel_return", x_ret, depth / 2 - t / 2, d2, t, 0.0, h - 0.03),
        # Under the main top where the return joins it: the inner corner of the L.
        cylinder("leg_corner", s * (w / 2 - d2 + 0.03), -depth / 2 + d - 0.03, 0.02, 0.0, h - 0.03),
        box("modesty_panel", 0, -depth / 2 + 0.05, w - 2 * t, 0.02, 0.35, h - 0.03),
    ]
    return Built(parts, w, depth, {"width": w, "depth": depth, "height": h, "return_side": s})


def high_table(rng: np.random.Generator) -> Built:
    """Standing or bar table, top at 1.0-1.08 m: a column the laser sees on a flat base."""
    h = _u(rng, 1.0, 1.08)
    rc = _u(rng, 0.03, 0.05)
    rb = _u(rng, 0.2, 0.28)
    if rng.random() < 0.5:
        rt = _u(rng, 0.3, 0.4)
        top, w, d = cylinder("top", 0, 0, rt, h - 0.03, h), 2 * rt, 2 * rt
    else:
        w = d = _u(rng, 0.6, 0.8)
        top = box("top", 0, 0, w, d, h - 0.03, h)
    parts = [
        cylinder("base", 0, 0, rb, 0.0, 0.03),
        cylinder("column", 0, 0, rc, 0.03, h - 0.03),
        top,
    ]
    return Built(parts, w, d, {"width": w, "depth": d, "height": h, "column_radius": rc})


def leg_desk(rng: np.random.Generator) -> Built:
    """Desk 0.8-1.8 m on four thin square legs with a modesty panel above the laser; rows of
    them stand against walls or back to back."""
    w, d, h = _u(rng, 0.8, 1.8), _u(rng, 0.6, 0.8), _u(rng, 0.72, 0.76)
    r = _u(rng, 0.015, 0.03)
    legs = _legs_at(w, d, r, h - 0.03, side=0.02, front=0.02, back=0.02, square=True)
    return Built(
        [
            *legs,
            box("modesty_panel", 0, -d / 2 + 0.04, w - 0.1, 0.02, _u(rng, 0.35, 0.45), h - 0.03),
            box("top", 0, 0, w, d, h - 0.03, h),
        ],
        w,
        d,
        {"width": w, "depth": d, "height": h},
    )


def shower(rng: np.random.Generator) -> Built:
    """Corner shower: a tray below the laser and a glass screen along part of its front,
    from the wall on the ``screen_side`` (the entrance is the open rest)."""
    w, d = _u(rng, 0.8, 1.0), _u(rng, 0.8, 1.0)
    tray = _u(rng, 0.03, 0.08)
    s = -1.0 if rng.random() < 0.5 else 1.0
    sw = w * _u(rng, 0.45, 0.7)
    return Built(
        [
            box("tray", 0, 0, w, d, 0.0, tray),
            box(
                "screen", s * (w / 2 - sw / 2), d / 2 - 0.005, sw, 0.01, tray, 2.0, transparent=True
            ),
        ],
        w,
        d,
        {"width": w, "depth": d, "screen_side": s},
    )


def door(rng: np.random.Generator, width: float | None = None) -> Built:
    """Open door leaf, 4 cm thick, floor to 2.0 m: seen whole. ``width`` fits a doorway."""
    w = _u(rng, 0.8, 1.2) if width is None else float(width)
    return Built([box("leaf", 0, 0, w, 0.04, 0.01, 2.0)], w, 0.04, {"width": w})


def glass_door(rng: np.random.Generator, width: float | None = None) -> Built:
    """Open glass door leaf: transparent; frameless (never seen) or in a metal frame whose
    two stiles the laser sees. ``width`` fits a doorway."""
    w = _u(rng, 0.8, 1.2) if width is None else float(width)
    framed = bool(rng.random() < 0.5)
    t = 0.03
    if framed:
        st = 0.04
        parts = [
            box("stile_0", -w / 2 + st / 2, 0, st, t, 0.0, 2.05),
            box("leaf", 0, 0, w - 2 * st, t, 0.0, 2.05, transparent=True),
            box("stile_1", w / 2 - st / 2, 0, st, t, 0.0, 2.05),
        ]
    else:
        parts = [
            box("rail", 0, 0, w, t, 0.0, 0.08),
            box("leaf", 0, 0, w, t, 0.08, 2.05, transparent=True),
        ]
    return Built(parts, w, t, {"width": w, "framed": framed})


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
        FurnitureType(
            "wall_table",
            ("office", "kitchen", "living_room", "bedroom"),
            "wall",
            wall_table,
            "0.4-0.5 m deep, back legs merge into the wall",
        ),
        FurnitureType(
            "console",
            ("office", "living_room", "bedroom", "bathroom"),
            "wall",
            console,
            "narrow wall table on thin legs",
        ),
        FurnitureType(
            "bench",
            ("office", "kitchen", "living_room", "bathroom"),
            "wall",
            bench,
            "seat above the laser on legs or end panels",
        ),
        FurnitureType(
            "side_table", ("living_room", "bedroom"), "free", side_table, "small, thin legs"
        ),
        FurnitureType(
            "stool",
            ("office", "kitchen", "bathroom"),
            "free",
            stool,
            "thin legs, seat and footrest unseen",
        ),
        FurnitureType(
            "low_platform",
            ("office", "living_room", "bedroom"),
            "free",
            low_platform,
            "entirely below the laser",
        ),
        FurnitureType(
            "ottoman", ("living_room", "bedroom"), "free", ottoman, "entirely below the laser"
        ),
        FurnitureType("low_bed", ("bedroom",), "wall", low_bed, "entirely below the laser"),
        FurnitureType(
            "open_rack",
            ("office", "kitchen", "living_room", "bedroom", "bathroom"),
            "wall",
            open_rack,
            "only thin posts at laser height",
        ),
        FurnitureType(
            "kitchen_island",
            ("kitchen",),
            "free",
            kitchen_island,
            "worktop overhangs the bar side",
        ),
        FurnitureType("counter", ("office",), "free", counter, "high top overhangs the front"),
        FurnitureType(
            "wall_cabinet",
            ("office", "kitchen", "bedroom", "bathroom"),
            "wall",
            wall_cabinet,
            "wall-hung, never seen",
        ),
        FurnitureType(
            "corner_desk", ("office",), "corner", corner_desk, "L-shaped, panels and a leg"
        ),
        FurnitureType(
            "high_table",
            ("office", "kitchen"),
            "free",
            high_table,
            "column under a top at 1 m",
        ),
        FurnitureType(
            "leg_desk", ("office", "bedroom"), "wall", leg_desk, "thin legs, rows of desks"
        ),
        FurnitureType(
            "shower", ("bathroom",), "corner", shower, "tray below the laser, glass screen"
        ),
        FurnitureType(
            "door",
            ("office", "kitchen", "living_room", "bedroom", "bathroom"),
            "door",
            door,
            "open leaf in a doorway, seen whole",
        ),
        FurnitureType(
            "glass_door",
            ("office", "bathroom"),
            "door",
            glass_door,
            "open glass leaf, frameless or with two stiles",
        ),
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

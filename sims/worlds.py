"""Procedural furnished rooms: the worlds whose 2D maps show only a slice of each obstacle.

``generate_world(category, seed)`` furnishes a room of one of the ``CATEGORIES`` from a
recipe: outer walls and a partition with doorways, wall furniture first, then free-standing
items and the chairs around tables and desks, every item placed without overlap and without
cutting the robot's free space in two. The same category and seed always give the same world
(and the same ``world.json`` bytes). Splits fix which seeds make up the train, validation,
test and new-environment sets; ``fig1_office`` is the named world of the Fig. 1 scenario.
The world model itself (``World``, ``Item``, the world file) is ``sims.world``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from navstack.errors import ScenarioError
from navstack.grid import GridInfo
from sims.furniture import CATALOGUE, Built, build
from sims.geometry import Part, box, convex_overlap, cylinder, rasterize, transform
from sims.world import Item, World

#: The room categories the generator furnishes; the index of a category seeds its rooms.
CATEGORIES = ("office", "kitchen", "living_room", "bedroom", "bathroom")


# ---------------------------------------------------------------------------------------------
# Splits. Seeds are fixed per category so every split is a documented, reproducible set.
# ---------------------------------------------------------------------------------------------

#: Seed ranges of the splits: train 0-99, validation 100-199, test 200-299, new environments
#: (held out for the retraining experiment) 300-399. Within a range, the first seeds are used.
SPLIT_SEED_START = {"train": 0, "val": 100, "test": 200, "new": 300}
#: Rooms per category in each split: 34 / 9 / 9 as in the paper, 1 new environment each.
SPLIT_COUNTS = {
    "train": {"office": 7, "kitchen": 7, "living_room": 7, "bedroom": 7, "bathroom": 6},
    "val": {"office": 2, "kitchen": 2, "living_room": 2, "bedroom": 2, "bathroom": 1},
    "test": {"office": 2, "kitchen": 2, "living_room": 2, "bedroom": 2, "bathroom": 1},
    "new": {"office": 1, "kitchen": 1, "living_room": 1, "bedroom": 1, "bathroom": 1},
}
NAMED_WORLDS = ("fig1_office",)
#: Start pose and goal of the Fig. 1 scenario, either side of the middle table.
FIG1_START = (1.5, 4.5, 0.0)
FIG1_GOAL = (7.5, 4.5)


def split_worlds(split: str) -> list[tuple[str, int]]:
    """The (category, seed) pairs of a split: ``train``, ``val``, ``test`` or ``new``."""
    if split not in SPLIT_COUNTS:
        raise ScenarioError(f"unknown split {split!r}; known: {', '.join(SPLIT_COUNTS)}")
    start = SPLIT_SEED_START[split]
    return [(cat, start + i) for cat in CATEGORIES for i in range(SPLIT_COUNTS[split][cat])]


# ---------------------------------------------------------------------------------------------
# Procedural generation
# ---------------------------------------------------------------------------------------------

WALL_THICKNESS = 0.1
WALL_HEIGHT = 2.5
PLACEMENT_RESOLUTION = 0.05
#: Robot radius the generator keeps the free space connected for, plus a safety margin.
GENERATOR_ROBOT_RADIUS = 0.275 + 0.05
#: Free-space pockets smaller than this (m^2) may be cut off by furniture.
MIN_POCKET_AREA = 0.3

_ROOM_SIZE = {  # (outer width range, outer height range) in metres
    "office": ((7.0, 10.0), (6.0, 9.0)),
    "kitchen": ((5.0, 7.5), (4.5, 6.5)),
    "living_room": ((6.0, 9.0), (5.0, 7.5)),
    "bedroom": ((5.0, 7.0), (4.5, 6.0)),
    "bathroom": ((3.5, 4.6), (3.2, 4.2)),
}

# Recipe per category: (type, min count, max count). Tables bring chairs, desks an office chair.
_RECIPES: dict[str, list[tuple[str, int, int]]] = {
    "office": [
        ("table", 2, 4),
        ("desk", 2, 4),
        ("shelf", 1, 2),
        ("wardrobe", 0, 1),
        ("pedestal_table", 0, 2),
        ("glass_partition", 0, 1),
        ("sideboard", 0, 1),
        ("chair", 0, 2),
        ("office_chair", 0, 1),
    ],
    "kitchen": [
        ("kitchen_counter", 2, 3),
        ("fridge", 1, 1),
        ("dining_table", 1, 2),
        ("table", 0, 1),
        ("bar_stool", 1, 3),
        ("pedestal_table", 0, 1),
        ("shelf", 0, 1),
        ("sink", 0, 1),
    ],
    "living_room": [
        ("sofa", 1, 2),
        ("coffee_table", 1, 2),
        ("armchair", 0, 2),
        ("sideboard", 1, 1),
        ("shelf", 1, 2),
        ("table", 0, 1),
        ("dining_table", 0, 1),
        ("pedestal_table", 0, 2),
        ("chair", 0, 2),
    ],
    "bedroom": [
        ("bed", 1, 1),
        ("nightstand", 1, 2),
        ("wardrobe", 1, 2),
        ("desk", 1, 1),
        ("shelf", 1, 1),
        ("chair", 1, 1),
        ("office_chair", 0, 1),
    ],
    "bathroom": [
        ("sink", 1, 2),
        ("toilet", 1, 1),
        ("bathtub", 0, 1),
        ("glass_partition", 1, 1),
        ("shelf", 0, 1),
    ],
}


@dataclass(frozen=True)
class _Segment:
    """An interior wall face usable for placing furniture against."""

    x0: float
    y0: float
    x1: float
    y1: float
    nx: float
    ny: float

    @property
    def length(self) -> float:
        return float(np.hypot(self.x1 - self.x0, self.y1 - self.y0))


class _Placer:
    """Places furniture without overlap while keeping the robot's free space connected."""

    def __init__(self, *, width: float, height: float, walls: list[Part]) -> None:
        import scipy.ndimage as ndi  # lazily: `navstack --help` imports this module

        self._ndi = ndi
        self.info = GridInfo(
            PLACEMENT_RESOLUTION,
            int(np.ceil(width / PLACEMENT_RESOLUTION)),
            int(np.ceil(height / PLACEMENT_RESOLUTION)),
        )
        self.footprints: list[Part] = list(walls)
        self.collidable = rasterize(walls, self.info)
        self.items: list[Item] = []

    def _largest_cfree(self, collidable: np.ndarray) -> tuple[np.ndarray, int]:
        """The largest region the robot centre can reach, and how many regions are bigger
        than a pocket (one, in a room whose free space is connected)."""
        ndi = self._ndi
        dist = ndi.distance_transform_edt(~collidable) * PLACEMENT_RESOLUTION
        cfree = dist > GENERATOR_ROBOT_RADIUS
        labels, n = ndi.label(cfree, structure=np.ones((3, 3)))
        if n == 0:
            return cfree, 0
        sizes = np.bincount(labels.ravel())[1:] * PLACEMENT_RESOLUTION**2
        big = int(np.argmax(sizes))
        return labels == big + 1, int(np.sum(sizes >= MIN_POCKET_AREA))

    def try_place(
        self, type_name: str, built, pose: tuple[float, float, float], *, gap: float = 0.03
    ) -> bool:
        """Place ``built`` at ``pose`` if it overlaps nothing and cuts off no free space."""
        x, y, th = pose
        fp = transform(
            box("fp", 0, 0, built.width + 2 * gap, built.depth + 2 * gap, 0, 1), x, y, th
        )
        bx0, by0, bx1, by1 = fp.bbox()
        if bx0 < 0 or by0 < 0 or bx1 > self.info.size_m[0] or by1 > self.info.size_m[1]:
            return False
        if any(convex_overlap(fp, other) for other in self.footprints):
            return False
        parts = [transform(p, x, y, th) for p in built.parts]
        coll = self.collidable | rasterize(
            [p for p in parts if p.robot_collidable(0.0, 1.1)], self.info
        )
        if self._largest_cfree(coll)[1] != 1:
            return False
        self.footprints.append(fp)
        self.collidable = coll
        self.items.append(Item(type=type_name, pose=(x, y, th), parts=parts, params=built.params))
        return True


def _wall_pose(seg: _Segment, t: float, depth: float) -> tuple[float, float, float]:
    """Pose of an item whose back touches wall face ``seg`` at fraction ``t`` of its length."""
    px = seg.x0 + t * (seg.x1 - seg.x0)
    py = seg.y0 + t * (seg.y1 - seg.y0)
    off = depth / 2 + 0.01
    theta = float(np.arctan2(seg.ny, seg.nx) - np.pi / 2)
    return (px + seg.nx * off, py + seg.ny * off, theta)


def _outer_walls(W: float, H: float) -> tuple[list[Part], list[_Segment]]:
    """The four outer walls of a W x H room and their inner faces (south, north, west, east)."""
    t, z = WALL_THICKNESS, WALL_HEIGHT
    walls = [
        box("wall_south", W / 2, t / 2, W, t, 0, z),
        box("wall_north", W / 2, H - t / 2, W, t, 0, z),
        box("wall_west", t / 2, H / 2, t, H - 2 * t, 0, z),
        box("wall_east", W - t / 2, H / 2, t, H - 2 * t, 0, z),
    ]
    faces = [
        _Segment(t, t, W - t, t, 0, 1),
        _Segment(t, H - t, W - t, H - t, 0, -1),
        _Segment(t, t, t, H - t, 1, 0),
        _Segment(W - t, t, W - t, H - t, -1, 0),
    ]
    return walls, faces


def _room_shell(
    category: str, rng: np.random.Generator
) -> tuple[float, float, list[Part], list[_Segment]]:
    """Outer walls and one partition wall with doorways; returns wall faces for furniture."""
    (wl, wh), (hl, hh) = _ROOM_SIZE[category]
    W = round(float(rng.uniform(wl, wh)), 2)
    H = round(float(rng.uniform(hl, hh)), 2)
    t, z = WALL_THICKNESS, WALL_HEIGHT
    walls, segs = _outer_walls(W, H)
    # A partition parallel to the longer side cuts off a hallway (or an entry zone) with one
    # or two doorways; furniture may stand against it, never in front of a doorway.
    horizontal = W >= H
    span = W if horizontal else H
    across = H if horizontal else W
    depth = float(rng.uniform(1.3, 1.7)) if category != "bathroom" else float(rng.uniform(1.1, 1.3))
    pos = t + depth + t / 2 if rng.random() < 0.5 else across - t - depth - t / 2
    n_doors = 1 if span < 6.5 else int(rng.integers(1, 3))
    door_w = [float(rng.uniform(0.9, 1.2)) for _ in range(n_doors)]
    inner = span - 2 * t
    slots = np.sort(rng.uniform(0, 1, n_doors))
    doors: list[tuple[float, float]] = []
    for k, (s, dw) in enumerate(zip(slots, door_w, strict=True)):
        lo = t + 0.05 + k * inner / n_doors
        hi = t + (k + 1) * inner / n_doors - dw - 0.05
        a = lo + s * max(hi - lo, 0.0)
        doors.append((a, a + dw))
    pieces: list[tuple[float, float]] = []
    cur = t
    for a, b in doors:
        if a - cur > 0.02:
            pieces.append((cur, a))
        cur = b
    if span - t - cur > 0.02:
        pieces.append((cur, span - t))
    for i, (a, b) in enumerate(pieces):
        c, ln = (a + b) / 2, b - a
        if horizontal:
            walls.append(box(f"partition_{i}", c, pos, ln, t, 0, z))
        else:
            walls.append(box(f"partition_{i}", pos, c, t, ln, 0, z))
        keep = 0.35  # no furniture right next to a doorway
        a2 = a + (keep if a > t + 0.01 else 0.0)
        b2 = b - (keep if b < span - t - 0.01 else 0.0)
        if b2 - a2 < 0.5:
            continue
        for side in (-1, 1):
            off = pos + side * t / 2
            if horizontal:
                segs.append(_Segment(a2, off, b2, off, 0, side))
            else:
                segs.append(_Segment(off, a2, off, b2, side, 0))
    return W, H, walls, segs


def _place_chairs_around(
    placer: _Placer, table_item: Item, built_table, rng: np.random.Generator, n: int
) -> None:
    """Chairs facing a table from its long sides, just clear of its top."""
    x, y, th = table_item.pose
    w, d = built_table.width, built_table.depth
    c, s = np.cos(th), np.sin(th)
    slots = []
    for side in (-1, 1):
        for u in (-0.25, 0.25) if w > 1.1 else (0.0,):
            slots.append((u * w, side))
    order = rng.permutation(len(slots))
    placed = 0
    for k in order:
        if placed >= n:
            break
        u, side = slots[k]
        ch = build("chair", rng)
        dist = d / 2 + ch.depth / 2 + float(rng.uniform(0.06, 0.2))
        lx, ly = u, side * dist
        cx, cy = x + c * lx - s * ly, y + s * lx + c * ly
        # The chair faces the table: its local +y points from the chair to the table.
        cth = th + (0.0 if side < 0 else np.pi) + float(rng.normal(0, 0.1))
        if placer.try_place("chair", ch, (cx, cy, cth), gap=0.02):
            placed += 1


def _place_office_chair(placer: _Placer, desk_item: Item, built_desk, rng) -> None:
    x, y, th = desk_item.pose
    ch = build("office_chair", rng)
    dist = built_desk.depth / 2 + ch.depth / 2 + float(rng.uniform(0.05, 0.2))
    # Desk faces +y in its frame; the chair stands in front of it.
    cx, cy = x - np.sin(th) * dist, y + np.cos(th) * dist
    placer.try_place("office_chair", ch, (cx, cy, th + np.pi + float(rng.normal(0, 0.3))))


def generate_world(category: str, seed: int) -> World:
    """A furnished room of ``category``; the same category and seed give the same world."""
    if category == "fig1_office":
        return fig1_office()
    if category not in CATEGORIES:
        raise ScenarioError(
            f"unknown world category {category!r}; known: {', '.join(CATEGORIES + NAMED_WORLDS)}"
        )
    cat_index = CATEGORIES.index(category)
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), cat_index, 0x5EED]))
    W, H, walls, segs = _room_shell(category, rng)
    placer = _Placer(width=W, height=H, walls=walls)
    jobs: list[str] = []
    for type_name, lo, hi in _RECIPES[category]:
        jobs += [type_name] * int(rng.integers(lo, hi + 1))
    # Big wall items first, then free-standing ones, so the room fills like a real one.
    jobs.sort(key=lambda n: {"wall": 0, "corner": 0, "free": 1}[CATALOGUE[n].placement])
    seg_len = np.array([sg.length for sg in segs])
    for type_name in jobs:
        ftype = CATALOGUE[type_name]
        for _attempt in range(40):
            built = build(type_name, rng)
            if ftype.placement in ("wall", "corner"):
                k = int(rng.choice(len(segs), p=seg_len / seg_len.sum()))
                seg = segs[k]
                half = built.width / 2 / max(seg.length, 1e-9)
                if half >= 0.5:
                    continue
                if ftype.placement == "corner":
                    tpos = half + 0.002 if rng.random() < 0.5 else 1 - half - 0.002
                else:
                    tpos = float(rng.uniform(half, 1 - half))
                pose = _wall_pose(seg, tpos, built.depth)
                gap = 0.0
            else:
                margin = max(built.width, built.depth) / 2 + WALL_THICKNESS
                pose = (
                    float(rng.uniform(margin, W - margin)),
                    float(rng.uniform(margin, H - margin)),
                    float(
                        rng.uniform(0, 2 * np.pi)
                        if type_name in ("chair", "office_chair", "bar_stool", "armchair")
                        else rng.choice([0.0, np.pi / 2]) + rng.normal(0, 0.15)
                    ),
                )
                gap = 0.05
            if placer.try_place(type_name, built, pose, gap=gap):
                item = placer.items[-1]
                if type_name in ("table", "dining_table"):
                    _place_chairs_around(placer, item, built, rng, int(rng.integers(1, 5)))
                elif type_name == "desk":
                    _place_office_chair(placer, item, built, rng)
                break
    return World(
        name=f"{category}_{int(seed)}",
        category=category,
        seed=int(seed),
        width=W,
        height=H,
        walls=walls,
        items=placer.items,
        free_point=_free_point(placer),
    )


def _free_point(placer: _Placer) -> tuple[float, float]:
    """The reachable point with the most clearance: a safe seed for flood fills and starts."""
    ndi = placer._ndi
    region, _ = placer._largest_cfree(placer.collidable)
    dist = ndi.distance_transform_edt(~placer.collidable)
    dist[~region] = -1
    r, c = np.unravel_index(int(np.argmax(dist)), dist.shape)
    x, y = placer.info.cell_to_world(np.array([r, c]))
    return (round(float(x), 3), round(float(y), 3))


def fig1_office() -> World:
    """The Fig. 1 office: a row of four-legged tables between a start (west) and goal (east)."""
    rng = np.random.default_rng(np.random.SeedSequence([1, 0xF161]))
    W, H = 9.0, 9.0
    walls, faces = _outer_walls(W, H)
    placer = _Placer(width=W, height=H, walls=walls)

    def meeting_table() -> Built:
        w, d, h, r = 1.6, 0.8, 0.74, 0.025
        hx, hy = w / 2 - 0.04 - r, d / 2 - 0.04 - r
        legs = [
            cylinder(f"leg_{i}", sx * hx, sy * hy, r, 0.0, h - 0.03)
            for i, (sx, sy) in enumerate(((-1, -1), (1, -1), (1, 1), (-1, 1)))
        ]
        return Built(
            [*legs, box("top", 0, 0, w, d, h - 0.03, h)],
            w,
            d,
            {"width": w, "depth": d, "height": h, "leg_radius": r},
        )

    # Three tables end to end along y at x = 4.5: the straight line from start to goal
    # passes under the middle one, between its legs.
    tables = []
    # The row leaves 1.7 m at either end, so a robot that knows the tops can go around.
    for yc in (FIG1_START[1] - 1.6, FIG1_START[1], FIG1_START[1] + 1.6):
        built = meeting_table()
        if not placer.try_place("table", built, (4.5, yc, np.pi / 2), gap=0.0):
            raise ScenarioError(f"fig1_office: the table at y = {yc} does not fit")
        tables.append((placer.items[-1], built))
    for item, built in (tables[0], tables[2]):
        _place_chairs_around(placer, item, built, rng, 2)
    desk_segments = faces[:2]  # south and north
    for seg, tpos in ((desk_segments[0], 0.15), (desk_segments[1], 0.85)):
        built = build("desk", rng)
        if placer.try_place("desk", built, _wall_pose(seg, tpos, built.depth), gap=0.0):
            _place_office_chair(placer, placer.items[-1], built, rng)
    for seg, tpos in ((desk_segments[1], 0.15), (desk_segments[0], 0.85)):
        built = build("shelf", rng)
        placer.try_place("shelf", built, _wall_pose(seg, tpos, built.depth), gap=0.0)
    return World(
        name="fig1_office",
        category="office",
        seed=0,
        width=W,
        height=H,
        walls=walls,
        items=placer.items,
        free_point=FIG1_START[:2],
    )

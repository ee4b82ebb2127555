"""Procedural furnished buildings: worlds whose 2D maps show only a slice of each obstacle.

``generate_world(category, seed)`` lays out a small building of two to four rooms (side by
side, around a corridor, or cut up by walls), joined by doorways that may hold an open door
or glass door, some interior walls glass, and furnishes each room from a recipe like a real
one: furniture against walls (back legs in the wall), in corners, in rows touching each
other (desks along a wall, back-to-back desk islands, tables end to end, kitchen runs, rows
of sinks), items touching (nightstands beside a bed), free-standing items, and the chairs,
stools and coffee tables that go with them. Every item is placed without overlap and without
cutting the robot's free space in two. The same category and seed always give the same world
(and the same ``world.json`` bytes), from one numpy Generator seeded by both. Splits fix which
seeds make up the train, validation, test and new-environment sets; ``fig1_office`` is the
named world of the Fig. 1 scenario, built by its own code path. ``world_layout`` gives the
rooms and doorways of a world. The world model itself (``World``, ``Item``, the world file) is
``sims.world``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from navstack.errors import ScenarioError
from navstack.grid import GridInfo
from sims.furniture import CATALOGUE, Built, build, glass_door
from sims.furniture import door as door_leaf
from sims.geometry import Part, box, convex_overlap, cylinder, rasterize, transform
from sims.world import Item, World

#: The room categories the generator furnishes; the index of a category seeds its worlds.
CATEGORIES = ("office", "kitchen", "living_room", "bedroom", "bathroom")


# ---------------------------------------------------------------------------------------------
# Splits. Seeds are fixed per category so every split is a documented, reproducible set.
# ---------------------------------------------------------------------------------------------

#: Seed ranges of the splits: train 0-99, validation 100-199, test 200-299, new environments
#: (held out for the retraining experiment) 300-399. Within a range, the first seeds are used.
SPLIT_SEED_START = {"train": 0, "val": 100, "test": 200, "new": 300}
#: Seeds in each split's range, per category.
SPLIT_RANGE = 100
#: Worlds per category in each split: 34 / 9 / 9 as in the paper, 1 new environment each.
SPLIT_COUNTS = {
    "train": {"office": 7, "kitchen": 7, "living_room": 7, "bedroom": 7, "bathroom": 6},
    "val": {"office": 2, "kitchen": 2, "living_room": 2, "bedroom": 2, "bathroom": 1},
    "test": {"office": 2, "kitchen": 2, "living_room": 2, "bedroom": 2, "bathroom": 1},
    "new": {"office": 1, "kitchen": 1, "living_room": 1, "bedroom": 1, "bathroom": 1},
}
NAMED_WORLDS = ("fig1_office",)
#: Start pose and goal of the Fig. 1 scenario, either side of the middle table.
FIG1_START = (1.5, 3.5, 0.0)
FIG1_GOAL = (7.5, 3.5)


def split_worlds(split: str, per_category: int | None = None) -> list[tuple[str, int]]:
    """The (category, seed) pairs of a split: ``train``, ``val``, ``test`` or ``new``.

    ``per_category=None`` gives the split's own counts (``SPLIT_COUNTS``: the paper's 34 / 9 /
    9); an integer K from 1 to 100 gives the first K seeds of every category's range, e.g.
    more training worlds than the paper's.
    """
    if split not in SPLIT_COUNTS:
        raise ScenarioError(f"unknown split {split!r}; known: {', '.join(SPLIT_COUNTS)}")
    if per_category is not None and (
        isinstance(per_category, bool)
        or not isinstance(per_category, (int, np.integer))
        or not 1 <= per_category <= SPLIT_RANGE
    ):
        raise ScenarioError(
            f"worlds per category must be an integer from 1 to {SPLIT_RANGE}, got {per_category!r}"
        )
    start = SPLIT_SEED_START[split]
    counts = (
        SPLIT_COUNTS[split] if per_category is None else dict.fromkeys(CATEGORIES, per_category)
    )
    return [(cat, start + i) for cat in CATEGORIES for i in range(int(counts[cat]))]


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


# -- the placer and wall helpers the Fig. 1 office is built with, as they were when its
# -- world.json was published: changing what they do changes that world, whose bytes
# -- tests/sims/test_worlds.py pins. The procedural worlds place with _WorldPlacer below.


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


# -- layout: rooms, interior walls and doorways ------------------------------------------------

#: Outer size of a world (width range, height range) in metres. The largest, ~90 m^2, maps
#: (``sims.mapping.explore_world``) in a few seconds. (benchmarks/bench_mapping.py patches the
#: office entry to time a 10 x 10 m office.)
_ROOM_SIZE = {
    "office": ((8.0, 11.0), (6.0, 8.5)),
    "kitchen": ((6.0, 8.5), (4.5, 6.5)),
    "living_room": ((7.0, 9.5), (5.0, 7.5)),
    "bedroom": ((6.0, 8.5), (4.5, 6.5)),
    "bathroom": ((4.5, 6.5), (3.4, 4.8)),
}
#: Rooms per world, a corridor included.
_ROOM_COUNT = {
    "office": (3, 4),
    "kitchen": (2, 3),
    "living_room": (2, 3),
    "bedroom": (2, 3),
    "bathroom": (2, 3),
}
#: Shortest side of a room (m).
_MIN_ROOM = {"office": 2.4, "kitchen": 2.2, "living_room": 2.4, "bedroom": 2.2, "bathroom": 1.6}
#: Layout kinds and their weights: a corridor with rooms off it, a suite of rooms side by
#: side, or rooms cut out of the floor plan by walls at random (a binary partition).
_LAYOUT_KINDS = {
    "office": (("corridor", 0.45), ("partition", 0.35), ("suite", 0.2)),
    "kitchen": (("corridor", 0.25), ("partition", 0.4), ("suite", 0.35)),
    "living_room": (("corridor", 0.3), ("partition", 0.4), ("suite", 0.3)),
    "bedroom": (("corridor", 0.4), ("partition", 0.35), ("suite", 0.25)),
    "bathroom": (("corridor", 0.5), ("partition", 0.2), ("suite", 0.3)),
}
#: What the other rooms of a world are (the largest room is the world's category).
_COMPANIONS = {
    "office": ("office", "office", "meeting"),
    "kitchen": ("dining", "kitchen", "living_room"),
    "living_room": ("dining", "living_room", "kitchen", "bedroom"),
    "bedroom": ("bedroom", "bathroom", "office"),
    "bathroom": ("bathroom",),
}
#: Chance that an interior wall is a glass partition (transparent panes, visible posts).
_GLASS_WALL = {"office": 0.35, "kitchen": 0.1, "living_room": 0.1, "bedroom": 0.0, "bathroom": 0.0}
CORRIDOR_WIDTH = (1.3, 1.8)
#: Clear width of a doorway (m); wide enough for the robot with GENERATOR_ROBOT_RADIUS.
DOOR_WIDTH = (0.85, 1.2)
#: Doorways keep this far from the ends of the wall they are in (m).
DOOR_MARGIN = 0.2
#: Glass walls have a visible post at least every this many metres.
GLASS_POST_SPACING = 1.2
GLASS_POST_WIDTH = 0.05


@dataclass(frozen=True)
class Room:
    """One room of a layout: its interior (inside the wall faces) and the recipe it is
    furnished by: a category, ``meeting``, ``dining`` or ``corridor``."""

    name: str
    use: str
    x0: float
    y0: float
    x1: float
    y1: float

    @property
    def area(self) -> float:
        return (self.x1 - self.x0) * (self.y1 - self.y0)

    def contains(self, x, y):
        """True (elementwise for arrays) for points inside the room's interior."""
        return (x > self.x0) & (x < self.x1) & (y > self.y0) & (y < self.y1)


@dataclass(frozen=True)
class Doorway:
    """An opening joining rooms ``rooms`` (indices) in an interior wall.

    The wall runs along ``along`` (``"x"`` or ``"y"``) on the centre line ``line``; the
    opening spans ``[lo, hi]`` along it. ``leaf`` is what hangs in it: ``"none"``, ``"door"``
    or ``"glass_door"`` (an open leaf, placed when it fits).
    """

    rooms: tuple[int, int]
    along: str
    line: float
    lo: float
    hi: float
    leaf: str

    @property
    def width(self) -> float:
        return self.hi - self.lo

    @property
    def centre(self) -> tuple[float, float]:
        c = (self.lo + self.hi) / 2
        return (c, self.line) if self.along == "x" else (self.line, c)


@dataclass(frozen=True)
class Layout:
    """The floor plan of a world: rooms, doorways between them, and every wall part."""

    kind: str
    width: float
    height: float
    rooms: tuple[Room, ...]
    doorways: tuple[Doorway, ...]
    walls: tuple[Part, ...]


@dataclass(frozen=True)
class _Cut:
    """An interior wall's centre line: along ``along`` at ``line``, from ``lo`` to ``hi``."""

    along: str
    line: float
    lo: float
    hi: float


Rect = tuple[float, float, float, float]


def _split(rect: Rect, along: str, line: float) -> tuple[Rect, Rect]:
    """The two rooms either side of a wall centred on ``line`` (low side first)."""
    x0, y0, x1, y1 = rect
    h = WALL_THICKNESS / 2
    if along == "x":
        return (x0, y0, x1, line - h), (x0, line + h, x1, y1)
    return (x0, y0, line - h, y1), (line + h, y0, x1, y1)


def _cut(rect: Rect, along: str, line: float) -> _Cut:
    x0, y0, x1, y1 = rect
    return _Cut(along, line, x0, x1) if along == "x" else _Cut(along, line, y0, y1)


def _divide(a: float, b: float, k: int, min_len: float, rng: np.random.Generator) -> list[float]:
    """Centre lines of the walls that cut [a, b] into up to ``k`` rooms of at least
    ``min_len`` metres each (fewer rooms where they do not fit)."""
    t = WALL_THICKNESS
    while k > 1 and (b - a) - (k - 1) * t < k * min_len:
        k -= 1
    spare = (b - a) - (k - 1) * t - k * min_len
    lengths = min_len + spare * rng.dirichlet(np.full(k, 2.0))
    lines, cur = [], a
    for ln in lengths[:-1]:
        cur += float(ln)
        lines.append(round(cur + t / 2, 3))
        cur = lines[-1] + t / 2
    return lines


def _partition(
    category: str, kind: str, n: int, W: float, H: float, rng: np.random.Generator
) -> tuple[list[Rect], list[bool], list[_Cut]]:
    """Rooms (interiors), which of them is a corridor, and the interior wall lines."""
    t = WALL_THICKNESS
    interior: Rect = (t, t, W - t, H - t)
    mn = _MIN_ROOM[category]
    long_x = W >= H
    along_long = "x" if long_x else "y"  # walls along the long axis
    across_long = "y" if long_x else "x"
    rooms: list[Rect] = []
    corridor: list[bool] = []
    cuts: list[_Cut] = []

    def cross_split(rect: Rect, k: int) -> None:
        """Cut ``rect`` into k rooms by walls across the long axis."""
        lo, hi = (rect[0], rect[2]) if long_x else (rect[1], rect[3])
        pieces = [rect]
        for line in _divide(lo, hi, k, mn, rng):
            last = pieces.pop()
            cuts.append(_cut(last, across_long, line))
            pieces += list(_split(last, across_long, line))
        rooms.extend(pieces)
        corridor.extend([False] * len(pieces))

    if kind == "corridor":
        lo_c, hi_c = CORRIDOR_WIDTH if category != "bathroom" else (1.2, 1.5)
        cw = round(float(rng.uniform(lo_c, hi_c)), 3)
        a, b = (interior[1], interior[3]) if long_x else (interior[0], interior[2])
        middle = n >= 3 and (b - a) >= 2 * mn + cw + 2 * t and rng.random() < 0.4
        if middle:
            w1 = float(rng.uniform(mn, (b - a) - cw - 2 * t - mn))
            l1 = round(a + w1 + t / 2, 3)
            l2 = round(l1 + t + cw, 3)
            low, rest = _split(interior, along_long, l1)
            mid, high = _split(rest, along_long, l2)
            cuts += [_cut(interior, along_long, l1), _cut(rest, along_long, l2)]
            rooms.append(mid)
            corridor.append(True)
            k1 = max(1, (n - 1) // 2)
            cross_split(low, k1)
            cross_split(high, max(1, n - 1 - k1))
        else:
            if rng.random() < 0.5:
                line = round(a + cw + t / 2, 3)
                corr, strip = _split(interior, along_long, line)
            else:
                line = round(b - cw - t / 2, 3)
                strip, corr = _split(interior, along_long, line)
            cuts.append(_cut(interior, along_long, line))
            rooms.append(corr)
            corridor.append(True)
            cross_split(strip, max(1, n - 1))
    elif kind == "suite":
        cross_split(interior, n)
    else:  # partition: split the largest room that can be split, across its longer side
        rects = [interior]
        while len(rects) < n:
            order = sorted(range(len(rects)), key=lambda i: -_area(rects[i]))
            for i in order:
                x0, y0, x1, y1 = rects[i]
                along = "y" if (x1 - x0) >= (y1 - y0) else "x"  # the wall across the long side
                lo, hi = (x0, x1) if along == "y" else (y0, y1)
                if hi - lo >= 2 * mn + t:
                    u = float(rng.uniform(0.35, 0.65))
                    line = round(min(max(lo + u * (hi - lo), lo + mn + t / 2), hi - mn - t / 2), 3)
                    cuts.append(_cut(rects[i], along, line))
                    rects[i : i + 1] = list(_split(rects[i], along, line))
                    break
            else:
                break
        rooms.extend(rects)
        corridor.extend([False] * len(rects))
    return rooms, corridor, cuts


def _area(r: Rect) -> float:
    return (r[2] - r[0]) * (r[3] - r[1])


def _shared_walls(rooms: list[Rect]) -> list[tuple[int, int, str, float, float, float]]:
    """Pairs of rooms one wall apart: (i, j, along, line, lo, hi) with the shared span."""
    t, eps = WALL_THICKNESS, 1e-6
    out = []
    for i, a in enumerate(rooms):
        for j, b in enumerate(rooms):
            if j <= i:
                continue
            for lo_r, hi_r, along in ((a, b, "x"), (b, a, "x"), (a, b, "y"), (b, a, "y")):
                if along == "x" and abs(lo_r[3] + t - hi_r[1]) < eps:
                    span = (max(a[0], b[0]), min(a[2], b[2]))
                    line = lo_r[3] + t / 2
                elif along == "y" and abs(lo_r[2] + t - hi_r[0]) < eps:
                    span = (max(a[1], b[1]), min(a[3], b[3]))
                    line = lo_r[2] + t / 2
                else:
                    continue
                if span[1] - span[0] >= DOOR_WIDTH[0] + 2 * DOOR_MARGIN:
                    out.append((i, j, along, round(line, 6), span[0], span[1]))
    return out


def _choose_doorways(
    category: str,
    rooms: list[Rect],
    corridor: list[bool],
    glass_lines: set[tuple[str, float]],
    rng: np.random.Generator,
) -> list[Doorway] | None:
    """Doorways joining every room (a random spanning tree, the corridor's first, plus a few
    more); None when the rooms cannot all be joined."""
    walls = _shared_walls(rooms)
    order = list(rng.permutation(len(walls)))
    order.sort(key=lambda k: not (corridor[walls[k][0]] or corridor[walls[k][1]]))
    parent = list(range(len(rooms)))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    chosen = []
    for k in order:
        i, j = walls[k][:2]
        if find(i) != find(j):
            parent[find(i)] = find(j)
            chosen.append(k)
        elif rng.random() < 0.2:  # a second way round
            chosen.append(k)
    if len({find(i) for i in range(len(rooms))}) != 1:
        return None
    doors = []
    for k in sorted(chosen):
        i, j, along, line, lo, hi = walls[k]
        room_span = hi - lo - 2 * DOOR_MARGIN
        double = category == "office" and room_span >= 1.8 and rng.random() < 0.15
        w = float(
            rng.uniform(1.4, 1.8)
            if double
            else rng.uniform(DOOR_WIDTH[0], min(DOOR_WIDTH[1], room_span))
        )
        c = float(rng.uniform(lo + DOOR_MARGIN + w / 2, hi - DOOR_MARGIN - w / 2))
        glass = (along, line) in glass_lines
        p = rng.random()
        if double:
            leaf = "none"
        elif glass:
            leaf = "glass_door" if p < 0.65 else "none"
        elif category == "office":
            leaf = "door" if p < 0.45 else ("glass_door" if p < 0.6 else "none")
        else:
            leaf = "door" if p < 0.5 else ("glass_door" if p < 0.55 else "none")
        doors.append(Doorway((i, j), along, line, c - w / 2, c + w / 2, leaf))
    return doors


def _wall_parts(cuts: list[_Cut], glass: list[bool], doors: list[Doorway]) -> list[Part]:
    """Interior walls: each cut minus its doorways, solid or glass (panes between posts)."""
    t, z = WALL_THICKNESS, WALL_HEIGHT
    parts: list[Part] = []

    def piece(name: str, a: float, b: float, cut: _Cut, transparent: bool = False) -> Part:
        c, ln = (a + b) / 2, b - a
        if cut.along == "x":
            return box(name, c, cut.line, ln, t, 0.0, z, transparent=transparent)
        return box(name, cut.line, c, t, ln, 0.0, z, transparent=transparent)

    for k, cut in enumerate(cuts):
        openings = sorted(
            (d.lo, d.hi)
            for d in doors
            if d.along == cut.along and abs(d.line - cut.line) < 1e-6 and cut.lo < d.lo < cut.hi
        )
        spans, cur = [], cut.lo
        for a, b in openings:
            spans.append((cur, a))
            cur = b
        spans.append((cur, cut.hi))
        for i, (a, b) in enumerate(spans):
            if b - a < 1e-6:
                continue
            if not glass[k]:
                parts.append(piece(f"wall_{k}_{i}", a, b, cut))
                continue
            pw = GLASS_POST_WIDTH
            if b - a < 2 * pw + 0.05:  # too short for a pane: a solid stub
                parts.append(piece(f"glass_post_{k}_{i}_0", a, b, cut))
                continue
            n_panes = max(1, math.ceil((b - a - pw) / GLASS_POST_SPACING))
            posts = [a + m * (b - a - pw) / n_panes for m in range(n_panes + 1)]
            for m, p in enumerate(posts):
                parts.append(piece(f"glass_post_{k}_{i}_{m}", p, p + pw, cut))
            for m in range(n_panes):
                parts.append(
                    piece(f"glass_wall_{k}_{i}_{m}", posts[m] + pw, posts[m + 1], cut, True)
                )
    return parts


def _layout(category: str, rng: np.random.Generator) -> Layout:
    """A world's floor plan, drawn first from the world's generator."""
    (wl, wh), (hl, hh) = _ROOM_SIZE[category]
    kinds, weights = zip(*_LAYOUT_KINDS[category], strict=True)
    for _attempt in range(20):
        W = round(float(rng.uniform(wl, wh)), 2)
        H = round(float(rng.uniform(hl, hh)), 2)
        kind = str(rng.choice(kinds, p=np.asarray(weights) / sum(weights)))
        lo, hi = _ROOM_COUNT[category]
        n = int(rng.integers(lo, hi + 1))
        rects, corridor, cuts = _partition(category, kind, n, W, H, rng)
        if len(rects) < 2:
            continue
        glass = [bool(rng.random() < _GLASS_WALL[category]) for _ in cuts]
        glass_lines = {(c.along, round(c.line, 6)) for c, g in zip(cuts, glass, strict=True) if g}
        doors = _choose_doorways(category, rects, corridor, glass_lines, rng)
        if doors is None:
            continue
        uses = _room_uses(category, rects, corridor, rng)
        walls, _ = _outer_walls(W, H)
        walls += _wall_parts(cuts, glass, doors)
        rooms = tuple(
            Room("corridor" if c else f"room_{i}", u, *(round(v, 6) for v in r))
            for i, (r, c, u) in enumerate(zip(rects, corridor, uses, strict=True))
        )
        return Layout(kind, W, H, rooms, tuple(doors), tuple(walls))
    raise ScenarioError(f"{category}: no floor plan after 20 tries")  # pragma: no cover


def _room_uses(
    category: str, rects: list[Rect], corridor: list[bool], rng: np.random.Generator
) -> list[str]:
    """The recipe of each room: the largest is the world's category, the rest companions."""
    uses = ["corridor" if c else "" for c in corridor]
    order = sorted(
        (i for i in range(len(rects)) if not corridor[i]), key=lambda i: -_area(rects[i])
    )
    for rank, i in enumerate(order):
        use = category if rank == 0 else str(rng.choice(_COMPANIONS[category]))
        if use == "bathroom" and category != "bathroom" and _area(rects[i]) > 14.0:
            use = category
        uses[i] = use
    return uses


def world_layout(category: str, seed: int) -> Layout:
    """The floor plan of ``generate_world(category, seed)``: its rooms and doorways."""
    return _layout(category, _world_rng(category, seed))


def _world_rng(category: str, seed: int) -> np.random.Generator:
    if category not in CATEGORIES:
        raise ScenarioError(
            f"unknown world category {category!r}; known: {', '.join(CATEGORIES + NAMED_WORLDS)}"
        )
    return np.random.default_rng(
        np.random.SeedSequence([int(seed), CATEGORIES.index(category), 0x5EED])
    )


# -- furnishing ------------------------------------------------------------------------------

#: Items against a wall stand this far from it (m): their back legs merge with it in a map.
WALL_GAP = 0.005
#: Clearance kept around free-standing items (m).
FREE_GAP = 0.05
#: Tries per item or group before the recipe moves on.
ATTEMPTS = 20
#: Floor (m^2) a free-standing item or row may leave too narrow for the robot to sweep: it
#: stands clear of walls and other furniture or touches them, rarely 20 cm from them.
MAX_UNSWEPT = 0.3
#: Doorways keep this much floor clear in front of them, each side (m).
DOOR_CLEAR = 0.6

#: Recipe entries: (arrangement, type or alternatives, min count, max count, group min, group
#: max). Arrangements: ``wall`` (back against a wall, sometimes in a corner), ``corner``
#: (touching two walls), ``wall_row`` (a row touching side by side along a wall),
#: ``kitchen_run`` (counters and a fridge touching along a wall), ``row`` (free-standing, end
#: to end, sometimes back to back), ``wall_perp`` (one end at a wall, like a shower screen),
#: ``free``. Tables bring chairs, desks an office chair, sofas a coffee table and side tables,
#: beds nightstands (see ``_followers``).
_Entry = tuple[str, str | tuple[str, ...], int, int, int, int]
#: Recipe per room use: (reference area in m^2, entries). Optional entries (min 0) are
#: thinned out in rooms smaller than the reference.
_RECIPES: dict[str, tuple[float, list[_Entry]]] = {
    "office": (
        25.0,
        [
            ("wall_row", "leg_desk", 0, 1, 2, 4),
            ("row", "leg_desk", 0, 1, 1, 3),
            ("wall_row", "desk", 0, 1, 2, 3),
            ("wall", "desk", 0, 1, 1, 1),
            ("corner", "corner_desk", 0, 1, 1, 1),
            ("wall_row", "shelf", 1, 1, 1, 3),
            ("corner", ("shelf", "wardrobe", "open_rack"), 0, 1, 1, 1),
            ("row", "table", 0, 1, 1, 3),
            ("wall_row", ("wall_table", "wall_table", "bench"), 0, 1, 1, 3),
            (
                "wall",
                ("console", "wall_cabinet", "sideboard", "open_rack", "wall_table", "bench"),
                0, 2, 1, 1,
            ),
            ("wall_perp", "glass_partition", 0, 1, 1, 1),
            (
                "free",
                ("pedestal_table", "high_table", "counter", "low_platform", "stool", "chair"),
                0, 2, 1, 1,
            ),
            ("free", "office_chair", 0, 1, 1, 1),
        ],
    ),
    "meeting": (
        14.0,
        [
            ("row", ("table", "table", "dining_table"), 1, 1, 1, 3),
            ("wall_row", "wall_table", 0, 1, 1, 2),
            ("wall", ("console", "sideboard", "wall_table", "bench", "wall_cabinet"), 0, 2, 1, 1),
            ("corner", ("shelf", "open_rack"), 0, 1, 1, 1),
            ("free", ("high_table", "pedestal_table", "stool", "low_platform"), 0, 1, 1, 1),
        ],
    ),
    "kitchen": (
        18.0,
        [
            ("kitchen_run", "kitchen_counter", 1, 1, 1, 3),
            ("corner", ("kitchen_counter", "shelf", "fridge"), 0, 1, 1, 1),
            ("free", "kitchen_island", 0, 1, 1, 1),
            ("wall_row", "wall_table", 0, 1, 1, 2),
            ("wall", ("bench", "wall_cabinet", "sink", "open_rack"), 0, 2, 1, 1),
            ("row", ("dining_table", "table"), 0, 1, 1, 2),
            ("free", ("bar_stool", "stool", "pedestal_table", "high_table"), 0, 2, 1, 1),
        ],
    ),
    "dining": (
        16.0,
        [
            ("row", ("table", "dining_table"), 1, 1, 1, 2),
            ("wall_row", ("wall_table", "bench"), 0, 1, 1, 2),
            ("wall", ("sideboard", "console", "shelf"), 0, 2, 1, 1),
            ("corner", ("shelf", "open_rack"), 0, 1, 1, 1),
            ("free", ("pedestal_table", "high_table", "chair", "stool"), 0, 1, 1, 1),
        ],
    ),
    "living_room": (
        22.0,
        [
            ("wall", "sofa", 1, 1, 1, 1),
            ("wall", "sideboard", 0, 1, 1, 1),
            ("wall_row", "shelf", 0, 1, 1, 3),
            ("corner", ("shelf", "open_rack"), 0, 1, 1, 1),
            ("wall", ("console", "bench", "open_rack", "wall_table", "wall_cabinet"), 0, 2, 1, 1),
            (
                "free",
                ("armchair", "ottoman", "low_platform", "side_table", "pedestal_table"),
                1, 3, 1, 1,
            ),
            ("row", ("table", "dining_table"), 0, 1, 1, 2),
        ],
    ),
    "bedroom": (
        14.0,
        [
            ("wall", ("bed", "bed", "low_bed"), 1, 1, 1, 1),
            ("wall_row", "wardrobe", 0, 1, 1, 2),
            ("corner", ("wardrobe", "shelf"), 0, 1, 1, 1),
            ("wall", ("leg_desk", "desk", "wall_table", "console"), 0, 1, 1, 1),
            ("wall", ("shelf", "open_rack", "wall_cabinet"), 0, 1, 1, 1),
            (
                "free",
                ("chair", "office_chair", "side_table", "ottoman", "low_platform"),
                0, 2, 1, 1,
            ),
        ],
    ),
    "bathroom": (
        6.0,
        [
            ("wall_row", "sink", 1, 1, 1, 2),
            ("wall", "toilet", 1, 1, 1, 1),
            ("corner", ("bathtub", "shower"), 0, 1, 1, 1),
            ("wall_perp", "glass_partition", 0, 1, 1, 1),
            ("wall", ("wall_cabinet", "open_rack", "bench", "console"), 0, 2, 1, 1),
            ("free", "stool", 0, 1, 1, 1),
        ],
    ),
    "corridor": (
        8.0,
        [
            (
                "wall",
                ("bench", "console", "open_rack", "wall_cabinet", "shelf", "wall_table"),
                0, 2, 1, 1,
            ),
        ],
    ),
}  # fmt: skip
#: Wall storage that often stands side by side, touching.
_STORAGE = ("shelf", "open_rack", "wardrobe", "sideboard")
#: Free-standing types that keep a walkway (m) to the walls of their room.
_WALKWAY = {"kitchen_island": 0.8, "counter": 0.6}
#: Types a free placement turns to any heading; the rest stand square to the room.
_ANY_HEADING = ("chair", "office_chair", "bar_stool", "armchair", "stool", "ottoman")

Pose = tuple[float, float, float]


@dataclass(frozen=True)
class _Face:
    """A stretch of wall face in a room, ``nx, ny`` pointing into the room. It runs along an
    item's local +x when the item's back is against it; its ends may be room corners."""

    x0: float
    y0: float
    x1: float
    y1: float
    nx: float
    ny: float
    start_corner: bool
    end_corner: bool

    @property
    def length(self) -> float:
        return float(math.hypot(self.x1 - self.x0, self.y1 - self.y0))

    def pose(self, s: float, depth: float, off: float = WALL_GAP) -> Pose:
        """Pose of an item of ``depth`` whose back centre is at ``s`` metres along the face."""
        L = self.length
        px = self.x0 + s / L * (self.x1 - self.x0)
        py = self.y0 + s / L * (self.y1 - self.y0)
        d = depth / 2 + off
        return (px + self.nx * d, py + self.ny * d, math.atan2(self.ny, self.nx) - math.pi / 2)


def _faces(room: Room, doorways: tuple[Doorway, ...]) -> list[_Face]:
    """The room's wall faces less its doorways (and 5 cm either side of them)."""
    x0, y0, x1, y1 = room.x0, room.y0, room.x1, room.y1
    h = WALL_THICKNESS / 2
    sides = (  # start, end, normal, the wall's (along, centre line)
        ((x0, y0), (x1, y0), (0.0, 1.0), ("x", y0 - h)),
        ((x1, y0), (x1, y1), (-1.0, 0.0), ("y", x1 + h)),
        ((x1, y1), (x0, y1), (0.0, -1.0), ("x", y1 + h)),
        ((x0, y1), (x0, y0), (1.0, 0.0), ("y", x0 - h)),
    )
    out = []
    for (ax, ay), (bx, by), (nx, ny), (along, line) in sides:
        L = math.hypot(bx - ax, by - ay)
        start = ax if along == "x" else ay
        sign = 1.0 if ((bx - ax) if along == "x" else (by - ay)) > 0 else -1.0
        cuts = []
        for d in doorways:
            if d.along == along and abs(d.line - line) < 1e-6:
                s0, s1 = sorted(((d.lo - 0.05 - start) * sign, (d.hi + 0.05 - start) * sign))
                if s1 > 0 and s0 < L:
                    cuts.append((max(s0, 0.0), min(s1, L)))
        cur = 0.0
        for s0, s1 in [*sorted(cuts), (L, L)]:
            if s0 - cur >= 0.3:
                p = (ax + (bx - ax) * cur / L, ay + (by - ay) * cur / L)
                q = (ax + (bx - ax) * s0 / L, ay + (by - ay) * s0 / L)
                out.append(_Face(*p, *q, nx, ny, cur == 0.0, s0 == L))
            cur = max(cur, s1)
    return out


def _compose(pose: Pose, lx: float, ly: float, dth: float = 0.0) -> Pose:
    """The pose at (lx, ly, dth) in the frame of ``pose``."""
    x, y, th = pose
    c, s = math.cos(th), math.sin(th)
    return (x + c * lx - s * ly, y + s * lx + c * ly, th + dth)


class _WorldPlacer(_Placer):
    """The placer of the procedural worlds: groups of items placed at once (rows touching),
    clear floor kept in front of doorways, and a bounding-box test before the exact one."""

    def __init__(self, *, width: float, height: float, walls: list[Part]) -> None:
        super().__init__(width=width, height=height, walls=walls)
        self._bbs = [fp.bbox() for fp in self.footprints]
        self.built: list[Built] = []
        self._unswept_now: int | None = None

    def _unswept(self, collidable: np.ndarray, region: np.ndarray) -> int:
        """Obstacle-free cells the robot's body never sweeps from the reachable ``region``:
        slivers between items and walls too narrow to drive into."""
        far = self._ndi.distance_transform_edt(~region) * PLACEMENT_RESOLUTION
        swept = far <= GENERATOR_ROBOT_RADIUS + PLACEMENT_RESOLUTION
        return int(np.count_nonzero(~collidable & ~swept))

    def _blocked(self, fp: Part) -> bool:
        x0, y0, x1, y1 = fp.bbox()
        eps = 1e-6
        for (a0, b0, a1, b1), other in zip(self._bbs, self.footprints, strict=True):
            near = x0 < a1 - eps and a0 < x1 - eps and y0 < b1 - eps and b0 < y1 - eps
            if near and convex_overlap(fp, other):
                return True
        return False

    def keep_clear(self, fp: Part) -> None:
        """Floor no later item may take (not an obstacle itself)."""
        self.footprints.append(fp)
        self._bbs.append(fp.bbox())

    def place_group(
        self,
        members: list[tuple[str, Built, Pose]],
        *,
        gap: float,
        max_unswept: float | None = None,
    ) -> bool:
        """Place every member or none: none may overlap what is placed (members may touch
        each other), together they may cut off no free space, and (``max_unswept``, m^2)
        they may leave at most that much new floor too narrow for the robot to sweep."""
        fps = []
        W, H = self.info.size_m
        for _, built, pose in members:
            fp = transform(
                box("fp", 0, 0, built.width + 2 * gap, built.depth + 2 * gap, 0, 1), *pose
            )
            bx0, by0, bx1, by1 = fp.bbox()
            if bx0 < 0 or by0 < 0 or bx1 > W or by1 > H or self._blocked(fp):
                return False
            fps.append(fp)
        parts = [[transform(p, *pose) for p in built.parts] for _, built, pose in members]
        new = [p for ps in parts for p in ps if p.robot_collidable(0.0, 1.1)]
        coll = self.collidable | rasterize(new, self.info)
        region, regions = self._largest_cfree(coll)
        if regions != 1:
            return False
        if max_unswept is not None:
            if self._unswept_now is None:
                self._unswept_now = self._unswept(
                    self.collidable, self._largest_cfree(self.collidable)[0]
                )
            unswept = self._unswept(coll, region)
            if (unswept - self._unswept_now) * PLACEMENT_RESOLUTION**2 > max_unswept:
                return False
        self.collidable = coll
        self._unswept_now = unswept if max_unswept is not None else None
        for fp, ps, (type_name, built, pose) in zip(fps, parts, members, strict=True):
            self.keep_clear(fp)
            self.items.append(Item(type=type_name, pose=pose, parts=ps, params=built.params))
            self.built.append(built)
        return True

    def try_place(
        self, type_name: str, built, pose: tuple[float, float, float], *, gap: float = 0.03
    ) -> bool:
        return self.place_group([(type_name, built, pose)], gap=gap)

    def last(self, n: int) -> list[tuple[Item, Built]]:
        return list(zip(self.items[-n:], self.built[-n:], strict=True))


def _pick(types: str | tuple[str, ...], rng: np.random.Generator) -> str:
    return types if isinstance(types, str) else str(types[int(rng.integers(len(types)))])


def _corner_end(built: Built) -> str | None:
    """Which end of a wall face a sided corner item needs: its return or screen at its left
    (-x) goes at the face's start corner, at its right at the end."""
    side = built.params.get("return_side", built.params.get("screen_side"))
    if side is None:
        return None
    return "start" if side < 0 else "end"


def _arrange(
    placer: _WorldPlacer,
    room: Room,
    faces: list[_Face],
    arrangement: str,
    types: str | tuple[str, ...],
    n_range: tuple[int, int],
    rng: np.random.Generator,
) -> list[tuple[Item, Built]]:
    """Place one item or group by ``arrangement``; the placed (item, built) pairs or []."""
    lengths = np.array([f.length for f in faces])
    for _attempt in range(ATTEMPTS):
        type_name = _pick(types, rng)
        n = int(rng.integers(n_range[0], n_range[1] + 1))
        built = build(type_name, rng)
        members: list[tuple[str, Built, Pose]]
        gap = 0.0
        if arrangement in ("wall", "corner", "wall_row", "kitchen_run", "wall_perp"):
            if not faces:
                return []
            face = faces[int(rng.choice(len(faces), p=lengths / lengths.sum()))]
            L = face.length
            if arrangement == "wall_perp":
                if built.depth + 0.2 > L:
                    continue
                s = float(rng.uniform(built.depth / 2 + 0.1, L - built.depth / 2 - 0.1))
                px, py, th = face.pose(s, 0.0, 0.0)
                d = built.width / 2 + WALL_GAP
                members = [
                    (type_name, built, (px + face.nx * d, py + face.ny * d, th + math.pi / 2))
                ]
            else:
                row = [(type_name, built)]
                if arrangement == "wall_row":  # identical units side by side
                    row *= n
                elif arrangement == "kitchen_run":  # counters, and a fridge at one end
                    row += [(type_name, build(type_name, rng)) for _ in range(n - 1)]
                    fridge = ("fridge", build("fridge", rng))
                    row = [*row, fridge] if rng.random() < 0.5 else [fridge, *row]
                total = sum(b.width for _, b in row)
                if total + 2 * WALL_GAP > L:
                    continue
                need = _corner_end(built) if arrangement == "corner" else None
                corners = [
                    e
                    for e, ok in (("start", face.start_corner), ("end", face.end_corner))
                    if ok and need in (None, e)
                ]
                snap = arrangement == "corner" or rng.random() < 0.3
                if arrangement == "corner" and not corners:
                    continue
                if snap and corners:
                    end = corners[int(rng.integers(len(corners)))]
                    s0 = WALL_GAP if end == "start" else L - total - WALL_GAP
                else:
                    s0 = float(rng.uniform(WALL_GAP, L - total - WALL_GAP))
                members, s = [], s0
                for name, b in row:
                    members.append((name, b, face.pose(s + b.width / 2, b.depth)))
                    s += b.width
        elif arrangement == "row":
            double = rng.random() < 0.35
            w, d = built.width, built.depth
            margin = max(n * w, 2 * d if double else d) / 2 + FREE_GAP
            if room.x1 - room.x0 <= 2 * margin or room.y1 - room.y0 <= 2 * margin:
                continue
            centre = (
                float(rng.uniform(room.x0 + margin, room.x1 - margin)),
                float(rng.uniform(room.y0 + margin, room.y1 - margin)),
                float(rng.choice([0.0, math.pi / 2]) + rng.normal(0, 0.03)),
            )
            members = []
            for i in range(n):
                lx = (i - (n - 1) / 2) * w
                if not double:
                    members.append((type_name, built, _compose(centre, lx, 0.0)))
                    continue
                # Back to back: desks face away from each other, tables just stand in two rows.
                flip = math.pi if CATALOGUE[type_name].placement == "wall" else 0.0
                members.append((type_name, built, _compose(centre, lx, d / 2)))
                members.append((type_name, built, _compose(centre, lx, -d / 2, flip)))
            gap = FREE_GAP
        else:  # free
            size = max(built.width, built.depth)
            margin = size / 2 + FREE_GAP + _WALKWAY.get(type_name, 0.0)
            if room.x1 - room.x0 <= 2 * margin or room.y1 - room.y0 <= 2 * margin:
                continue
            heading = (
                rng.uniform(0, 2 * math.pi)
                if type_name in _ANY_HEADING
                else rng.choice([0.0, math.pi / 2]) + rng.normal(0, 0.15 if size < 1.2 else 0.03)
            )
            pose = (
                float(rng.uniform(room.x0 + margin, room.x1 - margin)),
                float(rng.uniform(room.y0 + margin, room.y1 - margin)),
                float(heading),
            )
            members = [(type_name, built, pose)]
            gap = FREE_GAP
        free = arrangement in ("row", "free")
        if placer.place_group(members, gap=gap, max_unswept=MAX_UNSWEPT if free else None):
            return placer.last(len(members))
    return []


def _in_front(
    placer: _WorldPlacer,
    anchor: Item,
    abuilt: Built,
    type_name: str,
    rng: np.random.Generator,
    *,
    n: int = 1,
    dist: tuple[float, float] = (0.05, 0.2),
    facing: bool = True,
) -> None:
    """Up to ``n`` items in front of ``anchor`` (its +y side), spread along its width;
    ``facing`` turns them towards it (chairs, stools)."""
    for k in range(n):
        b = build(type_name, rng)
        u = ((k + 0.5) / n - 0.5) * abuilt.width + float(rng.normal(0, 0.03))
        ly = abuilt.depth / 2 + b.depth / 2 + float(rng.uniform(*dist))
        turn = math.pi + float(rng.normal(0, 0.15)) if facing else float(rng.normal(0, 0.05))
        placer.try_place(type_name, b, _compose(anchor.pose, u, ly, turn), gap=0.02)


def _beside(
    placer: _WorldPlacer, anchor: Item, abuilt: Built, type_name: str, side: float, rng
) -> None:
    """An item beside ``anchor``, backs aligned, touching it or a few cm away."""
    b = build(type_name, rng)
    gap = 0.0 if rng.random() < 0.5 else float(rng.uniform(0.005, 0.05))
    lx = side * (abuilt.width / 2 + b.width / 2 + gap)
    ly = -abuilt.depth / 2 + b.depth / 2
    placer.try_place(type_name, b, _compose(anchor.pose, lx, ly), gap=0.0)


def _followers(placer: _WorldPlacer, placed: list[tuple[Item, Built]], rng) -> None:
    """What goes with what was just placed: chairs at tables, nightstands by beds, ..."""
    for item, built in placed:
        t = item.type
        if t in ("table", "dining_table"):
            _place_chairs_around(placer, item, built, rng, int(rng.integers(1, 5)))
        elif t in ("desk", "leg_desk", "corner_desk"):
            if rng.random() < 0.85:
                _place_office_chair(placer, item, built, rng)
        elif t == "wall_table":
            seat = "stool" if rng.random() < 0.3 else "chair"
            _in_front(placer, item, built, seat, rng, n=int(rng.integers(0, 4)))
        elif t in ("kitchen_island", "counter"):
            lo = 1 if t == "kitchen_island" else 0
            _in_front(placer, item, built, "bar_stool", rng, n=int(rng.integers(lo, 4)))
        elif t == "sofa":
            if rng.random() < 0.8:
                _in_front(placer, item, built, "coffee_table", rng, dist=(0.35, 0.5), facing=False)
            for side in (-1.0, 1.0):
                if rng.random() < 0.4:
                    _beside(placer, item, built, "side_table", side, rng)
        elif t in _STORAGE and rng.random() < 0.25:
            _beside(placer, item, built, _pick(_STORAGE, rng), float(rng.choice([-1.0, 1.0])), rng)
        elif t in ("bed", "low_bed"):
            sides = [-1.0, 1.0] if rng.random() < 0.5 else [float(rng.choice([-1.0, 1.0]))]
            for side in sides:
                _beside(placer, item, built, "nightstand", side, rng)
            if rng.random() < 0.3:
                foot = "bench" if rng.random() < 0.5 else "ottoman"
                _in_front(placer, item, built, foot, rng, dist=(0.0, 0.2), facing=False)


def _hang_doors(placer: _WorldPlacer, layout: Layout, rng: np.random.Generator) -> None:
    """Open leaves in the doorways that have one (when they fit), then keep each doorway's
    floor clear."""
    t = WALL_THICKNESS
    for door in layout.doorways:
        if door.leaf != "none":
            built = _leaf(door, rng)
            hinge_lo = rng.random() < 0.5
            side = 1.0 if rng.random() < 0.5 else -1.0
            angles = [float(rng.uniform(85, 95)), float(rng.uniform(150, 178))]
            if rng.random() < 0.5:
                angles.reverse()
            for deg in angles:
                pose = _leaf_pose(door, built, hinge_lo, side, math.radians(deg))
                if placer.try_place(door.leaf, built, pose, gap=0.0):
                    break
    for door in layout.doorways:
        cx, cy = door.centre
        along, across = door.width + 0.1, t + 2 * DOOR_CLEAR
        sx, sy = (along, across) if door.along == "x" else (across, along)
        placer.keep_clear(box("doorway", cx, cy, sx, sy, 0.0, 1.0))


def _leaf(door: Doorway, rng: np.random.Generator) -> Built:
    """The doorway's leaf, 2 cm narrower than its opening."""
    make = glass_door if door.leaf == "glass_door" else door_leaf
    return make(rng, width=round(door.width - 0.02, 6))


def _leaf_pose(door: Doorway, built: Built, hinge_lo: bool, side: float, phi: float) -> Pose:
    """Pose of a leaf hinged at one jamb on the ``side`` face, open by ``phi`` (pi/2: square
    to the wall; near pi: folded back against it)."""
    t = WALL_THICKNESS
    a = door.lo + 0.01 if hinge_lo else door.hi - 0.01
    u = 1.0 if hinge_lo else -1.0  # from the hinge across the opening
    if door.along == "x":
        hinge, uu, vv = (a, door.line + side * t / 2), (u, 0.0), (0.0, side)
    else:
        hinge, uu, vv = (door.line + side * t / 2, a), (0.0, u), (side, 0.0)
    c, s = math.cos(phi), math.sin(phi)
    dx, dy = c * uu[0] + s * vv[0], c * uu[1] + s * vv[1]  # along the leaf
    tx, ty = s * uu[0] - c * vv[0], s * uu[1] - c * vv[1]  # across it, into the room
    L, th = built.width, built.depth
    return (
        hinge[0] + dx * L / 2 + tx * th / 2,
        hinge[1] + dy * L / 2 + ty * th / 2,
        math.atan2(dy, dx),
    )


def _furnish(placer: _WorldPlacer, room: Room, layout: Layout, rng: np.random.Generator) -> None:
    """Furnish one room by its recipe, in recipe order (big and wall items first)."""
    ref_area, entries = _RECIPES[room.use]
    faces = _faces(room, layout.doorways)
    scale = min(1.0, room.area / ref_area)
    for arrangement, types, lo, hi, g_lo, g_hi in entries:
        count = int(rng.integers(lo, hi + 1))
        keep = rng.random(count) < scale
        for k in range(count):
            if k >= lo and not keep[k]:
                continue
            placed = _arrange(placer, room, faces, arrangement, types, (g_lo, g_hi), rng)
            _followers(placer, placed, rng)


def generate_world(category: str, seed: int) -> World:
    """A furnished building of ``category``; the same category and seed give the same world."""
    if category == "fig1_office":
        return fig1_office()
    rng = _world_rng(category, seed)
    layout = _layout(category, rng)
    placer = _WorldPlacer(width=layout.width, height=layout.height, walls=list(layout.walls))
    _hang_doors(placer, layout, rng)
    for room in layout.rooms:
        _furnish(placer, room, layout, rng)
    return World(
        name=f"{category}_{int(seed)}",
        category=category,
        seed=int(seed),
        width=layout.width,
        height=layout.height,
        walls=list(layout.walls),
        items=placer.items,
        free_point=_free_point(placer),
    )


# -- chairs at tables and desks (the Fig. 1 office draws its chairs with these too) -----------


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
    W, H = 9.0, 7.0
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
    # The row leaves 1.1 m at either end, so a robot that knows the tops can go around.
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

"""The robot's experience: how it is labelled, and the store that keeps it on disk.

A bump is a collision example at the impact point, oriented into the obstacle
(:func:`bump_example`); every second of collision-free driving gives two free examples
(:func:`free_points`, :class:`FreeLabeller`). One rule for the navigator and for simulated
data collection alike (DESIGN.md 6).

The store is append-only JSON lines, flushed and fsynced on every write, so a crash loses at
most the example being written; a torn last line is skipped on reading, never fatal. The
learning side reads it to retrain or fine-tune the learned-collision model.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from navstack.errors import NavstackError

#: Seconds of collision-free driving between two pairs of free examples (paper IV-A).
FREE_SAMPLE_PERIOD = 1.0


@dataclass(frozen=True)
class CollisionExample:
    """One bump: robot pose, impact point on the shell, direction into the obstacle, time."""

    time: float
    pose: tuple[float, float, float]
    point: tuple[float, float]
    direction: tuple[float, float]
    label: int = 1
    world: str = ""

    @property
    def theta(self) -> float:
        """Orientation of the example: the direction into the obstacle (DESIGN.md 6)."""
        return math.atan2(self.direction[1], self.direction[0])


def free_points(
    x: float, y: float, theta: float, radius: float, rng: np.random.Generator
) -> tuple[tuple[float, float], tuple[float, float]]:
    """The two free examples of a collision-free second of driving (DESIGN.md 6), world xy.

    The robot's front point (``radius`` ahead along ``theta``) and a uniform random point
    inside its footprint; both are labelled free with the robot's heading. The one rule for
    the navigator's online experience and for simulated data collection alike.
    """
    c, s = math.cos(theta), math.sin(theta)
    rho = radius * math.sqrt(float(rng.uniform()))
    phi = float(rng.uniform(-math.pi, math.pi))
    return (x + radius * c, y + radius * s), (x + rho * math.cos(phi), y + rho * math.sin(phi))


def bump_example(
    time: float, pose: tuple[float, float, float], point, direction, world: str = ""
) -> CollisionExample:
    """The collision example of a bump: at the impact point, oriented into the obstacle."""
    return CollisionExample(
        time=float(time),
        pose=tuple(pose),
        point=tuple(point),
        direction=tuple(direction),
        world=world,
    )


class FreeLabeller:
    """Labels collision-free driving: every ``period`` seconds while the robot moves at least
    ``min_speed``, the two free examples of :func:`free_points` with the robot's heading."""

    def __init__(
        self,
        *,
        radius: float,
        rng: np.random.Generator,
        world: str = "",
        period: float = FREE_SAMPLE_PERIOD,
        min_speed: float = 0.05,
    ) -> None:
        self.radius = float(radius)
        self.rng = rng
        self.world = world
        self.period = float(period)
        self.min_speed = float(min_speed)
        self._next = 0.0

    def label(
        self, time: float, pose: tuple[float, float, float], speed: float
    ) -> list[CollisionExample]:
        """The free examples due at ``time`` (none, or the front and footprint points)."""
        if time < self._next or abs(speed) < self.min_speed:
            return []
        self._next = time + self.period
        x, y, th = pose
        heading = (math.cos(th), math.sin(th))
        return [
            CollisionExample(
                time=time, pose=pose, point=p, direction=heading, label=0, world=self.world
            )
            for p in free_points(x, y, th, self.radius, self.rng)
        ]


class ExperienceStore:
    """Collision examples in memory and, when given a path, appended to a JSON-lines file.

    A file that exists is appended to; with ``load`` its examples are also read into memory
    (a robot reopening its own store), without it memory starts empty (a new run logging to
    the same file, given its earlier experience through :meth:`recall` if at all).
    """

    def __init__(self, path: str | Path | None = None, *, load: bool = True) -> None:
        self.path = Path(path) if path is not None else None
        self.examples: list[CollisionExample] = []
        if self.path is not None and self.path.exists():
            if load:
                self.examples = read_examples(self.path)
            _drop_torn_tail(self.path)

    def recall(self, examples) -> None:
        """Take back examples remembered from before (already logged): kept in memory, ahead
        of the new ones, and not written again."""
        self.examples[:0] = list(examples)

    def add(self, example: CollisionExample) -> None:
        """Keep ``example``; with a file, it is on disk before this returns."""
        self.examples.append(example)
        if self.path is None:
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        line = json.dumps(asdict(example), sort_keys=True) + "\n"
        with open(self.path, "a", encoding="utf-8") as f:
            f.write(line)
            f.flush()
            os.fsync(f.fileno())

    def __len__(self) -> int:
        return len(self.examples)


def _drop_torn_tail(path: Path) -> None:
    """Cut a line torn by a crash, so the next example starts on a line of its own."""
    data = path.read_bytes()
    if data and not data.endswith(b"\n"):
        with open(path, "r+b") as f:
            f.truncate(data.rfind(b"\n") + 1)
            f.flush()
            os.fsync(f.fileno())


def read_examples(path: str | Path) -> list[CollisionExample]:
    """All complete examples in an experience file; a torn final line is ignored."""
    path = Path(path)
    out: list[CollisionExample] = []
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except FileNotFoundError:
        raise NavstackError(f"{path}: experience file not found") from None
    for i, line in enumerate(lines):
        if not line.strip():
            continue
        try:
            d = json.loads(line)
            out.append(
                CollisionExample(
                    time=float(d["time"]),
                    pose=tuple(float(v) for v in d["pose"]),
                    point=tuple(float(v) for v in d["point"]),
                    direction=tuple(float(v) for v in d["direction"]),
                    label=int(d.get("label", 1)),
                    world=str(d.get("world", "")),
                )
            )
        except (json.JSONDecodeError, KeyError, TypeError, ValueError):
            if i == len(lines) - 1:
                break  # torn write at a crash: everything before it is intact
            raise NavstackError(f"{path}: line {i + 1} is not a collision example") from None
    return out

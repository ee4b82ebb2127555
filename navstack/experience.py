"""The robot's experience: how it is labelled, and the store that keeps it on disk.

A bump is a collision example at the impact point, oriented into the obstacle
(:func:`bump_example`); every second of collision-free driving gives two free examples
(:func:`free_points`, :class:`FreeLabeller`). One rule for the navigator and for simulated
data collection alike (DESIGN.md 6).

The store is append-only JSON lines, flushed and fsynced on every write, so a crash loses at
most the example being written. Nothing in it is ever rewritten or cut: a line that is not a
valid example (torn by a crash, garbage, a label other than 0 or 1, a NaN coordinate, longer
than MAX_EXPERIENCE_LINE bytes) is skipped on reading with a warning naming its line, never
fatal, and a store reopened after a crash first ends its torn last line. The learning side
reads it to retrain or fine-tune the learned-collision model.
"""

from __future__ import annotations

import json
import math
import os
import warnings
from collections.abc import Iterator, Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from navstack.errors import NavstackError
from navstack.limits import MAX_COORDINATE, MAX_EXPERIENCE_LINE, quote

#: Warnings about skipped lines one read gives before it only counts them.
MAX_LINE_WARNINGS = 10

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

    def problem(self) -> str | None:
        """What makes this example unusable (None when it is fine): sizes, finiteness,
        coordinates beyond MAX_COORDINATE, a label other than 0 or 1."""
        if len(self.pose) != 3 or len(self.point) != 2 or len(self.direction) != 2:
            return "pose must have 3 numbers, point and direction 2"
        values = (self.time, *self.pose, *self.point, *self.direction)
        if not all(_is_number(v) and math.isfinite(v) for v in values):
            return "holds a number that is not finite"
        if max(abs(v) for v in (*self.pose[:2], *self.point)) > MAX_COORDINATE:
            return f"has a coordinate beyond +-{MAX_COORDINATE:g} m"
        if self.direction == (0.0, 0.0):
            return "direction is (0, 0)"
        if self.label not in (0, 1) or isinstance(self.label, bool):
            return f"label must be 0 or 1, got {quote(self.label)}"
        return None


def example_from_dict(d: Any) -> CollisionExample:
    """A :class:`CollisionExample` from its JSON object; ValueError saying what is wrong."""
    if not isinstance(d, Mapping):
        raise ValueError(f"expected a JSON object, got {type(d).__name__}")

    def numbers(key: str) -> tuple[float, ...]:
        v = d[key]
        if not isinstance(v, (list, tuple)) or not all(_is_number(x) for x in v):
            raise ValueError(f"'{key}' must be a list of numbers, got {quote(v)}")
        return tuple(float(x) for x in v)

    try:
        t = d["time"]
        if not _is_number(t):
            raise ValueError(f"'time' must be a number, got {quote(t)}")
        label = d.get("label", 1)
        world = d.get("world", "")
        if not isinstance(world, str):
            raise ValueError(f"'world' must be a string, got {quote(world)}")
        example = CollisionExample(
            time=float(t),
            pose=numbers("pose"),
            point=numbers("point"),
            direction=numbers("direction"),
            label=label if isinstance(label, int) and not isinstance(label, bool) else -1,
            world=world,
        )
    except KeyError as e:
        raise ValueError(f"missing key {e}") from None
    except OverflowError:
        raise ValueError("holds a number that is not finite") from None
    why = example.problem()
    if why is not None:
        if example.label == -1:
            why = f"label must be 0 or 1, got {quote(d.get('label'))}"
        raise ValueError(why)
    return example


def _is_number(v: object) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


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
            if self.path.is_dir():
                raise NavstackError(f"{self.path}: is a folder, not an experience file")
            if load:
                self.examples = read_examples(self.path)
            end_torn_line(self.path)

    def recall(self, examples) -> None:
        """Take back examples remembered from before (already logged): kept in memory, ahead
        of the new ones, and not written again."""
        self.examples[:0] = list(examples)

    def add(self, example: CollisionExample) -> None:
        """Keep ``example``; with a file, it is on disk before this returns. NavstackError for
        an example that is not finite data (it would not be valid JSON)."""
        why = example.problem()
        if why is not None:
            raise NavstackError(f"{self.path or 'experience'}: refused an example that {why}")
        self.examples.append(example)
        if self.path is None:
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        line = json.dumps(asdict(example), sort_keys=True, allow_nan=False) + "\n"
        with open(self.path, "a", encoding="utf-8") as f:
            f.write(line)
            f.flush()
            os.fsync(f.fileno())

    def __len__(self) -> int:
        return len(self.examples)


def end_torn_line(path: Path) -> None:
    """End a last line torn by a crash with a newline, so the next example starts on a line
    of its own; the torn line stays (append-only) and readers skip it."""
    with open(path, "rb") as f:
        f.seek(0, os.SEEK_END)
        if f.tell() == 0:
            return
        f.seek(-1, os.SEEK_END)
        if f.read(1) == b"\n":
            return
    with open(path, "ab") as f:
        f.write(b"\n")
        f.flush()
        os.fsync(f.fileno())


def _lines(f) -> Iterator[tuple[bytes | None, bool]]:
    """(line, ended) of a binary file; None for a line longer than MAX_EXPERIENCE_LINE (read
    past in chunks, never held whole)."""
    while True:
        raw = f.readline(MAX_EXPERIENCE_LINE + 1)
        if not raw:
            return
        if len(raw) > MAX_EXPERIENCE_LINE and not raw.endswith(b"\n"):
            while raw and not raw.endswith(b"\n"):
                raw = f.readline(MAX_EXPERIENCE_LINE + 1)
            yield None, bool(raw)
            continue
        yield raw, raw.endswith(b"\n")


def read_examples(path: str | Path) -> list[CollisionExample]:
    """All valid examples in an experience file. A line that is not one (torn, garbage, not
    UTF-8, a label other than 0 or 1, NaN, too long) loses that line only, with a warning
    naming it; a missing file or a folder is a NavstackError."""
    path = Path(path)
    out: list[CollisionExample] = []
    skipped: list[tuple[int, str]] = []
    try:
        f = open(path, "rb")  # noqa: SIM115 (closed below)
    except FileNotFoundError:
        raise NavstackError(f"{path}: experience file not found") from None
    except IsADirectoryError:
        raise NavstackError(f"{path}: is a folder, not an experience file") from None
    except OSError as e:
        raise NavstackError(f"{path}: cannot read experience: {e.strerror or e}") from None
    with f:
        for number, (raw, ended) in enumerate(_lines(f), start=1):
            if raw is None:
                skipped.append((number, f"longer than {MAX_EXPERIENCE_LINE} bytes"))
                continue
            if not raw.strip():
                continue
            try:
                d = json.loads(raw.decode("utf-8"), parse_constant=_no_constant)
                out.append(example_from_dict(d))
            except UnicodeDecodeError:
                skipped.append((number, "not UTF-8 text"))
            except (json.JSONDecodeError, RecursionError):
                skipped.append((number, "torn (not complete JSON)" if not ended else "not JSON"))
            except ValueError as e:
                skipped.append((number, f"not a collision example ({e})"))
    for number, why in skipped[:MAX_LINE_WARNINGS]:
        warnings.warn(f"{path}: line {number} skipped: {why}", stacklevel=2)
    if len(skipped) > MAX_LINE_WARNINGS:
        warnings.warn(
            f"{path}: {len(skipped) - MAX_LINE_WARNINGS} more lines skipped", stacklevel=2
        )
    return out


def _no_constant(name: str) -> float:
    raise ValueError(f"holds {name}, which is not a finite number")

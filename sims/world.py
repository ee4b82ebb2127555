"""The world model: furnished rooms as walls and placed furniture, and their world.json file.

A ``World`` is everything the simulator needs to know about a room: its extent, its walls and
its furniture items, each a list of ``sims.geometry.Part`` with height ranges in the world
frame, and a reachable ``free_point`` to start flood fills from. ``World.save`` writes
``world.json`` (format ``navstack.world/1``, 6 decimals, sorted keys), so the same world always
gives the same bytes; ``World.load`` reads it back. The procedural generator that makes worlds
is ``sims.worlds``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

from navstack.errors import ScenarioError
from navstack.fileio import atomic_write
from sims.geometry import Part

#: ``format`` of a world file.
WORLD_FORMAT = "navstack.world/1"


@dataclass
class Item:
    """One placed piece of furniture: its catalogue type, pose and world-frame parts."""

    type: str
    pose: tuple[float, float, float]
    parts: list[Part]
    params: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {
            "type": self.type,
            "pose": [round(float(v), 6) for v in self.pose],
            "params": {k: round(float(v), 6) for k, v in sorted(self.params.items())},
            "parts": [p.to_dict() for p in self.parts],
        }

    @classmethod
    def from_dict(cls, d: dict) -> Item:
        return cls(
            type=str(d["type"]),
            pose=tuple(float(v) for v in d["pose"]),
            parts=[Part.from_dict(p) for p in d["parts"]],
            params={k: float(v) for k, v in d.get("params", {}).items()},
        )


@dataclass
class World:
    """A furnished room: walls and furniture items in a ``width`` x ``height`` m area at (0, 0)."""

    name: str
    category: str
    seed: int
    width: float
    height: float
    walls: list[Part]
    items: list[Item]
    free_point: tuple[float, float]

    def parts(self) -> list[Part]:
        """Every part of the world: walls first, then each item's parts."""
        out = list(self.walls)
        for item in self.items:
            out.extend(item.parts)
        return out

    def to_dict(self) -> dict:
        return {
            "format": WORLD_FORMAT,
            "name": self.name,
            "category": self.category,
            "seed": int(self.seed),
            "width": round(float(self.width), 6),
            "height": round(float(self.height), 6),
            "free_point": [round(float(v), 6) for v in self.free_point],
            "walls": [p.to_dict() for p in self.walls],
            "items": [i.to_dict() for i in self.items],
        }

    @classmethod
    def from_dict(cls, d: dict, *, source: str = "<world>") -> World:
        try:
            return cls(
                name=str(d["name"]),
                category=str(d["category"]),
                seed=int(d["seed"]),
                width=float(d["width"]),
                height=float(d["height"]),
                walls=[Part.from_dict(p) for p in d["walls"]],
                items=[Item.from_dict(i) for i in d["items"]],
                free_point=tuple(float(v) for v in d["free_point"]),
            )
        except KeyError as e:
            raise ScenarioError(f"{source}: missing key {e.args[0]!r} in world file") from None
        except (TypeError, ValueError, AttributeError) as e:  # e.g. a list where a dict goes
            raise ScenarioError(f"{source}: malformed world file ({e})") from None

    def save(self, path: str | Path) -> None:
        """Write ``world.json``; the same world always gives the same bytes."""
        atomic_write(path, json.dumps(self.to_dict(), indent=1, sort_keys=True) + "\n")

    @classmethod
    def load(cls, path: str | Path) -> World:
        """A world file; ScenarioError naming it when it is missing, a folder, larger than
        MAX_WORLD_BYTES, not UTF-8 JSON, holds a number that is not finite, or is no world."""
        from navstack.schema import read_text_file

        path = Path(path)
        if not path.exists():
            raise ScenarioError(f"{path}: world file not found")
        text = read_text_file(path, "world", ScenarioError, MAX_WORLD_BYTES)
        try:
            d = json.loads(text, parse_constant=_not_finite, parse_float=_finite_float)
        except json.JSONDecodeError as e:
            raise ScenarioError(f"{path}: not valid JSON ({e.msg}, line {e.lineno})") from None
        except (ValueError, RecursionError) as e:
            raise ScenarioError(f"{path}: not a world file ({str(e)[:200]})") from None
        if not isinstance(d, dict):
            raise ScenarioError(f"{path}: not a world file (expected a JSON object)")
        world = cls.from_dict(d, source=str(path))
        if not all(
            math.isfinite(v) and 0 < v <= MAX_WORLD_SIZE for v in (world.width, world.height)
        ):
            raise ScenarioError(
                f"{path}: 'width' and 'height' must be in (0, {MAX_WORLD_SIZE:g}] m, got "
                f"{world.width:g} and {world.height:g}"
            )
        return world


#: Bytes of a world.json, and metres of its width and height.
MAX_WORLD_BYTES = 16 << 20
MAX_WORLD_SIZE = 100.0


def _not_finite(name: str) -> float:
    raise ValueError(f"{name} is not a finite number")


def _finite_float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise ValueError(f"{text[:40]} is not a finite number")
    return value

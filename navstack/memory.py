"""A robot's memory: what its costmap layers keep across runs and restarts, and its file.

``Navigator.snapshot`` gathers each layer's ``state()`` into a :class:`Memory`;
``Navigator.restore`` gives each back to the layer of the same name in a new navigator, in
this process or, through :func:`save_memory` and :func:`load_memory`, in another one.

A state is JSON data (dicts, lists, strings, numbers, bools, None) and numpy arrays. The file
is one ``.npz`` archive (format ``navstack.memory/1``): the JSON document in ``memory.json``
with each array replaced by a reference to an entry of its own, written atomically and read
without pickle.
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
import zipfile
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from navstack.errors import NavstackError
from navstack.experience import CollisionExample, example_from_dict
from navstack.fileio import atomic_write
from navstack.limits import MAX_MEMORY_BYTES

FORMAT = "navstack.memory/1"
_DOC = "memory.json"
_REF = "__ndarray__"


@dataclass(frozen=True)
class LayerMemory:
    """One layer's memory: its ``type`` name (checked on restore) and its state."""

    type: str
    state: dict[str, Any]


@dataclass(frozen=True)
class Memory:
    """What a robot remembers: each layer's memory by layer name, and its experience (the
    labelled examples the learning layers learn from)."""

    layers: dict[str, LayerMemory] = field(default_factory=dict)
    experience: tuple[CollisionExample, ...] = ()

    def __bool__(self) -> bool:
        return bool(self.layers) or bool(self.experience)

    def only(self, names: Iterable[str]) -> Memory:
        """The memory of the named layers alone (the experience is kept)."""
        keep = set(names)
        return Memory({k: v for k, v in self.layers.items() if k in keep}, self.experience)


def _encode(value: Any, arrays: dict[str, np.ndarray], where: str) -> Any:
    if isinstance(value, np.ndarray):
        if value.dtype.hasobject:
            raise TypeError(f"{where}: object arrays cannot be remembered")
        key = f"a{len(arrays)}"
        arrays[key] = value
        return {_REF: key}
    if isinstance(value, Mapping):
        out = {}
        for k, v in value.items():
            if not isinstance(k, str) or k == _REF:
                raise TypeError(f"{where}: keys must be strings other than {_REF!r}, got {k!r}")
            out[k] = _encode(v, arrays, f"{where}.{k}")
        return out
    if isinstance(value, (list, tuple)):
        return [_encode(v, arrays, f"{where}[{i}]") for i, v in enumerate(value)]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        raise TypeError(f"{where}: {value} cannot be remembered (JSON has no NaN or infinity)")
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    raise TypeError(f"{where}: {type(value).__name__} cannot be remembered")


def _decode(value: Any, arrays: Mapping[str, np.ndarray], source: str) -> Any:
    if isinstance(value, dict):
        if set(value) == {_REF}:
            key = value[_REF]
            if key not in arrays:
                raise NavstackError(f"{source}: memory refers to a missing array {key!r}")
            return arrays[key]
        return {k: _decode(v, arrays, source) for k, v in value.items()}
    if isinstance(value, list):
        return [_decode(v, arrays, source) for v in value]
    return value


def save_memory(path: str | Path, memory: Memory) -> Path:
    """Write ``memory`` to ``path`` (an ``.npz`` file), atomically; returns the path."""
    path = Path(path)
    arrays: dict[str, np.ndarray] = {}
    layers = {
        name: {"type": m.type, "state": _encode(m.state, arrays, name)}
        for name, m in memory.layers.items()
    }
    experience = [dataclasses.asdict(e) for e in memory.experience]
    doc = {"format": FORMAT, "layers": layers, "experience": experience}
    doc = json.dumps(doc, sort_keys=True, allow_nan=False).encode("utf-8")
    buf = io.BytesIO()
    np.savez(buf, **{_DOC: np.frombuffer(doc, dtype=np.uint8)}, **arrays)
    atomic_write(path, buf.getvalue())
    return path


def load_memory(path: str | Path) -> Memory:
    """The memory saved at ``path``; NavstackError naming the file when it is not one."""
    path = Path(path)
    if path.is_dir():
        raise NavstackError(f"{path}: is a folder, not a memory file")
    if path.exists() and not zipfile.is_zipfile(path):
        raise NavstackError(f"{path}: not a navstack memory file (not an .npz archive)")
    try:
        with zipfile.ZipFile(path) as z:
            unpacked = sum(i.file_size for i in z.infolist())
    except FileNotFoundError:
        raise NavstackError(f"{path}: no such memory file") from None
    except (OSError, zipfile.BadZipFile, ValueError) as exc:
        raise NavstackError(f"{path}: not a navstack memory file ({exc})") from None
    if unpacked > MAX_MEMORY_BYTES:
        raise NavstackError(
            f"{path}: unpacks to {unpacked} bytes, over the limit of {MAX_MEMORY_BYTES}"
        )
    try:
        with np.load(path, allow_pickle=False) as npz:
            arrays = {k: npz[k] for k in npz.files}
    except FileNotFoundError:
        raise NavstackError(f"{path}: no such memory file") from None
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise NavstackError(f"{path}: not a navstack memory file ({exc})") from None
    raw = arrays.pop(_DOC, None)
    try:
        if raw is None:
            raise ValueError(f"no {_DOC} entry")
        doc = json.loads(raw.tobytes().decode("utf-8"))
        if not isinstance(doc, dict) or doc.get("format") != FORMAT:
            raise ValueError(f"format is not {FORMAT!r}")
        layers = {}
        for name, entry in doc["layers"].items():
            if not isinstance(entry.get("type"), str) or not isinstance(entry.get("state"), dict):
                raise ValueError(f"layer {name!r} needs a 'type' and a 'state' mapping")
            layers[name] = LayerMemory(entry["type"], _decode(entry["state"], arrays, str(path)))
        experience = tuple(_example(e) for e in doc.get("experience", []))
    except (
        ValueError,
        KeyError,
        TypeError,
        AttributeError,
        UnicodeDecodeError,
        RecursionError,
    ) as exc:
        raise NavstackError(f"{path}: not a navstack memory file ({str(exc)[:200]})") from None
    return Memory(layers, experience)


def _example(d: dict) -> CollisionExample:
    try:
        return example_from_dict(d)
    except ValueError as e:
        raise ValueError(f"experience example {e}") from None


__all__ = ["FORMAT", "LayerMemory", "Memory", "load_memory", "save_memory"]

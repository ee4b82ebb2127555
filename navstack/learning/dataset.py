"""Collision datasets: occupancy maps plus labelled poses, as collected or felt by the robot.

On disk a dataset is a directory (format ``navstack.collision_dataset/1``)::

    manifest.json            format, worlds (name + map path), table files, provenance
    examples.csv             CANONICAL example table: world,x,y,theta,label (one row each)
    examples.npz             cache of the same table for fast loading (used only when its
                             ``csv_sha256`` matches the CSV's bytes; otherwise ignored)
    <world>/occupancy.yaml   the world's map in ROS map_server format (+ .pgm)
    <world>/collision.yaml   optional: its ground-truth collision map (COLLISION occupied,
                             FREE free, IGNORE unknown), named by the world's ``truth`` key;
                             collected datasets have it, training validates on it
    <world>/world.json       the simulated world (collected datasets only; not read here)

A row is a map pose ``(x, y, theta)`` in metres/radians in the world's map frame and a label,
1 = collision (a bump at that point, oriented into the obstacle), 0 = free (DESIGN.md 6).
The CSV is canonical because people read, edit and append to it (a robot's own bumps); the
npz mirrors it value for value, so which one was read never changes a result.

``write_dataset`` is the one writer of the table and the manifest: ``CollisionDataset.save``
uses it, and so does the simulator's collection (``sims.collection``), which writes the maps
itself as it explores each world.

This module is robot-side: it never imports ``sims``.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from navstack.errors import NavstackError
from navstack.fileio import atomic_write
from navstack.grid import OccupancyGrid
from navstack.learning.metrics import grid_to_truth
from navstack.mapio import load_map, save_map

FORMAT = "navstack.collision_dataset/1"
MANIFEST = "manifest.json"
TABLE_CSV = "examples.csv"
TABLE_NPZ = "examples.npz"
MAP_NAME = "occupancy.yaml"
#: A world's ground-truth collision map, when the dataset has one (simulated worlds do).
TRUTH_NAME = "collision.yaml"
COLUMNS = ("world", "x", "y", "theta", "label")
#: Decimal places of x, y (metres) and theta (radians) in the CSV: micrometres, microradians.
DECIMALS = 6

FREE_LABEL = 0
COLLISION_LABEL = 1


# ---------------------------------------------------------------------------------- files


def dumps_json(doc: Mapping) -> str:
    """Deterministic JSON text (sorted keys, fixed indent): same content, same bytes."""
    return json.dumps(doc, indent=1, sort_keys=True) + "\n"


def check_world_name(name: str) -> str:
    """``name`` if it can name a world directory and a CSV field, else NavstackError."""
    bad = ',"\n\r/\\'
    if not name or name != name.strip() or name.startswith(".") or any(c in name for c in bad):
        raise NavstackError(
            f"world name {name!r} cannot be used in a dataset (no commas, quotes, slashes, "
            "leading dot or surrounding spaces)"
        )
    return name


def npz_bytes(arrays: Mapping[str, np.ndarray]) -> bytes:
    """An uncompressed .npz of ``arrays`` with fixed zip timestamps: same arrays, same bytes
    (``np.savez`` stamps the current time into the archive)."""
    import zipfile

    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_STORED) as zf:
        for key, value in arrays.items():
            info = zipfile.ZipInfo(f"{key}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            with zf.open(info, "w", force_zip64=True) as f:
                np.lib.format.write_array(f, np.asanyarray(value), allow_pickle=False)
    return buf.getvalue()


def _round_strings(values: np.ndarray) -> list[str]:
    return [f"{v:.{DECIMALS}f}" for v in values.tolist()]


def write_table(
    directory: str | os.PathLike[str],
    names: Sequence[str],
    world: np.ndarray,
    poses: np.ndarray,
    labels: np.ndarray,
) -> dict:
    """Write examples.csv and examples.npz for (N,) world indices, (N, 3) poses, (N,) labels.

    Values are rounded to ``DECIMALS`` places once; the npz holds exactly what the CSV says.
    Returns the manifest's ``table`` entry (file names, rows, CSV sha256).
    """
    directory = Path(directory)
    world = np.asarray(world, dtype=np.int64).reshape(-1)
    poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    labels = np.asarray(labels, dtype=np.int64).reshape(-1)
    if not (len(world) == len(poses) == len(labels)):
        raise ValueError(
            f"table columns differ in length: {len(world)}, {len(poses)}, {len(labels)}"
        )
    for name in names:
        check_world_name(name)
    if len(world) and (world.min() < 0 or world.max() >= len(names)):
        raise ValueError("world index out of range of names")
    if not np.isfinite(poses).all():
        raise ValueError("poses must be finite")
    if len(labels) and not np.isin(labels, (FREE_LABEL, COLLISION_LABEL)).all():
        raise ValueError("labels must be 0 or 1")
    cols = [_round_strings(poses[:, k]) for k in range(3)]
    name_of = list(names)
    lines = [",".join(COLUMNS)]
    lines += [
        f"{name_of[w]},{x},{y},{t},{lab}"
        for w, x, y, t, lab in zip(world.tolist(), *cols, labels.tolist(), strict=True)
    ]
    text = ("\n".join(lines) + "\n").encode("ascii")
    digest = hashlib.sha256(text).hexdigest()
    exact = np.array([[float(v) for v in c] for c in cols], dtype=np.float64).T.reshape(-1, 3)
    npz = npz_bytes(
        {
            "names": np.array(list(names), dtype=str),
            "world": world.astype(np.int32),
            "poses": exact,
            "labels": labels.astype(np.int8),
            "csv_sha256": np.array(digest),
        }
    )
    atomic_write(directory / TABLE_CSV, text)
    atomic_write(directory / TABLE_NPZ, npz)
    return {"csv": TABLE_CSV, "npz": TABLE_NPZ, "rows": len(world), "csv_sha256": digest}


def write_dataset(
    directory: str | os.PathLike[str],
    names: Sequence[str],
    world: np.ndarray,
    poses: np.ndarray,
    labels: np.ndarray,
    *,
    worlds: Sequence[Mapping] | None = None,
    meta: Mapping | None = None,
) -> dict:
    """Write the example table and manifest.json of a dataset whose maps are in place.

    ``names`` are the worlds, in the order (N,) ``world`` indexes them; each one's map is
    ``<name>/occupancy.yaml`` under ``directory``. The manifest lists every world with its
    map and example counts, plus any JSON-able keys of its entry in ``worlds`` (one mapping
    per name, in order); ``meta`` adds provenance keys at the top level. Keys the format
    defines (``format``, ``worlds``, ``table``, counts) always win. Returns the manifest.
    """
    directory = Path(directory)
    if worlds is not None and len(worlds) != len(names):
        raise ValueError(f"{len(worlds)} world entries for {len(names)} world names")
    table = write_table(directory, names, world, poses, labels)
    world = np.asarray(world, dtype=np.int64).reshape(-1)
    labels = np.asarray(labels, dtype=np.int64).reshape(-1)
    entries = []
    for i, name in enumerate(names):
        mine = labels[world == i]
        entry = dict(worlds[i]) if worlds is not None else {}
        entry.update(
            name=name,
            map=f"{name}/{MAP_NAME}",
            examples=len(mine),
            positives=int(np.count_nonzero(mine == COLLISION_LABEL)),
            negatives=int(np.count_nonzero(mine == FREE_LABEL)),
        )
        entries.append(entry)
    doc = dict(meta or {})
    doc.update(
        format=FORMAT,
        worlds=entries,
        table=table,
        examples=len(labels),
        positives=int(np.count_nonzero(labels == COLLISION_LABEL)),
        negatives=int(np.count_nonzero(labels == FREE_LABEL)),
    )
    atomic_write(directory / MANIFEST, dumps_json(doc))
    return doc


# ---------------------------------------------------------------------------------- reading


def _manifest_error(path: Path, key: str, expected: str, value: object) -> NavstackError:
    return NavstackError(f"{path}: '{key}' must be {expected}, got {value!r}")


def read_manifest(directory: str | os.PathLike[str]) -> dict:
    """The validated manifest of a dataset directory; NavstackError names file and key."""
    path = Path(directory) / MANIFEST
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise NavstackError(
            f"{path}: manifest not found; is {Path(directory)} a collected dataset "
            "(navstack collect)?"
        ) from None
    except (OSError, UnicodeDecodeError) as e:
        raise NavstackError(f"{path}: cannot read manifest ({e})") from None
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as e:
        raise NavstackError(
            f"{path}: not valid JSON ({e.msg}, line {e.lineno}, column {e.colno})"
        ) from None
    if not isinstance(doc, dict):
        raise _manifest_error(path, "<top level>", "a JSON object", type(doc).__name__)
    if "format" not in doc:
        raise NavstackError(f"{path}: 'format' is missing (expected {FORMAT!r})")
    if doc["format"] != FORMAT:
        raise _manifest_error(path, "format", repr(FORMAT), doc["format"])
    worlds = doc.get("worlds")
    if not isinstance(worlds, list):
        raise _manifest_error(path, "worlds", "a list of {name, map} objects", worlds)
    seen: set[str] = set()
    for i, w in enumerate(worlds):
        key = f"worlds[{i}]"
        if not isinstance(w, dict):
            raise _manifest_error(path, key, "an object with 'name' and 'map'", w)
        for k in ("name", "map"):
            if not isinstance(w.get(k), str) or not w[k]:
                raise _manifest_error(path, f"{key}.{k}", "a non-empty string", w.get(k))
        if w["name"] in seen:
            raise _manifest_error(path, f"{key}.name", "unique", w["name"])
        seen.add(w["name"])
    table = doc.get("table")
    if not isinstance(table, dict) or not isinstance(table.get("csv"), str):
        raise _manifest_error(path, "table.csv", "the example table's file name", table)
    return doc


def _parse_csv(path: Path, data: bytes, names: Sequence[str]):
    """(world, poses, labels) from CSV bytes; errors name the file, line and column."""
    index = {n: i for i, n in enumerate(names)}
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise NavstackError(f"{path}: not UTF-8 text ({e})") from None
    reader = csv.reader(io.StringIO(text))
    header = next(reader, None)
    if header is None:
        raise NavstackError(f"{path}: empty file; expected a header {','.join(COLUMNS)}")
    header = [h.strip() for h in header]
    missing = [c for c in COLUMNS if c not in header]
    if missing:
        raise NavstackError(
            f"{path}: line 1: header lacks column(s) {', '.join(missing)}; "
            f"expected {','.join(COLUMNS)}"
        )
    col = {c: header.index(c) for c in COLUMNS}
    width = len(header)
    world: list[int] = []
    vals: list[tuple[float, float, float]] = []
    labels: list[int] = []
    for row in reader:
        line = reader.line_num
        if not row or all(not v.strip() for v in row):
            continue
        if len(row) != width:
            raise NavstackError(f"{path}: line {line}: {len(row)} fields, expected {width}")
        name = row[col["world"]].strip()
        if name not in index:
            raise NavstackError(
                f"{path}: line {line}: 'world' {name!r} is not a world of the manifest"
            )
        xyz = []
        for c in ("x", "y", "theta"):
            s = row[col[c]]
            try:
                v = float(s)
            except ValueError:
                v = math.nan
            if not math.isfinite(v):
                raise NavstackError(
                    f"{path}: line {line}: {c!r} must be a finite number, got {s!r}"
                )
            xyz.append(v)
        s = row[col["label"]].strip()
        if s not in ("0", "1"):
            raise NavstackError(f"{path}: line {line}: 'label' must be 0 or 1, got {s!r}")
        world.append(index[name])
        vals.append((xyz[0], xyz[1], xyz[2]))
        labels.append(int(s))
    return (
        np.asarray(world, dtype=np.int64),
        np.asarray(vals, dtype=np.float64).reshape(-1, 3),
        np.asarray(labels, dtype=np.int64),
    )


def _read_npz(path: Path, digest: str, names: Sequence[str]):
    """The npz cache's columns when it mirrors the CSV with this ``digest``, else None."""
    try:
        with np.load(path, allow_pickle=False) as z:
            if str(z["csv_sha256"]) != digest or list(z["names"]) != list(names):
                return None
            world = z["world"].astype(np.int64)
            poses = z["poses"].astype(np.float64).reshape(-1, 3)
            labels = z["labels"].astype(np.int64)
    except (OSError, KeyError, ValueError, EOFError):
        return None
    if not (len(world) == len(poses) == len(labels)):
        return None
    return world, poses, labels


# ---------------------------------------------------------------------------------- dataset


@dataclass
class CollisionDataset:
    """Labelled map poses over a set of named occupancy maps.

    ``world`` (N,) indexes ``names``; ``poses`` (N, 3) are (x, y, theta) in that world's map
    frame; ``labels`` (N,) are 1 = collision, 0 = free. ``maps`` keeps insertion order, which
    is the order of ``names``.
    """

    maps: dict[str, OccupancyGrid]
    world: np.ndarray
    poses: np.ndarray
    labels: np.ndarray
    manifest: dict = field(default_factory=dict)
    root: Path | None = None
    table_source: str = "memory"
    _trinary: dict[str, np.ndarray] = field(default_factory=dict, repr=False, compare=False)
    #: Ground-truth collision labels per world (COLLISION / FREE / IGNORE), where known.
    truths: dict[str, np.ndarray] = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self) -> None:
        self.world = np.asarray(self.world, dtype=np.int64).reshape(-1)
        self.poses = np.asarray(self.poses, dtype=np.float64).reshape(-1, 3)
        self.labels = np.asarray(self.labels, dtype=np.int64).reshape(-1)
        n = len(self.world)
        if len(self.poses) != n or len(self.labels) != n:
            raise ValueError(
                f"world ({n}), poses ({len(self.poses)}) and labels ({len(self.labels)}) "
                "must have the same length"
            )
        if n and (self.world.min() < 0 or self.world.max() >= len(self.maps)):
            raise ValueError(f"world indices must lie in [0, {len(self.maps)})")

    # -- construction ------------------------------------------------------------------------

    @classmethod
    def load(cls, directory: str | os.PathLike[str]) -> CollisionDataset:
        """Read a dataset directory: manifest, every world's map, the example table.

        The table comes from examples.npz when it matches the CSV's bytes, else from the CSV.
        Any missing or malformed file is a NavstackError naming the file and key or line.
        """
        root = Path(directory)
        manifest = read_manifest(root)
        maps: dict[str, OccupancyGrid] = {}
        truths: dict[str, np.ndarray] = {}
        for w in manifest["worlds"]:
            maps[w["name"]] = load_map(root / w["map"])
            if isinstance(w.get("truth"), str):
                truth = load_map(root / w["truth"])
                if truth.info.shape != maps[w["name"]].info.shape:
                    raise NavstackError(
                        f"{root / w['truth']}: truth grid {truth.info.shape} differs from "
                        f"the map's {maps[w['name']].info.shape}"
                    )
                truths[w["name"]] = grid_to_truth(truth)
        names = list(maps)
        table = manifest["table"]
        csv_path = root / table["csv"]
        try:
            data = csv_path.read_bytes()
        except FileNotFoundError:
            raise NavstackError(
                f"{csv_path}: example table not found (named by {root / MANIFEST} 'table.csv')"
            ) from None
        digest = hashlib.sha256(data).hexdigest()
        cols = None
        source = "csv"
        npz = table.get("npz")
        if isinstance(npz, str) and (root / npz).is_file():
            cols = _read_npz(root / npz, digest, names)
            source = "npz" if cols is not None else "csv"
        if cols is None:
            cols = _parse_csv(csv_path, data, names)
        world, poses, labels = cols
        return cls(
            maps=maps,
            world=world,
            poses=poses,
            labels=labels,
            manifest=manifest,
            root=root,
            table_source=source,
            truths=truths,
        )

    @classmethod
    def from_examples(
        cls, examples: Iterable, maps: Mapping[str, OccupancyGrid]
    ) -> CollisionDataset:
        """A dataset of robot-felt examples (``navstack.experience.CollisionExample``).

        Each example becomes the pose (impact point, direction into the obstacle) with its
        label; its ``world`` names its map in ``maps`` (may be empty when there is one map).
        """
        maps = dict(maps)
        names = list(maps)
        index = {n: i for i, n in enumerate(names)}
        world, poses, labels = [], [], []
        for k, ex in enumerate(examples):
            name = ex.world or (names[0] if len(names) == 1 else "")
            if name not in index:
                raise NavstackError(
                    f"collision example {k}: world {ex.world!r} has no map "
                    f"(maps: {', '.join(names) or 'none'})"
                )
            world.append(index[name])
            poses.append((float(ex.point[0]), float(ex.point[1]), float(ex.theta)))
            labels.append(int(ex.label))
        return cls(maps=maps, world=world, poses=poses, labels=labels)

    # -- views -------------------------------------------------------------------------------

    @property
    def names(self) -> tuple[str, ...]:
        """World names, in the order ``world`` indexes them."""
        return tuple(self.maps)

    def __len__(self) -> int:
        return len(self.labels)

    @property
    def positives(self) -> int:
        """Number of collision examples."""
        return int(np.count_nonzero(self.labels == COLLISION_LABEL))

    @property
    def negatives(self) -> int:
        """Number of free examples."""
        return int(np.count_nonzero(self.labels == FREE_LABEL))

    def trinary(self, name: str) -> np.ndarray:
        """(rows, cols) float32 trinary map of world ``name`` (FREE 0, UNKNOWN 0.5, OCC 1)."""
        t = self._trinary.get(name)
        if t is None:
            t = self.maps[name].trinary()
            self._trinary[name] = t
        return t

    def patches(self, n: int, indices: np.ndarray | Sequence[int] | None = None) -> np.ndarray:
        """(M, n, n) float32 network inputs of the selected examples (all by default).

        Patches follow DESIGN.md 3 (centred on the pose, axis -2 along theta). All examples at
        n = 60 take 14.4 kB each, so for big datasets pass batches of ``indices``.
        """
        from navstack.learning.patches import extract_patches

        sel = np.arange(len(self)) if indices is None else np.asarray(indices, dtype=np.int64)
        out = np.empty((len(sel), n, n), dtype=np.float32)
        wsel = self.world[sel]
        for w in np.unique(wsel):
            at = np.flatnonzero(wsel == w)
            name = self.names[int(w)]
            out[at] = extract_patches(
                self.trinary(name), self.maps[name].info, self.poses[sel[at]], n
            )
        return out

    # -- selection and combination ------------------------------------------------------------

    def subset(self, indices: np.ndarray | Sequence[int]) -> CollisionDataset:
        """The examples at ``indices`` (same maps, so world indices stay valid)."""
        idx = np.asarray(indices, dtype=np.int64)
        return CollisionDataset(
            maps=dict(self.maps),
            world=self.world[idx],
            poses=self.poses[idx],
            labels=self.labels[idx],
            manifest=self.manifest,
            root=self.root,
            truths=dict(self.truths),
        )

    def split_by_world(self, names: Iterable[str]) -> tuple[CollisionDataset, CollisionDataset]:
        """(examples of the ``names`` worlds, examples of all other worlds), each with only
        its own maps; an unknown name is a NavstackError."""
        wanted = list(dict.fromkeys(names))
        unknown = [n for n in wanted if n not in self.maps]
        if unknown:
            raise NavstackError(
                f"unknown world(s) {', '.join(unknown)}; dataset has {', '.join(self.names)}"
            )
        rest = [n for n in self.names if n not in wanted]
        return self._only(wanted), self._only(rest)

    def _only(self, names: Sequence[str]) -> CollisionDataset:
        remap = np.full(len(self.maps), -1, dtype=np.int64)
        for i, n in enumerate(names):
            remap[self.names.index(n)] = i
        new = remap[self.world]
        keep = new >= 0
        return CollisionDataset(
            maps={n: self.maps[n] for n in names},
            world=new[keep],
            poses=self.poses[keep],
            labels=self.labels[keep],
            manifest=self.manifest,
            root=self.root,
            truths={n: self.truths[n] for n in names if n in self.truths},
        )

    def folds(self, k: int, seed: int = 0) -> list[tuple[CollisionDataset, CollisionDataset]]:
        """k (train, held-out) pairs over a seeded random partition of the examples: the
        paper's "known environment" cross-validation (same worlds, different examples)."""
        if not 2 <= k <= max(len(self), 2):
            raise ValueError(f"folds: k must be in [2, {len(self)}], got {k}")
        order = np.random.default_rng(seed).permutation(len(self))
        parts = np.array_split(order, k)
        out = []
        for i in range(k):
            train = np.sort(np.concatenate([p for j, p in enumerate(parts) if j != i]))
            out.append((self.subset(train), self.subset(np.sort(parts[i]))))
        return out

    def repeat(self, copies: int) -> CollisionDataset:
        """Every example ``copies`` times (the dataset tiled, so order is kept per copy)."""
        if copies < 1:
            raise ValueError(f"copies must be >= 1, got {copies}")
        return CollisionDataset(
            maps=dict(self.maps),
            world=np.tile(self.world, copies),
            poses=np.tile(self.poses, (copies, 1)),
            labels=np.tile(self.labels, copies),
        )

    @classmethod
    def concat(cls, *datasets: CollisionDataset) -> CollisionDataset:
        """All examples of ``datasets`` in order; maps are merged by world name.

        Two datasets may share a world only with an identical map; otherwise it is a
        NavstackError (rename one of the worlds).
        """
        maps: dict[str, OccupancyGrid] = {}
        for ds in datasets:
            for name, grid in ds.maps.items():
                have = maps.get(name)
                if have is None:
                    maps[name] = grid
                elif have is not grid and not _same_map(have, grid):
                    raise NavstackError(
                        f"concat: world {name!r} has different maps in two datasets"
                    )
        names = list(maps)
        world = [
            np.array([names.index(n) for n in ds.names], dtype=np.int64)[ds.world]
            if len(ds)
            else np.zeros(0, np.int64)
            for ds in datasets
        ]
        return cls(
            maps=maps,
            world=np.concatenate(world) if world else np.zeros(0, np.int64),
            poses=np.concatenate([ds.poses for ds in datasets]) if datasets else np.zeros((0, 3)),
            labels=np.concatenate([ds.labels for ds in datasets]) if datasets else np.zeros(0),
        )

    def add_examples(
        self,
        examples: CollisionDataset | Iterable,
        copies: int = 100,
        *,
        maps: Mapping[str, OccupancyGrid] | None = None,
    ) -> CollisionDataset:
        """This dataset plus ``copies`` copies of new examples, for retraining (paper IV-E:
        40 new bumps, each added 100 times). ``examples`` is a dataset or an iterable of
        ``CollisionExample``; their maps come from ``maps`` or from this dataset."""
        if not isinstance(examples, CollisionDataset):
            known = dict(self.maps)
            known.update(maps or {})
            examples = CollisionDataset.from_examples(examples, known)
        return CollisionDataset.concat(self, examples.repeat(copies))

    # -- writing -----------------------------------------------------------------------------

    def save(
        self,
        directory: str | os.PathLike[str],
        *,
        overwrite: bool = False,
        meta: Mapping | None = None,
    ) -> Path:
        """Write this dataset as a directory ``CollisionDataset.load`` reads back; ``meta``
        adds JSON-able provenance keys to the manifest."""
        root = Path(directory)
        if (root / MANIFEST).exists() and not overwrite:
            raise NavstackError(
                f"{root}: a dataset exists there; pass overwrite=True to replace it"
            )
        for name in self.maps:
            check_world_name(name)
        root.mkdir(parents=True, exist_ok=True)
        for name, grid in self.maps.items():
            save_map(grid, root / name / MAP_NAME)
        write_dataset(root, self.names, self.world, self.poses, self.labels, meta=meta)
        return root


def _same_map(a: OccupancyGrid, b: OccupancyGrid) -> bool:
    return a.info == b.info and np.array_equal(a.data, b.data, equal_nan=True)


def load_dataset(directory: str | os.PathLike[str]) -> CollisionDataset:
    """Shorthand for ``CollisionDataset.load``."""
    return CollisionDataset.load(directory)

"""Whole-map segmentations, never computed twice: in memory across runs, on disk beside the map.

A static map's segmentation depends only on the map's content, the network's weights, the
resolution it works at, the orientations and the dtype; :func:`segment_cached` keys it by all
five. In memory, the last few are shared by every learned layer of a process (a benchmark
that drives one map many times, a navigator rebuilt per run). On disk, a map loaded from a
``map.yaml`` keeps its segmentations in ``.navstack-cache/`` beside that file, so the next
process starts from them. A cache file that cannot be read, or does not match, is recomputed
and replaced; a folder that cannot be written is simply not cached in. Pass ``disk=False``
(``cache: false`` in the layer, ``navstack segment --no-cache``) to keep off the disk.

``navstack segment`` also keeps its finished scores there, keyed by the map and the
checkpoint's files rather than its loaded weights (:func:`output_key`): a map segmented before
is answered without importing torch or loading the network.
"""

from __future__ import annotations

import hashlib
import logging
import os
import weakref
from collections import OrderedDict
from pathlib import Path

import numpy as np

from navstack.grid import GridInfo, OccupancyGrid

log = logging.getLogger("navstack.segcache")

#: Folder, beside a map's YAML file, that holds its cached segmentations.
CACHE_DIR = ".navstack-cache"
#: Segmentations kept in memory per process (least recently used dropped first).
MEMORY_SIZE = 8

_MEMORY: OrderedDict[str, np.ndarray] = OrderedDict()
_MODEL_FINGERPRINTS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def map_fingerprint(trinary: np.ndarray, info: GridInfo) -> str:
    """Digest of a map's grid and trinary content."""
    return hashlib.sha1(repr(info).encode() + np.ascontiguousarray(trinary).tobytes()).hexdigest()


def model_fingerprint(model) -> str:
    """Digest of a network's type and weights (kept per network object: weights never change
    in place here, a fine-tune makes a new network)."""
    fp = getattr(model, "fingerprint", None) or _MODEL_FINGERPRINTS.get(model)
    if fp is None:
        h = hashlib.sha1(type(model).__name__.encode())
        for name, t in model.state_dict().items():
            h.update(name.encode())
            h.update(t.detach().cpu().contiguous().numpy().tobytes())
        fp = _MODEL_FINGERPRINTS[model] = h.hexdigest()
    return fp


def cache_key(
    trinary: np.ndarray,
    info: GridInfo,
    model,
    model_resolution: float,
    orientations: int,
    dtype: str,
) -> str:
    """The key of one segmentation: map, weights, resolution, orientations, dtype (and
    runtime: numpy's float32 sums round differently from torch's)."""
    if getattr(model, "runtime", "torch") != "torch":
        dtype = f"{dtype}/{model.runtime}"
    parts = (
        code_digest(),
        map_fingerprint(trinary, info),
        model_fingerprint(model),
        f"{float(model_resolution):.9g}",
        str(int(orientations)),
        str(dtype),
    )
    return hashlib.sha1("|".join(parts).encode()).hexdigest()[:20]


def disk_path(grid: OccupancyGrid, key: str) -> Path | None:
    """Where the segmentation ``key`` of ``grid`` lives on disk (None: not from a file)."""
    src = grid.meta.get("yaml")
    if not src:
        return None
    yaml = Path(src)
    return yaml.parent / CACHE_DIR / f"{yaml.stem}.{key}.npy"


def _read(path: Path, shape: tuple[int, int]) -> np.ndarray | None:
    try:
        arr = np.load(path, allow_pickle=False)
    except FileNotFoundError:
        return None
    except (OSError, ValueError) as e:
        log.warning("%s: unreadable cached segmentation (%s); segmenting again", path, e)
        return None
    if arr.shape != shape or arr.dtype != np.float32:
        log.warning(
            "%s: cached segmentation of shape %s %s, expected %s float32; segmenting again",
            path,
            arr.shape,
            arr.dtype,
            shape,
        )
        return None
    finite = arr[~np.isnan(arr)]
    if finite.size and (finite.min() < 0.0 or finite.max() > 1.0):
        log.warning("%s: cached segmentation holds values outside [0, 1]; segmenting again", path)
        return None
    return arr


def _write(path: Path, probs: np.ndarray) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        path.parent.mkdir(exist_ok=True)
        with open(tmp, "wb") as f:
            np.save(f, probs, allow_pickle=False)
        os.replace(tmp, path)
    except OSError as e:
        log.debug("%s: segmentation not cached (%s)", path, e)
        tmp.unlink(missing_ok=True)


#: The modules whose code the cached numbers depend on (segmentation, the layer's scores,
#: calibration, patches and resampling, checkpoint checks): their source is part of every key,
#: so an upgrade that changes a number never reads an old cache file.
_CODE_MODULES = (
    "segmentation.py",
    "scoring.py",
    "calibration.py",
    "patches.py",
    "resample.py",
    "checkpoint.py",
    "models.py",
    "modelnames.py",
    "numpy_student.py",
)
_CODE_DIGEST: list[str] = []


def code_digest() -> str:
    """Digest of navstack's version and the source of :data:`_CODE_MODULES` (read once)."""
    if not _CODE_DIGEST:
        import navstack

        h = hashlib.sha1(navstack.__version__.encode())
        here = Path(__file__).resolve().parent
        for name in _CODE_MODULES:
            try:
                h.update((here / name).read_bytes())
            except OSError:
                h.update(b"missing:" + name.encode())
        _CODE_DIGEST.append(h.hexdigest())
    return _CODE_DIGEST[0]


def _file_sha1(path: Path, limit: int) -> bytes | None:
    """SHA-1 of a regular file of at most ``limit`` bytes, read in chunks; None otherwise."""
    try:
        if not path.is_file() or path.stat().st_size > limit:
            return None
        h = hashlib.sha1()
        with open(path, "rb") as f:
            while chunk := f.read(1 << 20):
                h.update(chunk)
        return h.digest()
    except OSError:
        return None


def checkpoint_digest(directory: str | Path) -> str | None:
    """Digest of a checkpoint folder's files (config and weights) as bytes, without loading
    them; None when they cannot be read (the caller then loads the checkpoint and reports)."""
    from navstack.learning import WEIGHTS_FILE, checkpoint_config_path
    from navstack.limits import MAX_WEIGHTS_BYTES, MAX_YAML_BYTES

    root = Path(directory)
    config = checkpoint_config_path(root)  # the file load_checkpoint reads
    h = hashlib.sha1()
    for path, limit in ((config, MAX_YAML_BYTES), (root / WEIGHTS_FILE, MAX_WEIGHTS_BYTES)):
        digest = _file_sha1(path, limit)
        if digest is None:
            return None
        h.update(path.name.encode())
        h.update(digest)
    return h.hexdigest()


def output_key(
    grid: OccupancyGrid, checkpoint: str | Path, *, orientations: int, raw: bool
) -> str | None:
    """The key of ``navstack segment``'s scores of ``grid`` (None: checkpoint unreadable)."""
    model = checkpoint_digest(checkpoint)
    if model is None:
        return None
    parts = (
        "segment-output/1",
        code_digest(),
        map_fingerprint(grid.trinary(), grid.info),
        model,
        str(int(orientations)),
        "raw" if raw else "calibrated",
    )
    return "s" + hashlib.sha1("|".join(parts).encode()).hexdigest()[:20]


def read_output(grid: OccupancyGrid, key: str) -> np.ndarray | None:
    """Scores cached under ``key`` for ``grid`` (None: not there or not valid)."""
    path = disk_path(grid, key)
    return None if path is None else _read(path, grid.info.shape)


def write_output(grid: OccupancyGrid, key: str, scores: np.ndarray) -> None:
    """Keep ``scores`` under ``key`` beside ``grid``'s file (quietly not, if unwritable)."""
    path = disk_path(grid, key)
    if path is not None:
        _write(path, np.asarray(scores, dtype=np.float32))


def segment_cached(
    grid: OccupancyGrid,
    model,
    model_resolution: float,
    *,
    orientations: int = 8,
    dtype: str = "float32",
    disk: bool = True,
) -> np.ndarray:
    """(rows, cols) float32 collision probabilities of ``grid`` as
    :func:`~navstack.learning.segmentation.segment_map` gives them, from the memory or disk
    cache when this map was segmented before with the same network and settings. The
    returned array is the cache's own: copy it before writing to it."""
    trinary = grid.trinary()
    key = cache_key(trinary, grid.info, model, model_resolution, orientations, dtype)
    probs = _MEMORY.get(key)
    if probs is not None:
        _MEMORY.move_to_end(key)
        return probs
    path = disk_path(grid, key) if disk else None
    probs = None if path is None else _read(path, grid.info.shape)
    if probs is None and getattr(model, "runtime", "torch") == "numpy":
        from navstack.learning import numpy_student

        if str(dtype) not in ("float32", "fp32"):
            raise ValueError(f"dtype {dtype!r}: the numpy runtime computes in float32 only")
        probs = numpy_student.segment_map(grid, model, model_resolution)
        if path is not None:
            _write(path, probs)
    elif probs is None:
        from navstack.learning.segmentation import segment_map

        probs = segment_map(
            grid, model, model_resolution, orientations=orientations, dtype=dtype
        ).data.astype(np.float32, copy=False)
        if path is not None:
            _write(path, probs)
    probs.setflags(write=False)
    _MEMORY[key] = probs
    while len(_MEMORY) > MEMORY_SIZE:
        _MEMORY.popitem(last=False)
    return probs


def clear_memory() -> None:
    """Forget the in-memory segmentations (the disk cache stays)."""
    _MEMORY.clear()

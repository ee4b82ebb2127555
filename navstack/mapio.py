"""Read and write ROS map_server maps: a YAML file naming a PGM/PNG image.

Loading follows map_server (ROS 1 ``image_loader.cpp`` and Nav2 ``map_io.cpp``, which agree
except where noted): a pixel's colour channels are averaged to a shade in [0, 1] and
``p = 1 - shade`` (``p = shade`` with ``negate``) is its occupancy probability.

- ``trinary`` (default): ``p > occupied_thresh`` -> 1.0, ``p < free_thresh`` -> 0.0, else
  unknown (NaN). As in map_server, an alpha channel is averaged in with the colours.
- ``scale``: as trinary, but ``p`` between the thresholds is kept as it is, and a pixel that
  is not fully opaque is unknown (Nav2; ROS 1 only tests alpha == 0).
- ``raw``: the rounded 8-bit grey value is an occupancy percent, 0..100 -> value / 100, else
  unknown. ``negate`` and alpha are ignored (Nav2; ROS 1 applies ``negate`` here).

Image row 0 is the top row; ``OccupancyGrid.data[0]`` is the lowest row (DESIGN.md 3).
Saving follows map_saver: trinary writes 0 (occupied, ``p >= occupied_thresh``), 254 (free,
``p <= free_thresh``), 205 (unknown); scale writes ``round((1 - p) * 255)``, unknown 205 and,
in PNG, transparent; raw writes ``round(p * 100)``, unknown 255.
"""

from __future__ import annotations

import difflib
import io
import math
import os
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
import yaml
from PIL import Image, UnidentifiedImageError

from navstack.errors import MapFormatError
from navstack.fileio import write_temp
from navstack.grid import GridInfo, OccupancyGrid
from navstack.limits import MAX_COORDINATE, MAX_IMAGE_PIXELS, MAX_YAML_BYTES, quote
from navstack.schema import YamlProblem, load_yaml, read_text_file

MapMode = Literal["trinary", "scale", "raw"]
ImageFormat = Literal["pgm", "png"]

MODES: tuple[str, ...] = ("trinary", "scale", "raw")
IMAGE_FORMATS: tuple[str, ...] = ("pgm", "png")

#: Pixel values map_saver writes.
OCCUPIED_PIXEL = 0
FREE_PIXEL = 254
UNKNOWN_PIXEL = 205
RAW_UNKNOWN_PIXEL = 255

DEFAULT_OCCUPIED_THRESH = 0.65
DEFAULT_FREE_THRESH = 0.196


@dataclass(frozen=True)
class _MapYaml:
    """The validated content of a map yaml."""

    image: Path
    resolution: float
    origin: tuple[float, float, float]
    negate: bool
    occupied_thresh: float
    free_thresh: float
    mode: str


# --------------------------------------------------------------------------- reading


def read_image(path: str | os.PathLike[str]) -> np.ndarray:
    """(rows, cols, channels) uint8 or uint16 pixels of an image file, top row first.

    Channels are 1 (grey), 2 (grey + alpha), 3 (RGB) or 4 (RGBA); palette and other colour
    modes are converted to RGB(A). 16-bit images come back as uint16 (full scale 65535).
    Raises MapFormatError naming the file when it is missing, cannot be decoded, or its
    header claims more than MAX_IMAGE_PIXELS pixels (checked before decoding).
    """
    path = Path(path)
    name = _short(path)
    try:
        if path.is_dir():
            raise MapFormatError(f"{name}: is a folder, not an image file")
        with warnings.catch_warnings():
            # our own limit is far below Pillow's bomb warning, and is checked first
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            with Image.open(path) as im:
                cols, rows = im.size
                if cols * rows > MAX_IMAGE_PIXELS:
                    raise MapFormatError(
                        f"{name}: image of {cols} x {rows} pixels is over the limit of "
                        f"{MAX_IMAGE_PIXELS} pixels"
                    )
                im.load()
                return _pixels(im)
    except FileNotFoundError as e:
        raise MapFormatError(f"{name}: image file not found") from e
    except Image.DecompressionBombError:
        raise MapFormatError(
            f"{name}: image header claims more pixels than the limit of {MAX_IMAGE_PIXELS} pixels"
        ) from None
    except UnidentifiedImageError as e:
        raise MapFormatError(f"{name}: cannot read image (not a PGM, PNG or other image)") from e
    except MapFormatError:
        raise
    except Exception as e:  # Pillow fails in many ways on damaged or hostile files
        text = str(e).splitlines()[0][:200] if str(e) else type(e).__name__
        raise MapFormatError(f"{name}: cannot read image ({text})") from None


def _short(path: Path) -> str:
    """A path for an error message: at most 200 characters (a name comes from the file)."""
    text = str(path)
    return text if len(text) <= 200 else text[:200] + "..."


def _pixels(im: Image.Image) -> np.ndarray:
    """Pillow image -> (rows, cols, channels) uint8/uint16 array."""
    mode = im.mode
    if mode in ("I", "F") or mode.startswith("I;16"):
        a = np.asarray(im)
        if a.dtype.kind == "f" or a.min(initial=0) < 0 or a.max(initial=0) > 65535:
            raise ValueError(f"unsupported pixel values for image mode {mode}")
        return a.astype(np.uint16)[..., None]
    if mode == "1":
        im = im.convert("L")
    elif mode == "P" or mode == "PA":
        im = im.convert("RGBA" if ("transparency" in im.info or mode == "PA") else "RGB")
    elif mode not in ("L", "LA", "RGB", "RGBA"):
        im = im.convert("RGBA" if "A" in mode else "RGB")
    a = np.asarray(im, dtype=np.uint8)
    return a[..., None] if a.ndim == 2 else a


def _channels(px: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
    """(rows, cols, C) pixels -> (rows, cols, 1 or 3) colour channels, (rows, cols) alpha."""
    c = px.shape[-1]
    if c in (2, 4):
        return px[..., :-1], px[..., -1]
    return px, None


def _occupancy(
    px: np.ndarray, *, mode: str, negate: bool, occupied_thresh: float, free_thresh: float
) -> np.ndarray:
    """(rows, cols, C) pixels -> (rows, cols) float32 occupancy (NaN unknown), top row first."""
    full = 65535 if px.dtype == np.uint16 else 255
    colour, alpha = _channels(px)
    if colour.shape[-1] == 1 and mode == "trinary" and alpha is not None:
        # map_server sees grey as R = G = B, so grey + alpha averages (3 * L + A) / 4.
        colour = np.repeat(colour, 3, axis=-1)
    chans = [colour] if alpha is None or mode != "trinary" else [colour, alpha[..., None]]
    n = sum(c.shape[-1] for c in chans)
    total = sum(c.astype(np.int64).sum(axis=-1) for c in chans)
    denom = float(n * full)

    if mode == "raw":
        # Nav2: round(shade * 255) as a percent; negate and alpha are not applied.
        value = (2 * 255 * total + n * full) // (2 * n * full)  # exact round half up
        return np.where(value <= 100, value / 100.0, np.nan).astype(np.float32)

    # One correctly rounded division, so p equals a threshold only when it truly does.
    p = total / denom if negate else (denom - total) / denom
    occupied = p > occupied_thresh
    free = p < free_thresh
    # trinary: in-between cells are unknown; scale: they keep p
    out = np.full(p.shape, np.nan, np.float32) if mode == "trinary" else p.astype(np.float32)
    out[free] = 0.0
    out[occupied] = 1.0
    if mode == "scale" and alpha is not None:
        out[alpha < full] = np.nan
    return out


# --------------------------------------------------------------------------- yaml


def _fail(yaml_path: Path, key: str, expected: str, value: object) -> MapFormatError:
    return MapFormatError(f"{yaml_path}: '{key}' must be {expected}, got {quote(value)}")


def _number(yaml_path: Path, key: str, value: object, expected: str) -> float:
    """A finite float from a yaml scalar (numeric strings such as '5e-2' included)."""
    if isinstance(value, bool) or not isinstance(value, (int, float, str)):
        raise _fail(yaml_path, key, expected, value)
    try:
        f = float(value)
    except (ValueError, OverflowError):
        raise _fail(yaml_path, key, expected, value) from None
    if not math.isfinite(f):
        raise _fail(yaml_path, key, expected, value)
    return f


def _check_thresholds(path: Path, occupied_thresh: float, free_thresh: float) -> None:
    for key, v in (("occupied_thresh", occupied_thresh), ("free_thresh", free_thresh)):
        if not 0.0 <= v <= 1.0:
            raise _fail(path, key, "a number in [0, 1]", v)
    if not free_thresh < occupied_thresh:
        raise MapFormatError(
            f"{path}: 'free_thresh' must be below 'occupied_thresh', got "
            f"free_thresh {free_thresh!r} >= occupied_thresh {occupied_thresh!r}"
        )


def _check_mode(path: Path, mode: object, key: str = "mode") -> str:
    if isinstance(mode, str) and mode in MODES:
        return mode
    hint = ""
    if isinstance(mode, str):
        close = difflib.get_close_matches(mode.lower(), MODES, n=1)
        hint = f" (did you mean {close[0]}?)" if close else ""
    raise MapFormatError(
        f"{path}: '{key}' must be one of {', '.join(MODES)}, got {quote(mode)}{hint}"
    )


def _read_yaml(yaml_path: Path) -> _MapYaml:
    """Parse and validate a map yaml; every problem is a one-line MapFormatError."""
    if not yaml_path.exists() and not yaml_path.is_symlink():
        raise MapFormatError(f"{yaml_path}: map yaml not found")
    text = read_text_file(yaml_path, "map yaml", MapFormatError, MAX_YAML_BYTES)
    try:
        doc = load_yaml(text)  # duplicate keys, alias bombs and deep nesting refused
    except YamlProblem as e:
        where = f" at line {e.line}, column {e.column}" if e.line is not None else ""
        raise MapFormatError(f"{yaml_path}: malformed yaml{where}: {e.problem}") from None
    if not isinstance(doc, Mapping):
        raise MapFormatError(
            f"{yaml_path}: map yaml must be a mapping of keys (image, resolution, origin, ...), "
            f"got {type(doc).__name__}"
        )

    image = doc.get("image")
    if not isinstance(image, str) or not image.strip():
        raise _fail(yaml_path, "image", "an image file name", image)
    image_path = Path(image)
    if not image_path.is_absolute():
        image_path = yaml_path.parent / image_path

    if "resolution" not in doc:
        raise MapFormatError(f"{yaml_path}: 'resolution' is missing (metres per pixel)")
    resolution = _number(yaml_path, "resolution", doc["resolution"], "a positive number")
    if resolution <= 0:
        raise _fail(yaml_path, "resolution", "a positive number", doc["resolution"])

    if "origin" not in doc:
        raise MapFormatError(
            f"{yaml_path}: 'origin' is missing ([x, y, yaw] of the lower-left pixel)"
        )
    origin = doc["origin"]
    if not isinstance(origin, (list, tuple)) or len(origin) != 3:
        raise _fail(yaml_path, "origin", "a list [x, y, yaw] of 3 numbers", origin)
    ox, oy, oyaw = (
        _number(yaml_path, "origin", v, "a list [x, y, yaw] of 3 numbers") for v in origin
    )
    if max(abs(ox), abs(oy), abs(oyaw)) > MAX_COORDINATE:
        raise _fail(yaml_path, "origin", f"within +-{MAX_COORDINATE:g} (metres, radians)", origin)

    negate = doc.get("negate", 0)
    if not isinstance(negate, (bool, int)) or negate not in (0, 1):
        raise _fail(yaml_path, "negate", "0, 1, true or false", negate)

    occ = _number(
        yaml_path,
        "occupied_thresh",
        doc.get("occupied_thresh", DEFAULT_OCCUPIED_THRESH),
        "a number in [0, 1]",
    )
    free = _number(
        yaml_path,
        "free_thresh",
        doc.get("free_thresh", DEFAULT_FREE_THRESH),
        "a number in [0, 1]",
    )
    _check_thresholds(yaml_path, occ, free)
    mode = _check_mode(yaml_path, doc.get("mode", "trinary"))
    return _MapYaml(
        image=image_path,
        resolution=resolution,
        origin=(ox, oy, oyaw),
        negate=bool(negate),
        occupied_thresh=occ,
        free_thresh=free,
        mode=mode,
    )


def load_map(yaml_path: str | os.PathLike[str]) -> OccupancyGrid:
    """Load a ROS map (yaml + PGM/PNG) into an OccupancyGrid with map_server semantics.

    ``data`` is float32 with ``data[0]`` the lowest image row: 0.0 free, 1.0 occupied, NaN
    unknown, and in ``scale``/``raw`` mode the graded values in between. Thresholds come from
    the yaml; ``meta`` holds ``yaml``, ``image``, ``mode`` and ``negate``. Raises
    MapFormatError naming the yaml and the key for any bad input.
    """
    yaml_path = Path(yaml_path)
    m = _read_yaml(yaml_path)
    try:
        px = read_image(m.image)
    except MapFormatError as e:
        raise MapFormatError(f"{yaml_path}: 'image' {e}") from e
    occ = _occupancy(
        px,
        mode=m.mode,
        negate=m.negate,
        occupied_thresh=m.occupied_thresh,
        free_thresh=m.free_thresh,
    )
    rows, cols = occ.shape
    extent = max(rows, cols) * m.resolution
    if max(abs(m.origin[0]), abs(m.origin[1])) + extent > MAX_COORDINATE:
        raise MapFormatError(
            f"{yaml_path}: 'resolution' {m.resolution:g} m x {max(rows, cols)} pixels puts the "
            f"map beyond +-{MAX_COORDINATE:g} m"
        )
    info = GridInfo(
        resolution=m.resolution,
        width=cols,
        height=rows,
        origin_x=m.origin[0],
        origin_y=m.origin[1],
        origin_yaw=m.origin[2],
    )
    return OccupancyGrid(
        info=info,
        data=np.ascontiguousarray(occ[::-1]),
        occupied_thresh=m.occupied_thresh,
        free_thresh=m.free_thresh,
        meta={"yaml": str(yaml_path), "image": str(m.image), "mode": m.mode, "negate": m.negate},
    )


# --------------------------------------------------------------------------- writing


def _encode(grid: OccupancyGrid, mode: str, image_format: str) -> np.ndarray:
    """(rows, cols[, 4]) uint8 image of the grid, top row first, as map_saver writes it."""
    data = grid.data[::-1]
    unknown = np.isnan(data)
    if mode == "trinary":
        img = np.full(data.shape, UNKNOWN_PIXEL, dtype=np.uint8)
        with np.errstate(invalid="ignore"):
            img[data <= grid.free_thresh] = FREE_PIXEL
            img[data >= grid.occupied_thresh] = OCCUPIED_PIXEL
        return img
    p = np.clip(np.nan_to_num(data, nan=0.0), 0.0, 1.0).astype(np.float64)
    if mode == "raw":
        img = np.floor(p * 100.0 + 0.5).astype(np.uint8)
        img[unknown] = RAW_UNKNOWN_PIXEL
        return img
    img = np.floor((1.0 - p) * 255.0 + 0.5).astype(np.uint8)
    img[unknown] = UNKNOWN_PIXEL
    if image_format == "png":  # Nav2 writes scale maps with alpha: unknown is transparent
        alpha = np.where(unknown, 0, 255).astype(np.uint8)
        return np.stack([img, img, img, alpha], axis=-1)
    return img


def _pgm_bytes(img: np.ndarray, resolution: float) -> bytes:
    rows, cols = img.shape
    header = f"P5\n# CREATOR: navstack.mapio {resolution:.3f} m/pix\n{cols} {rows}\n255\n"
    return header.encode("ascii") + np.ascontiguousarray(img).tobytes()


def _png_bytes(img: np.ndarray) -> bytes:
    buf = io.BytesIO()
    Image.fromarray(img).save(buf, format="PNG")
    return buf.getvalue()


def save_map(
    grid: OccupancyGrid,
    yaml_path: str | os.PathLike[str],
    *,
    mode: MapMode = "trinary",
    image_format: ImageFormat = "pgm",
) -> None:
    """Write ``grid`` as a map_saver map: ``yaml_path`` and the image beside it.

    The image is named after the yaml (``office.yaml`` -> ``office.pgm``). Both files are
    written to temp files first and moved into place with ``os.replace``, so a failure leaves
    any previous map intact. ``load_map`` gives back the same data for trinary grids (0/1/NaN)
    and for scale/raw grids quantised as those modes load them, as long as unknown cells can
    be told apart (a warning says when they cannot).
    """
    yaml_path = Path(yaml_path)
    if yaml_path.suffix.lower() not in (".yaml", ".yml"):
        raise MapFormatError(f"{yaml_path}: map yaml path must end in .yaml or .yml")
    mode = _check_mode(yaml_path, mode, key="mode")  # type: ignore[assignment]
    fmt = image_format.lower() if isinstance(image_format, str) else image_format
    if fmt not in IMAGE_FORMATS:
        raise MapFormatError(
            f"{yaml_path}: 'image_format' must be one of {', '.join(IMAGE_FORMATS)}, "
            f"got {image_format!r}"
        )
    _check_thresholds(yaml_path, float(grid.occupied_thresh), float(grid.free_thresh))
    info = grid.info
    if not (info.resolution > 0 and math.isfinite(info.resolution)):
        raise _fail(yaml_path, "resolution", "a positive number", info.resolution)

    has_unknown = bool(np.isnan(grid.data).any())
    unknown_p = (255 - UNKNOWN_PIXEL) / 255
    if (
        has_unknown
        and mode == "trinary"
        and not (grid.free_thresh <= unknown_p <= grid.occupied_thresh)
    ):
        warnings.warn(
            f"{yaml_path}: unknown cells are written as {UNKNOWN_PIXEL}, which loads as known "
            f"with free_thresh {grid.free_thresh}, occupied_thresh {grid.occupied_thresh}",
            stacklevel=2,
        )
    if has_unknown and mode == "scale" and fmt == "pgm":
        warnings.warn(
            f"{yaml_path}: pgm has no alpha, so unknown cells written as {UNKNOWN_PIXEL} load "
            "back as a grey value in scale mode; use image_format='png'",
            stacklevel=2,
        )

    image_path = yaml_path.with_suffix(f".{fmt}")
    img = _encode(grid, mode, fmt)
    payload = _pgm_bytes(img, info.resolution) if fmt == "pgm" else _png_bytes(img)
    meta = {
        "image": image_path.name,
        "mode": mode,
        "resolution": float(info.resolution),
        "origin": [float(info.origin_x), float(info.origin_y), float(info.origin_yaw)],
        "negate": 0,
        "occupied_thresh": float(grid.occupied_thresh),
        "free_thresh": float(grid.free_thresh),
    }
    text = yaml.safe_dump(meta, sort_keys=False, default_flow_style=None)

    yaml_path.parent.mkdir(parents=True, exist_ok=True)
    tmps: list[Path] = []
    try:
        tmps.append(write_temp(image_path, payload))
        tmps.append(write_temp(yaml_path, text.encode("utf-8")))
        os.replace(tmps[0], image_path)
        os.replace(tmps[1], yaml_path)
    finally:
        for t in tmps:
            t.unlink(missing_ok=True)

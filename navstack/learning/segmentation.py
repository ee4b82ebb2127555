"""Whole-map collision segmentation with a collision network (paper Sec. III-B, DESIGN.md 6).

For each orientation ``phi_k = k * 2 pi / K`` (map frame, K = 8 by default) the map is
resampled onto a *canvas*: a lattice rotated by ``phi_k``, anchored at the centre of map cell
[0, 0], whose axis -2 runs along ``forward = (cos phi, sin phi)`` and axis -1 along
``left = (-sin phi, cos phi)``:

    canvas[u, v] = map cell containing  centre(cell [0, 0]) + u * forward + v * left   (cells)

(UNKNOWN off the map; the canvas spans every lattice point nearest to a map cell centre, plus
n/2 cells before and n/2 - 1 after, which is the paper's UNKNOWN padding). An ``n x n`` window
of the canvas is then exactly a :func:`~navstack.learning.patches.extract_patches` patch of
the pose (lattice point, phi), so one FCN pass gives the patch classifier at every lattice
point. "Rotating back" reads, for each map cell, the lattice point nearest its centre.

- At multiples of 90 degrees the lattice *is* the map lattice, the canvas is an exact
  permutation of the map (``np.rot90(np.flipud(map), 3 - phi / 90deg)``: the map rotated in
  its image view, row 0 at the top) and the result equals the patch classifier at the cell
  centre with heading phi, up to float summation order (tested to 1e-5).
- At 45 degrees the nearest lattice point lies up to 0.71 cells from the cell centre; the
  result equals the patch classifier at that lattice point's pose (tested to 1e-5), which is
  the cell-centre patch shifted by that sub-cell offset (nearest-neighbour resampling).
  Measured against the cell-centre patch on a 40 x 37 room map (n = 20): 3.7 % of the patch
  pixels differ (at object edges); the collision probability of a He-initialised random
  network differs by 0.03-0.05 on average and 0.24-0.53 at worst (seeds 0-3); a trained
  network's figure depends on how sharply it answers edges. The tests pin the pixel share
  (< 5 %) and, for one seeded network, mean < 0.05 and max < 0.3.

The per-cell maximum over orientations is the result; cells UNKNOWN in the map are NaN.
Big canvases are cut into tiles (exact: the networks are translation equivariant; tiles start
at multiples of the pooled FCN's stride 4 and overlap it by one output). Windows of the map
are :class:`navstack.costmap.CellWindow`; a map at another resolution than the model's is
resampled by :mod:`navstack.learning.resample` (:func:`segment_map`).
"""

from __future__ import annotations

import math

import numpy as np
import torch

from navstack.costmap import CellWindow
from navstack.errors import ConfigError
from navstack.grid import GridInfo, OccupancyGrid
from navstack.learning.models import CollisionNet
from navstack.learning.patches import lattice_canvas as _canvas
from navstack.learning.patches import padded_map, unknown_cells
from navstack.learning.resample import on_model_grid
from navstack.limits import MAX_ORIENTATIONS

#: Output cells per tile side when a canvas is cut into tiles (a multiple of 4).
DEFAULT_TILE = 256

#: Input cells per network batch (peak activations ~0.55 kB per input cell for n = 60).
BATCH_CELLS = 1 << 19

DtypeLike = torch.dtype | str

_DTYPES = {
    "float32": torch.float32,
    "fp32": torch.float32,
    "bfloat16": torch.bfloat16,
    "bf16": torch.bfloat16,
    "float16": torch.float16,
    "fp16": torch.float16,
}


def _dtype(dtype: DtypeLike) -> torch.dtype:
    if isinstance(dtype, torch.dtype):
        if not dtype.is_floating_point:
            raise ValueError(f"dtype must be a floating point torch dtype, got {dtype}")
        return dtype
    try:
        return _DTYPES[str(dtype).lower()]
    except KeyError:
        raise ValueError(f"dtype must be one of {', '.join(_DTYPES)}, got {dtype!r}") from None


def _orientation_count(orientations: object) -> int:
    if isinstance(orientations, bool) or not isinstance(orientations, (int, np.integer)):
        raise ValueError(f"orientations must be a positive int, got {orientations!r}")
    if orientations < 1:
        raise ValueError(f"orientations must be >= 1, got {orientations}")
    if orientations > MAX_ORIENTATIONS:
        raise ConfigError(f"orientations must be <= {MAX_ORIENTATIONS}, got {orientations}")
    return int(orientations)


def orientation_angles(orientations: int = 8) -> np.ndarray:
    """(K,) map-frame headings k * 2 pi / K, k = 0..K-1, in radians."""
    k = _orientation_count(orientations)
    return np.arange(k) * (2.0 * math.pi / k)


def influence_radius(n: int, orientations: int = 8) -> int:
    """Cells (Chebyshev) within which a map change can alter the segmentation of a cell.

    A learned layer that re-segments a changed window must recompute the window grown by
    this many cells: n / 2 when all orientations are multiples of 90 degrees, else
    n/2 * sqrt(2) plus the sub-cell lattice offset and the nearest-neighbour rounding.
    """
    c = n // 2
    k = _orientation_count(orientations)
    if 4 % k == 0:
        return c
    return math.ceil(c * math.sqrt(2.0) + 0.5 * math.sqrt(2.0) + 0.5) + 1


def collision_probability(logits: torch.Tensor) -> torch.Tensor:
    """(B, 2, ...) logits (free, collision) -> (B, ...) float32 softmax collision probability."""
    return torch.softmax(logits.float(), dim=1)[:, 1]


def _model_device(model: torch.nn.Module, device: str | torch.device | None) -> torch.device:
    p = next(model.parameters(), None)
    here = p.device if p is not None else torch.device("cpu")
    if device is None:
        return here
    dev = torch.device(device)
    if dev != here:
        model.to(dev)  # nn.Module.to is in place
        p = next(model.parameters(), None)
        dev = p.device if p is not None else dev
    return dev


class _Runner:
    """Runs a model in inference mode on a device with optional autocast."""

    def __init__(
        self, model: CollisionNet, device: str | torch.device | None, dtype: DtypeLike
    ) -> None:
        self.model = model
        self.device = _model_device(model, device)
        self.dtype = _dtype(dtype)

    def __call__(self, batch: np.ndarray) -> np.ndarray:
        """(B, H, W) float32 inputs -> (B, H - n + 1, W - n + 1) float32 collision probs."""
        x = torch.from_numpy(np.ascontiguousarray(batch, dtype=np.float32))[:, None]
        x = x.to(self.device)
        was_training = self.model.training
        self.model.eval()
        try:
            with torch.inference_mode():
                if self.dtype == torch.float32:
                    logits = self.model(x)
                else:
                    with torch.autocast(self.device.type, dtype=self.dtype):
                        logits = self.model(x)
                return collision_probability(logits).cpu().numpy()
        finally:
            self.model.train(was_training)


def classify_patches(
    model: CollisionNet,
    patches: np.ndarray,
    *,
    batch_size: int = 4096,
    device: str | torch.device | None = None,
    dtype: DtypeLike = torch.float32,
) -> np.ndarray:
    """(N, n, n) patches -> (N,) float32 collision probabilities: the patch classifier."""
    p = np.asarray(patches, dtype=np.float32)
    n = model.input_size
    if p.ndim != 3 or p.shape[1:] != (n, n):
        raise ValueError(f"patches must be (N, {n}, {n}), got shape {p.shape}")
    run = _Runner(model, device, dtype)
    out = np.empty(len(p), dtype=np.float32)
    for s in range(0, len(p), batch_size):
        out[s : s + batch_size] = run(p[s : s + batch_size]).reshape(-1)
    return out


def _check_window(window: CellWindow | None, shape: tuple[int, int]) -> CellWindow:
    """``window`` (the whole map when None) validated: non-empty and inside a map of ``shape``."""
    if window is None:
        return CellWindow(0, shape[0], 0, shape[1])
    if not isinstance(window, CellWindow):
        raise TypeError(
            f"window must be a navstack.costmap.CellWindow or None, got {type(window).__name__}"
        )
    r0, r1, c0, c1 = window.row0, window.row1, window.col0, window.col1
    if not (0 <= r0 < r1 <= shape[0] and 0 <= c0 < c1 <= shape[1]):
        raise ValueError(
            f"window rows {r0}:{r1}, cols {c0}:{c1} must be non-empty and inside the "
            f"{shape[0]} x {shape[1]} map"
        )
    return window


def rotated_canvas(
    trinary: np.ndarray, n: int, angle: float, window: CellWindow | None = None
) -> np.ndarray:
    """(Hc, Wc) float32: the map rotated for heading ``angle`` (radians, map frame) and
    padded with UNKNOWN, as the FCN sees it for the cells of ``window`` (whole map by default).

    ``canvas[u, v]`` is the map cell containing ``centre(cell [0, 0]) + u' * forward +
    v' * left`` (u', v' the lattice coordinates of canvas index u, v); any n x n window of it
    is an :func:`~navstack.learning.patches.extract_patches` patch. At multiples of 90 degrees
    it equals ``np.rot90(np.flipud(map), 3 - angle / 90deg)`` padded by n/2 before and
    n/2 - 1 after on both axes.
    """
    t = np.asarray(trinary, dtype=np.float32)
    if t.ndim != 2:
        raise ValueError(f"trinary map must be 2-D [rows, cols], got shape {t.shape}")
    win = _check_window(window, t.shape)
    return _canvas(padded_map(t), int(n), float(angle), win).values


def _tiles(h: int, w: int, n: int, tile: int, stride: int) -> list[tuple[slice, slice, int, int]]:
    """Tiles of an (h, w) canvas: (input rows, input cols, kept output rows, kept cols)."""
    ho, wo = h - n + 1, w - n + 1
    ext = 1 if stride > 1 else 0  # one more output keeps the stride-4 interpolation exact
    out = []
    for r in range(0, ho, tile):
        kr = min(tile, ho - r)
        for q in range(0, wo, tile):
            kq = min(tile, wo - q)
            rows = slice(r, min(h, r + kr + ext + n - 1))
            cols = slice(q, min(w, q + kq + ext + n - 1))
            out.append((rows, cols, kr, kq))
    return out


#: Band heights tried when a canvas's needed outputs are not a rectangle (the diagonal
#: headings' diamond): the cheapest cover by row bands, each cropped to its needed columns.
_BANDS = (4, 8, 12, 16, 24, 32, 48, 64, 96, 128, 192, 256)
#: Cost model of one band (only its choice depends on it, never a result): output cells
#: grown by 3 (the dilated FCN's fc2/fc3 footprint, where almost all its work is), input
#: cells at 1 % of that (conv1 and conv2), and a fixed cost per network call.
_BAND_HALO, _BAND_INPUT_SHARE, _BAND_CALL = 3, 0.01, 600.0


def _band_tiles(
    needed: tuple[np.ndarray, np.ndarray], h: int, n: int, tile: int
) -> list[tuple[slice, slice, int, int]]:
    """Tiles of a canvas of ``h`` rows of a stride-1 network that compute only the outputs in
    ``needed`` (rows, cols) and their row bands' column spans, with the band height that
    costs least; as :func:`_tiles`, each (input rows, input cols, kept rows, kept cols)."""
    ho = h - n + 1
    u, v = (np.asarray(a).ravel() for a in needed)
    lo = np.full(ho, np.iinfo(np.int64).max, dtype=np.int64)
    hi = np.full(ho, -1, dtype=np.int64)
    np.minimum.at(lo, u, v)
    np.maximum.at(hi, u, v)
    rows_used = np.flatnonzero(hi >= 0)
    if len(rows_used) == 0:
        return []
    first, last = int(rows_used[0]), int(rows_used[-1]) + 1

    def cover(band: int) -> list[tuple[int, int, int, int]]:
        spans = []
        for r in range(first, last, band):
            kr = min(band, last - r)
            h_lo, h_hi = lo[r : r + kr], hi[r : r + kr]
            if (h_hi < 0).all():
                continue
            q0, q1 = int(h_lo.min()), int(h_hi.max()) + 1
            for q in range(q0, q1, tile):
                spans.append((r, kr, q, min(tile, q1 - q)))
        return spans

    def cost(spans: list[tuple[int, int, int, int]]) -> float:
        return sum(
            (kr + _BAND_HALO) * (kq + _BAND_HALO)
            + _BAND_INPUT_SHARE * (kr + n - 1) * (kq + n - 1)
            + _BAND_CALL
            for _, kr, _, kq in spans
        )

    best = min((cover(b) for b in _BANDS if b <= tile), key=cost)
    return [(slice(r, r + kr + n - 1), slice(q, q + kq + n - 1), kr, kq) for r, kr, q, kq in best]


def _run_canvases(
    run: _Runner,
    canvases: list[np.ndarray],
    *,
    tile: int,
    batch_cells: int = BATCH_CELLS,
    needed: list[tuple[np.ndarray, np.ndarray]] | None = None,
) -> list[np.ndarray]:
    """FCN collision probabilities of each canvas: (Hc - n + 1, Wc - n + 1) float32 each.
    With ``needed`` (per canvas, the (rows, cols) of the outputs that will be read) a
    stride-1 network computes only those outputs' row-band spans; the others stay unset."""
    model = run.model
    n = model.input_size
    stride = int(getattr(model, "output_stride", 1))
    if tile % 4 != 0 or tile < 4:
        raise ValueError(f"tile must be a positive multiple of 4, got {tile}")
    outs = [np.empty((h - n + 1, w - n + 1), dtype=np.float32) for h, w in map(np.shape, canvases)]
    jobs: dict[tuple[int, int], list[tuple[int, slice, slice, int, int]]] = {}
    for ci, cv in enumerate(canvases):
        if needed is not None and stride == 1:
            tiles = _band_tiles(needed[ci], cv.shape[0], n, tile)
        else:
            tiles = _tiles(*cv.shape, n, tile, stride)
        for rows, cols, kr, kq in tiles:
            shape = (rows.stop - rows.start, cols.stop - cols.start)
            jobs.setdefault(shape, []).append((ci, rows, cols, kr, kq))
    for (h, w), items in jobs.items():
        per_batch = max(1, batch_cells // (h * w))
        for s in range(0, len(items), per_batch):
            group = items[s : s + per_batch]
            probs = run(np.stack([canvases[ci][rows, cols] for ci, rows, cols, _, _ in group]))
            for p, (ci, rows, cols, kr, kq) in zip(probs, group, strict=True):
                outs[ci][rows.start : rows.start + kr, cols.start : cols.start + kq] = p[:kr, :kq]
    return outs


def segment_orientations(
    model: CollisionNet,
    trinary: np.ndarray,
    *,
    orientations: int = 8,
    window: CellWindow | None = None,
    device: str | torch.device | None = None,
    dtype: DtypeLike = torch.float32,
    tile: int = DEFAULT_TILE,
    known_only: bool = False,
) -> np.ndarray:
    """(K, h, w) float32 collision probability per orientation k * 360 / K degrees for the
    cells of ``window`` (the whole map by default), unknown cells not masked; with
    ``known_only`` the network skips what only unknown cells need and they are NaN.

    Entry ``[k, r, c]`` is the network's output for the pose at cell ``[window.row0 + r,
    window.col0 + c]`` with map-frame heading ``orientation_angles(K)[k]`` (module docstring
    for the lattice).
    """
    t = np.asarray(trinary, dtype=np.float32)
    if t.ndim != 2:
        raise ValueError(f"trinary map must be 2-D [rows, cols], got shape {t.shape}")
    win = _check_window(window, t.shape)
    k = _orientation_count(orientations)
    if k > 1 and getattr(model, "orientation_free", False):  # one pass answers every heading
        one = segment_orientations(
            model,
            t,
            orientations=1,
            window=win,
            device=device,
            dtype=dtype,
            tile=tile,
            known_only=known_only,
        )
        return np.repeat(one, k, axis=0)
    run = _Runner(model, device, dtype)
    padded = padded_map(t)
    n = model.input_size
    canvases = [_canvas(padded, n, float(phi), win) for phi in orientation_angles(orientations)]
    known = ~unknown_cells(t[win.slices]) if known_only else None
    if known is not None and not known.any():
        return np.full((k, *win.shape), np.nan, dtype=np.float32)
    probs = _run_canvases(
        run,
        [cv.values for cv in canvases],
        tile=tile,
        needed=[
            (cv.out_u, cv.out_v) if known is None else (cv.out_u[known], cv.out_v[known])
            for cv in canvases
        ],
    )
    out = np.stack([p[cv.out_u, cv.out_v] for p, cv in zip(probs, canvases, strict=True)])
    if known is not None:
        out[:, ~known] = np.nan  # never computed
    return out


def segment_changed(
    model: CollisionNet,
    trinary: np.ndarray,
    changed: CellWindow,
    planes: np.ndarray,
    *,
    device: str | torch.device | None = None,
    dtype: DtypeLike = torch.float32,
    tile: int = DEFAULT_TILE,
) -> CellWindow:
    """Bring the per-heading outputs ``planes`` (K, rows, cols), those of
    :func:`segment_orientations` for the map before a change, up to date with ``trinary``
    after the cells of ``changed`` changed; return the window whose per-cell maximum may
    have moved (``changed`` grown by :func:`influence_radius`).

    Each heading recomputes only the outputs whose n x n window reads a changed cell: in its
    canvas the changed cells' lattice points lie in a box, grown by n - 1 and the one-cell
    reach of nearest-neighbour resampling; at 0 degrees that is (changed + n) squared instead
    of the (changed + 2 x influence radius) square all headings need together. Unknown cells
    become NaN. Equal to ``segment_orientations`` of the new map on every cell (tested)."""
    t = np.asarray(trinary, dtype=np.float32)
    if t.ndim != 2:
        raise ValueError(f"trinary map must be 2-D [rows, cols], got shape {t.shape}")
    changed = _check_window(changed, t.shape)
    k = planes.shape[0]
    _orientation_count(k)
    if planes.shape[1:] != t.shape:
        raise ValueError(f"planes of shape {planes.shape} do not match the map {t.shape}")
    n = model.input_size
    grown = changed.grow(influence_radius(n, k), t.shape)
    known = ~unknown_cells(t[grown.slices])
    view = planes[(slice(None), *grown.slices)]  # a view: written in place
    view[:, ~known] = np.nan
    if getattr(model, "orientation_free", False) or int(getattr(model, "output_stride", 1)) != 1:
        # one pass answers every heading; or a strided network, whose interpolated outputs
        # reach past its window: every heading of the grown window
        view[:] = segment_orientations(
            model, t, orientations=k, window=grown, device=device, dtype=dtype, tile=tile,
            known_only=True,
        )  # fmt: skip
        return grown
    run = _Runner(model, device, dtype)
    padded = padded_map(t)
    c = n // 2
    r0, c0 = changed.row0 - grown.row0, changed.col0 - grown.col0
    inner = (slice(r0, r0 + changed.shape[0]), slice(c0, c0 + changed.shape[1]))
    canvases, needed, masks = [], [], []
    for phi in orientation_angles(k):
        cv = _canvas(padded, n, float(phi), grown)
        cu, cvv = cv.out_u[inner], cv.out_v[inner]
        # input pixels a changed cell can feed: its lattice point's, +-1 for the rounding
        u_lo, u_hi = int(cu.min()) + c - 1, int(cu.max()) + c + 1
        v_lo, v_hi = int(cvv.min()) + c - 1, int(cvv.max()) + c + 1
        hit = (
            known
            & (cv.out_u >= u_lo - (n - 1))
            & (cv.out_u <= u_hi)
            & (cv.out_v >= v_lo - (n - 1))
            & (cv.out_v <= v_hi)
        )
        canvases.append(cv)
        masks.append(hit)
        needed.append((cv.out_u[hit], cv.out_v[hit]))
    probs = _run_canvases(run, [cv.values for cv in canvases], tile=tile, needed=needed)
    for plane, p, cv, hit in zip(view, probs, canvases, masks, strict=True):
        plane[hit] = p[cv.out_u[hit], cv.out_v[hit]]
    return grown


def segment(
    model: CollisionNet,
    grid_trinary: np.ndarray,
    info: GridInfo | None = None,
    *,
    orientations: int = 8,
    device: str | torch.device | None = None,
    dtype: DtypeLike = torch.float32,
    tile: int = DEFAULT_TILE,
) -> np.ndarray:
    """(rows, cols) float32 collision probability of a trinary map: the max over
    ``orientations`` headings of the network output; NaN where the map is UNKNOWN.

    The map must be at the model's resolution (see :func:`segment_map` otherwise); ``info``
    only checks the shape. ``device=None`` runs where the model is (a given device moves the
    model there); ``dtype`` ``torch.bfloat16`` runs under ``torch.autocast``.
    """
    t = np.asarray(grid_trinary, dtype=np.float32)
    if info is not None and t.shape != info.shape:
        raise ValueError(f"trinary map shape {t.shape} != grid shape {info.shape}")
    return segment_window(
        model, t, None, orientations=orientations, device=device, dtype=dtype, tile=tile
    )


def segment_window(
    model: CollisionNet,
    grid_trinary: np.ndarray,
    window: CellWindow | None,
    *,
    orientations: int = 8,
    device: str | torch.device | None = None,
    dtype: DtypeLike = torch.float32,
    tile: int = DEFAULT_TILE,
) -> np.ndarray:
    """``window.shape`` float32 segmentation of the cells of ``window`` only, equal to
    ``segment(model, grid_trinary)[window.slices]``: the canvases read the whole map around
    the window and share the full map's lattice. ``window`` must be non-empty and inside the
    map (ValueError otherwise); ``None`` is the whole map."""
    t = np.asarray(grid_trinary, dtype=np.float32)
    if t.ndim != 2:
        raise ValueError(f"trinary map must be 2-D [rows, cols], got shape {t.shape}")
    win = _check_window(window, t.shape)
    probs = segment_orientations(
        model,
        t,
        orientations=orientations,
        window=win,
        device=device,
        dtype=dtype,
        tile=tile,
        known_only=True,  # unknown cells are NaN at every heading, so in the maximum too
    ).max(axis=0)
    return probs


def segment_map(
    grid: OccupancyGrid,
    model: CollisionNet,
    model_resolution: float = 0.05,
    *,
    orientations: int = 8,
    device: str | torch.device | None = None,
    dtype: DtypeLike = torch.float32,
    tile: int = DEFAULT_TILE,
) -> OccupancyGrid:
    """Collision-probability grid of an occupancy map, on the map's own grid.

    The map's trinary view (map_server thresholds) is resampled to ``model_resolution`` by
    nearest neighbour when it differs (:func:`~navstack.learning.resample.resample_trinary`),
    segmented, and brought back with :func:`~navstack.learning.resample.resample_back` (max
    over the model cells inside each map cell); cells unknown in the map are NaN. ``meta``
    records the model and the settings.
    """
    _orientation_count(orientations)  # before anything is allocated
    probs = on_model_grid(
        grid,
        model_resolution,
        lambda work, work_info: segment_orientations(
            model,
            work,
            orientations=orientations,
            device=device,
            dtype=dtype,
            tile=tile,
            known_only=work_info == grid.info,  # then unknown cells are NaN anyway
        ).max(axis=0),
    )
    meta = {
        "source": "segmentation",
        "model_type": getattr(model, "model_type", type(model).__name__),
        "input_size": model.input_size,
        "model_resolution": float(model_resolution),
        "orientations": int(orientations),
    }
    return OccupancyGrid(
        info=grid.info,
        data=probs,
        occupied_thresh=grid.occupied_thresh,
        free_thresh=grid.free_thresh,
        meta=meta,
    )

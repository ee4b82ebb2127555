"""Rotated occupancy patches: the network's view of the map around a pose (DESIGN.md 3).

The patch of pose S = (x, y, theta) has n x n cells of the map's resolution, centred on S:

    patch[i, j] = map cell containing  S + (i - n // 2) * res * forward + (j - n // 2) * res * left

with ``forward = (cos theta, sin theta)`` and ``left = (-sin theta, cos theta)`` (theta taken
in the map frame, i.e. minus the origin yaw). So index ``i`` (axis -2) grows along the
heading, index ``j`` (axis -1) grows to the left of it, and ``patch[n // 2, n // 2]`` is the
cell of S itself. Sampling is nearest neighbour (the cell containing the point); points off
the map read UNKNOWN (0.5). At theta = 0 the patch is the map window transposed
(``patch[i, j] = map[row + j - n//2, col + i - n//2]``); at multiples of 90 degrees, with S at
a cell centre, every sample point is a cell centre, so the patch is an exact permutation of a
map window — the property that makes :func:`navstack.learning.segmentation.segment` equal the
patch classifier there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from navstack.grid import UNKNOWN, GridInfo

if TYPE_CHECKING:
    from navstack.costmap import CellWindow

#: Patch cells gathered per chunk (bounds the memory of the index arrays to ~50 MB).
CHUNK_CELLS = 2_000_000


def unknown_cells(trinary: np.ndarray) -> np.ndarray:
    """Boolean mask of the cells a trinary map does not know (NaN or UNKNOWN)."""
    return np.isnan(trinary) | (trinary == np.float32(UNKNOWN))


def padded_map(trinary: np.ndarray) -> np.ndarray:
    """(rows + 2, cols + 2) float32 copy of a trinary map in a one-cell UNKNOWN frame; NaN
    cells read UNKNOWN. Clipping any cell index into it reads UNKNOWN for points off the map."""
    t = np.asarray(trinary, dtype=np.float32)
    if t.ndim != 2:
        raise ValueError(f"trinary map must be 2-D [rows, cols], got shape {t.shape}")
    out = np.full((t.shape[0] + 2, t.shape[1] + 2), UNKNOWN, dtype=np.float32)
    out[1:-1, 1:-1] = np.where(np.isnan(t), np.float32(UNKNOWN), t)
    return out


def snap_trig(angle: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(cos, sin) of ``angle`` (radians), exactly 0 / +-1 at multiples of 90 degrees (to 1e-9
    rad), so right-angle rotations sample exact cell centres."""
    a = np.asarray(angle, dtype=np.float64)
    c, s = np.cos(a), np.sin(a)
    quarter = a / (math.pi / 2)
    k = np.round(quarter)
    right = np.abs(quarter - k) < 1e-9 / (math.pi / 2)
    k = k.astype(np.int64) % 4
    c = np.where(right, np.array([1.0, 0.0, -1.0, 0.0])[k], c)
    s = np.where(right, np.array([0.0, 1.0, 0.0, -1.0])[k], s)
    return c, s


def gather_cells_framed(padded: np.ndarray, xf: np.ndarray, yf: np.ndarray) -> np.ndarray:
    """Values of the map cells containing continuous map points, in the frame of ``padded``.

    ``padded`` is :func:`padded_map` output; ``xf``, ``yf`` are float arrays of broadcastable
    shape, measured in cells from the map's lower-left corner plus 1 for the frame (map cell
    [r, c] spans [c + 1, c + 2) x [r + 1, r + 2)). Points off the map read UNKNOWN. Returns
    float32 of the broadcast shape.
    """
    rows, cols = padded.shape
    xf, yf = np.broadcast_arrays(xf, yf)
    # Truncation equals floor wherever the result is >= 0, and everything that truncates
    # below 0 is clipped onto the UNKNOWN frame anyway.
    r = yf.astype(np.int32)
    c = xf.astype(np.int32)
    np.clip(r, 0, rows - 1, out=r)
    np.clip(c, 0, cols - 1, out=c)
    r *= cols
    r += c
    return padded.ravel().take(r)


def extract_patches(
    trinary: np.ndarray,
    info: GridInfo,
    poses: np.ndarray,
    n: int,
    *,
    chunk_cells: int = CHUNK_CELLS,
) -> np.ndarray:
    """(N, n, n) float32 patches of a (rows, cols) trinary map at (N, 3) world poses (x, y, theta).

    Axis -2 runs forward along theta, axis -1 to the left, centre index n // 2 at the pose
    (module docstring); nearest-neighbour sampling, UNKNOWN off the map. Vectorised over
    poses in chunks of ``chunk_cells`` patch cells.
    """
    t = np.asarray(trinary)
    if t.shape != info.shape:
        raise ValueError(f"trinary map shape {t.shape} != grid shape {info.shape}")
    p = np.asarray(poses, dtype=np.float64)
    if p.ndim == 1 and p.shape == (3,):
        p = p[None]
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"poses must be (N, 3) world x, y, theta, got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError("poses must be finite")
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"patch size n must be a positive int, got {n!r}")
    n = int(n)
    padded = padded_map(t)
    out = np.empty((len(p), n, n), dtype=np.float32)
    if len(p) == 0:
        return out

    m = info.world_to_map(p[:, :2]) / info.resolution  # (N, 2) continuous x, y in cells
    # A pose farther than the patch reach off the map sees only UNKNOWN: clip it (keeps int32
    # indices safe for any finite pose).
    reach = n + 2.0
    mx = np.clip(m[:, 0], -reach, info.width + reach)
    my = np.clip(m[:, 1], -reach, info.height + reach)
    c, s = snap_trig(p[:, 2] - info.origin_yaw)
    off = np.arange(n, dtype=np.float64) - n // 2  # (n,)

    step = max(1, int(chunk_cells) // (n * n))
    x = np.empty((step, n, n), dtype=np.float64)
    y = np.empty((step, n, n), dtype=np.float64)
    for a in range(0, len(p), step):
        b = min(len(p), a + step)
        ca, sa = c[a:b, None], s[a:b, None]
        # point = S + i * forward + j * left, forward = (c, s), left = (-s, c); +1 for the frame
        x_i = (mx[a:b, None] + 1.0) + off * ca  # (m, n) along i
        y_i = (my[a:b, None] + 1.0) + off * sa
        x_j = -off * sa  # (m, n) along j
        y_j = off * ca
        xb, yb = x[: b - a], y[: b - a]
        np.add(x_i[:, :, None], x_j[:, None, :], out=xb)
        np.add(y_i[:, :, None], y_j[:, None, :], out=yb)
        out[a:b] = gather_cells_framed(padded, xb, yb)
    return out


@dataclass
class Canvas:
    """One orientation's canvas and where each window cell reads its output."""

    values: np.ndarray  # (Hc, Wc) float32
    out_u: np.ndarray  # (h, w) int64 output row of each window cell
    out_v: np.ndarray  # (h, w) int64 output col


def lattice_canvas(padded: np.ndarray, n: int, phi: float, win: CellWindow) -> Canvas:
    """The rotated-lattice canvas of heading ``phi`` covering the cells of ``win`` (of
    ``padded``, a :func:`padded_map`), for a network of receptive field ``n``: its output
    ``[out_u, out_v]`` is the pose at each window cell, heading ``phi``."""
    c = n // 2
    cs, sn = (float(v) for v in snap_trig(phi))
    rows = np.arange(win.row0, win.row1, dtype=np.float64)[:, None]
    cols = np.arange(win.col0, win.col1, dtype=np.float64)[None, :]
    # lattice coordinates of each cell centre relative to the anchor (centre of cell [0, 0])
    ua = np.rint(cols * cs + rows * sn).astype(np.int64)
    vb = np.rint(-cols * sn + rows * cs).astype(np.int64)
    u_lo, v_lo = int(ua.min()), int(vb.min())
    u = np.arange(u_lo - c, int(ua.max()) + n - c, dtype=np.float64)[:, None]
    v = np.arange(v_lo - c, int(vb.max()) + n - c, dtype=np.float64)[None, :]
    # map point (cells) = (0.5, 0.5) + u * forward + v * left; +1 for the frame of `padded`
    xf = 1.5 + u * cs - v * sn
    yf = 1.5 + u * sn + v * cs
    return Canvas(gather_cells_framed(padded, xf, yf), ua - u_lo, vb - v_lo)

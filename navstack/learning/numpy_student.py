"""The bundled student network run with numpy alone: a whole map segmented without importing torch.

Importing torch costs a command more than segmenting a map with the single-pass student
(about 1.5 s against a few tens of milliseconds here), so ``navstack segment`` runs a student
checkpoint with this module instead: :func:`read_state_dict` reads ``model.pkl`` (a
``torch.save`` zip archive) with a restricted unpickler that knows only the names a state dict
of plain tensors uses, :class:`NumpyStudent` runs the network (each dilated 3 x 3 convolution
as one matrix product over the nine shifted views of its input, in row bands that bound the
memory), and :func:`segment_map` reads the map on the same lattice as
:func:`navstack.learning.segmentation.segment_map`, whose result it equals to float32
rounding (tested against the torch network).
"""

from __future__ import annotations

import io
import math
import pickle
import zipfile
import zlib
from collections import OrderedDict
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from navstack.errors import CheckpointError
from navstack.grid import OccupancyGrid
from navstack.learning.checkpoint import ModelConfig, check_weights_file, read_checkpoint
from navstack.learning.patches import lattice_canvas, padded_map, unknown_cells
from navstack.learning.resample import on_model_grid
from navstack.limits import MAX_WEIGHTS_BYTES

#: The student's dilations and input size (``navstack.learning.models.StudentNet``).
DILATIONS = (1, 2, 4, 8, 16, 16)
INPUT_SIZE = 96
HEAD_WIDTH = 32
#: Input channels up to which a convolution runs as one product over its nine stacked views
#: (the first layer's single channel: 3x faster so); wider ones run tap by tap, whose smaller
#: copies beat the stacked product (measured: 1.2-3.2x on every wider layer here).
IM2COL_MAX_CHANNELS = 4
#: Floats of one layer's activations in one tile (~32 MB; a tile is never narrower than the
#: 94 cells of its receptive-field halo).
BAND_FLOATS = 1 << 23

_STORAGES = {
    "FloatStorage": np.float32,
    "DoubleStorage": np.float64,
    "HalfStorage": np.float16,
}


#: Most dimensions a tensor of a state dict may have here.
MAX_DIMS = 8


def _int(v: Any) -> int:
    """``v`` if it is a plain int (not a bool); TypeError otherwise."""
    if isinstance(v, bool) or not isinstance(v, int):
        raise TypeError(f"expected an integer, got {type(v).__name__}")
    return v


class _Tensor:
    """What the unpickler rebuilds for a tensor: its storage, offset, shape and strides, each
    checked to be what torch writes (ints, at most MAX_DIMS dimensions, the storage a
    ``persistent_load`` result)."""

    def __init__(self, storage: Any, offset: Any, size: Any, stride: Any) -> None:
        if not (isinstance(storage, _Storage) and isinstance(size, tuple)):
            raise TypeError("not a tensor of a plain state dict")
        if not isinstance(stride, tuple) or len(size) != len(stride) or len(size) > MAX_DIMS:
            raise TypeError(f"a tensor of {len(size)} sizes and {len(stride)} strides")
        self.storage = storage
        self.offset = _int(offset)
        self.size = tuple(_int(n) for n in size)
        self.stride = tuple(_int(n) for n in stride)


class _Storage:
    """A storage a tensor refers to: its type, its key in the archive, its element count."""

    def __init__(self, kind: str, key: str, numel: int) -> None:
        self.kind, self.key, self.numel = kind, key, numel


def _rebuild_tensor_v2(storage, offset, size, stride, requires_grad=False, hooks=None, *_):
    return _Tensor(storage, offset, size, stride)


class _StateUnpickler(pickle.Unpickler):
    """Knows a state dict of plain tensors and nothing else (like weights-only loading)."""

    def find_class(self, module: str, name: str) -> Any:
        if (module, name) == ("collections", "OrderedDict"):
            return OrderedDict
        if (module, name) == ("torch._utils", "_rebuild_tensor_v2"):
            return _rebuild_tensor_v2
        if module == "torch" and name in _STORAGES:
            return name
        raise pickle.UnpicklingError(f"{module}.{name} is not part of a plain state dict")

    def persistent_load(self, pid: Any) -> Any:
        if not (isinstance(pid, tuple) and len(pid) == 5 and pid[0] == "storage"):
            raise pickle.UnpicklingError(f"unexpected persistent id {pid!r:.80}")
        _, kind, key, _location, numel = pid
        if not (isinstance(kind, str) and kind in _STORAGES and isinstance(key, str)):
            raise pickle.UnpicklingError(f"a storage of type {kind!r:.40}")
        return _Storage(kind, key, _int(numel))


#: What reading a damaged or hostile archive may raise besides the checks' own errors.
_READ_ERRORS = (
    pickle.UnpicklingError,
    EOFError,
    TypeError,
    ValueError,
    AttributeError,
    OverflowError,
    KeyError,
    IndexError,
    NotImplementedError,
    RuntimeError,
    OSError,
    zipfile.BadZipFile,
    zlib.error,
)


def read_state_dict(path: str | Path) -> dict[str, np.ndarray]:
    """{name: float32 array} of a ``torch.save``'d state dict, without torch; CheckpointError
    naming the file for anything that is not a plain state dict of float tensors, and for
    tensors holding more elements in all than the weights-size limit allows."""
    path = Path(path)
    check_weights_file(path)

    def bad(what: str) -> CheckpointError:
        return CheckpointError(f"{path}: {what}")

    try:
        return _read_state(path, bad)
    except CheckpointError:
        raise
    except MemoryError:
        raise bad("its tensors do not fit in memory") from None
    except _READ_ERRORS as e:
        text = str(e).splitlines()[0][:200] if str(e) else type(e).__name__
        raise bad(f"corrupt or not a plain state dict ({text})") from None


def _read_state(path: Path, bad) -> dict[str, np.ndarray]:
    with zipfile.ZipFile(path) as z:
        names = set(z.namelist())
        pkl = [n for n in names if n.endswith("/data.pkl") and n.count("/") == 1]
        if len(pkl) != 1:
            raise bad("not a torch zip archive (no <root>/data.pkl)")
        root = pkl[0].split("/")[0]
        order = f"{root}/byteorder"
        if order in names and z.read(order).strip() not in (b"little", b""):
            raise bad("stored big-endian; load it with torch")
        obj = _StateUnpickler(io.BytesIO(z.read(pkl[0]))).load()
        for wrapper in ("state_dict", "model_state_dict", "model"):  # as load_checkpoint
            if isinstance(obj, Mapping) and isinstance(obj.get(wrapper), Mapping):
                obj = obj[wrapper]
                break
        if not isinstance(obj, Mapping):
            raise bad(f"expected a state dict (name -> tensor), got {type(obj).__name__}")
        budget = MAX_WEIGHTS_BYTES // 4  # float32 elements in all, as the file-size limit
        storages: dict[str, np.ndarray] = {}
        out: dict[str, np.ndarray] = {}
        for k, t in obj.items():
            if not isinstance(k, str) or not isinstance(t, _Tensor):
                raise bad(f"entry {str(k)[:60]!r}: expected a tensor")
            st = t.storage
            count = math.prod(t.size)
            if min(t.size, default=1) < 0 or min(t.stride, default=0) < 0 or t.offset < 0:
                raise bad(f"tensor '{k}': negative size, stride or offset")
            budget -= count
            if budget < 0 or count > st.numel:
                raise bad(f"tensor '{k}': more elements than its storage or the limit allows")
            dtype = np.dtype(_STORAGES[st.kind]).newbyteorder("<")
            flat = storages.get(st.key)
            if flat is None:
                member = f"{root}/data/{st.key}"
                if member not in names:
                    raise bad(f"tensor '{k}': its storage {st.key!r:.40} is missing")
                raw = z.read(member)
                if len(raw) < st.numel * dtype.itemsize:
                    raise bad(f"tensor '{k}': its storage is truncated")
                flat = storages[st.key] = np.frombuffer(raw, dtype=dtype, count=st.numel)
            if flat.dtype != dtype or len(flat) != st.numel:
                raise bad(f"tensor '{k}': its storage is read as two different types")
            last = t.offset + sum((n - 1) * s for n, s in zip(t.size, t.stride, strict=True))
            if count and not last < st.numel:
                raise bad(f"tensor '{k}': reaches past its storage")
            arr = np.lib.stride_tricks.as_strided(
                flat[t.offset :] if count else flat[:0],
                shape=t.size,
                strides=tuple(s * dtype.itemsize for s in t.stride),
            )
            out[k.removeprefix("module.")] = np.array(arr, dtype=np.float32)
        return out


def _conv_keys(i: int) -> tuple[str, str]:
    return f"convs.{i}.weight", f"convs.{i}.bias"


class NumpyStudent:
    """The student network (:class:`~navstack.learning.models.StudentNet`) on numpy arrays."""

    model_type = "student"
    orientation_free = True
    input_size = INPUT_SIZE
    runtime = "numpy"

    def __init__(self, weights: Mapping[str, np.ndarray], source: str = "<weights>") -> None:
        w = {k: np.ascontiguousarray(v, dtype=np.float32) for k, v in weights.items()}

        def bad(what: str) -> CheckpointError:
            return CheckpointError(f"{source}: {what}")

        want: dict[str, tuple[int, ...]] = {}
        cin = 1
        for i in range(len(DILATIONS)):
            wk, bk = _conv_keys(i)
            if wk not in w or w[wk].ndim != 4:
                raise bad(f"tensor '{wk}' missing or not 4-D (a student has six 3 x 3 convs)")
            cout = int(w[wk].shape[0])
            want[wk], want[bk] = (cout, cin, 3, 3), (cout,)
            cin = cout
        want["head.weight"], want["head.bias"] = (HEAD_WIDTH, cin, 1, 1), (HEAD_WIDTH,)
        want["out.weight"], want["out.bias"] = (2, HEAD_WIDTH, 1, 1), (2,)
        for k in w:
            if k not in want:
                raise bad(f"unexpected tensor '{k}' for a student network")
        for k, shape in want.items():
            if k not in w:
                raise bad(f"tensor '{k}' missing (expected by a student network)")
            if w[k].shape != shape:
                raise bad(f"tensor '{k}' has shape {list(w[k].shape)}, expected {list(shape)}")
            if not np.isfinite(w[k]).all():
                raise bad(f"tensor '{k}' holds NaN or infinite values")
        # per convolution: its (cout, 9 cin) matrix (column ci * 9 + ky * 3 + kx), the nine
        # (cout, cin) matrices of its taps (ky, kx), bias, dilation
        self._convs = [
            (
                w[_conv_keys(i)[0]].reshape(w[_conv_keys(i)[0]].shape[0], -1),
                [
                    np.ascontiguousarray(w[_conv_keys(i)[0]][:, :, ky, kx])
                    for ky in range(3)
                    for kx in range(3)
                ],
                w[_conv_keys(i)[1]],
                d,
            )
            for i, d in enumerate(DILATIONS)
        ]
        self._head = (w["head.weight"][:, :, 0, 0], w["head.bias"])
        # the collision logit minus the free one: softmax's collision probability is its sigmoid
        ow, ob = w["out.weight"][:, :, 0, 0], w["out.bias"]
        self._out = (ow[1] - ow[0], float(ob[1] - ob[0]))
        self.widths = tuple(int(m.shape[0]) for m, _, _, _ in self._convs)
        self.fingerprint = _fingerprint(w)

    def probabilities(self, canvas: np.ndarray) -> np.ndarray:
        """(H, W) float32 input -> (H - 95, W - 95) float32 collision probabilities."""
        x = np.asarray(canvas, dtype=np.float32)
        if x.ndim != 2 or min(x.shape) < INPUT_SIZE:
            raise ValueError(f"NumpyStudent expects (H, W) input with H, W >= 96, got {x.shape}")
        x = x[1:, 1:]
        halo = 2 * sum(DILATIONS)
        rows_out, cols_out = x.shape[0] - halo, x.shape[1] - halo
        # square tiles whose activations (widest layer, halo included) fit BAND_FLOATS,
        # never thinner than the halo, so at most about half a tile's work is halo
        side = max(halo, math.isqrt(BAND_FLOATS // max(self.widths)) - halo)
        out = np.empty((rows_out, cols_out), dtype=np.float32)
        for r in range(0, rows_out, side):
            k = min(side, rows_out - r)
            for c in range(0, cols_out, side):
                m = min(side, cols_out - c)
                out[r : r + k, c : c + m] = self._band(x[r : r + k + halo, c : c + m + halo])
        return out

    def _band(self, x: np.ndarray) -> np.ndarray:
        a = x[None]
        for mat, taps, b, d in self._convs:
            c, h, w = a.shape
            ho, wo = h - 2 * d, w - 2 * d
            if c <= IM2COL_MAX_CHANNELS:  # one product over the nine stacked views
                cols = np.empty((c, 9, ho, wo), dtype=np.float32)
                for k in range(9):
                    ky, kx = divmod(k, 3)
                    cols[:, k] = a[:, ky * d : ky * d + ho, kx * d : kx * d + wo]
                y = mat @ cols.reshape(c * 9, ho * wo)
                y += b[:, None]
            else:  # tap by tap, in a ninth of the memory
                y = np.empty((b.shape[0], ho * wo), dtype=np.float32)
                y[:] = b[:, None]
                view = np.empty((c, ho, wo), dtype=np.float32)
                for k, tap in enumerate(taps):
                    ky, kx = divmod(k, 3)
                    view[:] = a[:, ky * d : ky * d + ho, kx * d : kx * d + wo]
                    y += tap @ view.reshape(c, ho * wo)
            np.maximum(y, 0.0, out=y)
            a = y.reshape(-1, ho, wo)
        c, h, w = a.shape
        hw, hb = self._head
        y = hw @ a.reshape(c, h * w)
        y += hb[:, None]
        np.maximum(y, 0.0, out=y)
        ow, ob = self._out
        logit = np.clip(ow @ y + np.float32(ob), -80.0, 80.0)  # exp stays finite in float32
        return (1.0 / (1.0 + np.exp(-logit))).astype(np.float32).reshape(h, w)


#: Seconds a process is taken to spend importing torch when it chooses between the runtimes
#: (about 1.5 s measured on the 2-core machine this was built on; a lower figure favours torch).
TORCH_START_S = 1.0


def pass_flops(net: NumpyStudent, rows: int, cols: int) -> int:
    """Multiply-add FLOPs of one pass over a (rows, cols) map at the network's resolution."""
    total, h, w = 0, rows + 2 * sum(DILATIONS), cols + 2 * sum(DILATIONS)
    cin = 1
    for (_mat, _taps, _, d), cout in zip(net._convs, net.widths, strict=True):
        h, w = h - 2 * d, w - 2 * d
        total += 2 * 9 * cin * cout * h * w
        cin = cout
    return total + 2 * rows * cols * (cin * HEAD_WIDTH + HEAD_WIDTH)


def matmul_rate() -> float:
    """FLOP/s of this machine's numpy float32 matrix product at the student's shapes, timed
    now (a few milliseconds): the probe behind :func:`faster_than_torch`."""
    import time

    rng = np.random.default_rng(0)
    a = rng.random((48, 48), dtype=np.float32)
    b = rng.random((48, 8192), dtype=np.float32)
    for _ in range(3):  # wake the BLAS threads: their first products are slow
        a @ b
    # the best of several (at least 8 products and 4 ms): a busy moment slows one, not all
    best, n, t_end = math.inf, 0, time.perf_counter() + 0.004
    while n < 8 or (time.perf_counter() < t_end and n < 64):
        t0 = time.perf_counter()
        a @ b
        best = min(best, time.perf_counter() - t0)
        n += 1
    return 2 * 48 * 48 * 8192 / max(best, 1e-9)


#: The pass's time over its FLOPs at the probed matmul rate (the taps' copies, the smaller
#: products of the first layers): 2.4 measured on a 100 x 100 map here.
PASS_OVERHEAD = 2.5


def faster_than_torch(
    net: NumpyStudent, rows: int, cols: int, *, torch_start_s: float | None = None
) -> bool:
    """Whether segmenting a (rows, cols) map (at the network's resolution) with numpy, at the
    rate a probe measures now, ends before a process that must import torch first would
    (torch's own pass taken as free)."""
    seconds = PASS_OVERHEAD * pass_flops(net, rows, cols) / matmul_rate()
    return seconds < (TORCH_START_S if torch_start_s is None else torch_start_s)


def _fingerprint(weights: Mapping[str, np.ndarray]) -> str:
    import hashlib

    h = hashlib.sha1(b"NumpyStudent")
    for name in sorted(weights):
        h.update(name.encode())
        h.update(np.ascontiguousarray(weights[name], dtype=np.float32).tobytes())
    return h.hexdigest()


def load(directory: str | Path) -> tuple[NumpyStudent, ModelConfig]:
    """(network, config) of a student checkpoint, read without torch; CheckpointError naming
    the file when it is not a student's or does not hold one."""
    config, w_path = read_checkpoint(directory)
    if config.model_type != "student":
        raise CheckpointError(
            f"{w_path.parent}: a {config.model_type} network needs torch; only a student "
            "runs with numpy"
        )
    return NumpyStudent(read_state_dict(w_path), str(w_path)), config


def segment_trinary(net: NumpyStudent, trinary: np.ndarray) -> np.ndarray:
    """(rows, cols) float32 collision probabilities of a trinary map at the network's
    resolution, NaN where it is unknown (as ``segment_window`` of the whole map)."""
    t = np.asarray(trinary, dtype=np.float32)
    if t.ndim != 2:
        raise ValueError(f"trinary map must be 2-D [rows, cols], got shape {t.shape}")
    from navstack.costmap import CellWindow

    unknown = unknown_cells(t)
    out = np.full(t.shape, np.nan, dtype=np.float32)
    rows, cols = np.nonzero((~unknown).any(axis=1))[0], np.nonzero((~unknown).any(axis=0))[0]
    if len(rows) == 0:
        return out
    # only the known cells' bounding box: its canvas reads the map around it as the whole
    # map's does, so its outputs are the same
    win = CellWindow(int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1)
    cv = lattice_canvas(padded_map(t), INPUT_SIZE, 0.0, win)
    out[win.slices] = net.probabilities(cv.values)[cv.out_u, cv.out_v]
    out[unknown] = np.nan
    return out


def segment_map(
    grid: OccupancyGrid, net: NumpyStudent, model_resolution: float = 0.05
) -> np.ndarray:
    """(rows, cols) float32 collision probabilities of an occupancy map on its own grid,
    as :func:`navstack.learning.segmentation.segment_map` gives them for the student."""
    probs = on_model_grid(grid, model_resolution, lambda work, _: segment_trinary(net, work))
    return probs.astype(np.float32, copy=False)


__all__ = [
    "NumpyStudent",
    "faster_than_torch",
    "load",
    "matmul_rate",
    "pass_flops",
    "read_state_dict",
    "segment_map",
    "segment_trinary",
]

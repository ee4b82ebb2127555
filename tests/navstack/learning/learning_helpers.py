"""Shared helpers of the learning tests: seeded networks and small trinary maps.

Imported by the test modules beside it (pytest puts this directory on sys.path)."""

from __future__ import annotations

import numpy as np
import torch

from navstack.grid import GridInfo
from navstack.learning.models import CollisionNet, build_model


def seeded_model(model_type: str, n: int, seed: int = 0, gain: float = 1.0) -> CollisionNet:
    """A network with He-normal weights (times ``gain``) drawn from a seeded numpy Generator,
    so tests never touch torch's global RNG."""
    rng = np.random.default_rng(seed)
    with torch.device("meta"):
        model = build_model(model_type, n)
    model = model.to_empty(device="cpu")
    state = {}
    for name, shape in ((k, v.shape) for k, v in model.state_dict().items()):
        if len(shape) > 1:
            fan_in = int(np.prod(shape[1:]))
            w = rng.normal(0.0, gain * np.sqrt(2.0 / fan_in), size=tuple(shape))
        else:
            w = rng.normal(0.0, 0.1, size=tuple(shape))
        state[name] = torch.from_numpy(w.astype(np.float32))
    model.load_state_dict(state)
    return model.eval()


def random_trinary(rows: int, cols: int, seed: int = 0) -> np.ndarray:
    """(rows, cols) float32 map of FREE 0 / UNKNOWN 0.5 / OCCUPIED 1 cells."""
    rng = np.random.default_rng(seed)
    return rng.choice([0.0, 0.5, 1.0], size=(rows, cols), p=[0.6, 0.15, 0.25]).astype(np.float32)


def room_trinary(rows: int = 40, cols: int = 37, seed: int = 0) -> np.ndarray:
    """(rows, cols) float32 free room with walls, two tables' worth of blocks, scattered legs
    and an unknown strip: edges like a real map's, unlike noise."""
    rng = np.random.default_rng(seed)
    t = np.zeros((rows, cols), dtype=np.float32)
    t[:3] = 0.5
    t[3, :] = 1.0
    t[:, -2:] = 1.0
    t[10:14, 5:20] = 1.0
    t[25:27, 20:35] = 1.0
    r = rng.integers(4, rows, size=30)
    c = rng.integers(0, cols, size=30)
    t[r, c] = 1.0
    return t


def offset_info(rows: int = 23, cols: int = 31) -> GridInfo:
    """A grid with a rotated, shifted origin."""
    return GridInfo(
        resolution=0.05, width=cols, height=rows, origin_x=-1.2, origin_y=2.3, origin_yaw=0.3
    )


def cell_poses(info: GridInfo, heading: float) -> np.ndarray:
    """(rows * cols, 3) world poses at every cell centre (row-major) with map-frame heading."""
    rows, cols = np.mgrid[0 : info.height, 0 : info.width]
    xy = info.cell_to_world(np.stack([rows.ravel(), cols.ravel()], axis=-1))
    return np.column_stack([xy, np.full(len(xy), heading + info.origin_yaw)])

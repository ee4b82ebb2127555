"""Per-cell lookups of world points: sample_grid and sample_grid_xy read the cells world_to_cell
names, on rotated and unrotated grids, on and off the grid, NaN and inf included."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from navstack.grid import GridInfo, sample_grid, sample_grid_xy


def _by_cells(values, info, xy, outside):
    """The definition: world_to_cell, in_bounds, ``outside`` elsewhere."""
    xy = np.asarray(xy, dtype=np.float64)
    rc = info.world_to_cell(xy.reshape(-1, 2))
    inside = info.in_bounds(rc)
    out = np.full(len(rc), outside, dtype=values.dtype)
    out[inside] = values[rc[inside, 0], rc[inside, 1]]
    return out.reshape(xy.shape[:-1])


@pytest.mark.parametrize("yaw", [0.0, 0.4])
def test_both_lookups_read_the_cells_world_to_cell_names(yaw):
    rng = np.random.default_rng(1)
    for i in range(300):
        h, w = (int(v) for v in rng.integers(0, 20, 2))
        info = GridInfo(0.05 if i % 2 else 0.037, w, h, float(rng.normal()), -0.3, yaw)
        values = rng.integers(0, 256, (h, w)).astype(np.uint8) if i % 2 else rng.random((h, w))
        outside = 254 if i % 2 else np.inf
        pts = rng.normal(0.3, 0.8, (3, int(rng.integers(1, 6)), 2))
        pts[0, 0, i % 2] = (np.nan, np.inf)[i % 3 == 0]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # NaN cast to a cell index
            expected = _by_cells(values, info, pts, outside)
            got = sample_grid(values, info, pts, outside)
            apart = sample_grid_xy(values, info, pts[..., 0], pts[..., 1], outside)
        for a in (got, apart):
            assert a.dtype == expected.dtype and a.shape == expected.shape
            np.testing.assert_array_equal(a, expected)


def test_points_all_on_the_grid_and_an_empty_grid():
    info = GridInfo(0.1, 4, 3, 0.0, 0.0, 0.0)
    values = np.arange(12, dtype=np.float32).reshape(3, 4)
    x, y = np.array([0.05, 0.35, 0.25]), np.array([0.05, 0.25, 0.15])
    np.testing.assert_array_equal(sample_grid_xy(values, info, x, y, -1.0), [0.0, 11.0, 6.0])
    empty = GridInfo(0.1, 0, 0, 0.0, 0.0, 0.0)
    out = sample_grid_xy(np.zeros((0, 0), np.uint8), empty, x, y, 254)
    np.testing.assert_array_equal(out, [254, 254, 254])

"""Whole-map segmentation: equal to the patch classifier, windows, resolution, precision."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from learning_helpers import (
    cell_poses,
    offset_info,
    random_trinary,
    room_trinary,
    seeded_model,
)

from navstack.costmap import CellWindow
from navstack.grid import GridInfo, OccupancyGrid
from navstack.learning.patches import extract_patches
from navstack.learning.resample import resample_trinary
from navstack.learning.segmentation import (
    classify_patches,
    influence_radius,
    orientation_angles,
    rotated_canvas,
    segment,
    segment_map,
    segment_orientations,
    segment_window,
)

N = 20


def _patch_probs(model, t: np.ndarray, info: GridInfo, heading: float) -> np.ndarray:
    """(rows, cols) patch-classifier probabilities at every cell centre with ``heading``."""
    patches = extract_patches(t, info, cell_poses(info, heading), model.input_size)
    return classify_patches(model, patches).reshape(info.shape)


def _lattice_poses(info: GridInfo, phi: float) -> tuple[np.ndarray, np.ndarray]:
    """World poses of the canvas lattice point nearest each cell centre at heading phi (the
    lattice anchored at cell [0, 0]'s centre), and their distance to the centre in cells."""
    rows, cols = np.mgrid[0 : info.height, 0 : info.width]
    c, s = math.cos(phi), math.sin(phi)
    u = np.rint(cols * c + rows * s)
    v = np.rint(-cols * s + rows * c)
    px, py = 0.5 + u * c - v * s, 0.5 + u * s + v * c  # map frame, cells
    offset = np.hypot(px - cols - 0.5, py - rows - 0.5)
    mx, my = px.ravel() * info.resolution, py.ravel() * info.resolution
    cy, sy = math.cos(info.origin_yaw), math.sin(info.origin_yaw)
    wx = info.origin_x + cy * mx - sy * my
    wy = info.origin_y + sy * mx + cy * my
    return np.column_stack([wx, wy, np.full(wx.size, phi + info.origin_yaw)]), offset


@pytest.mark.parametrize("model_type", ["dilated_fcn_lenet", "lenet"])
def test_segmentation_equals_the_patch_classifier_at_every_cell_at_right_angles(model_type):
    info = offset_info()  # 23 x 31, rotated and shifted origin
    t = random_trinary(*info.shape, seed=1)
    model = seeded_model(model_type, N, seed=2, gain=2.0)
    per = segment_orientations(model, t, orientations=4)
    for k, phi in enumerate(orientation_angles(4)):
        np.testing.assert_allclose(per[k], _patch_probs(model, t, info, phi), atol=1e-5, rtol=0)


def test_segmentation_at_45_degrees_equals_the_patch_classifier_at_the_nearest_lattice_pose():
    info = offset_info()
    t = random_trinary(*info.shape, seed=3)
    model = seeded_model("dilated_fcn_lenet", N, seed=4, gain=2.0)
    per = segment_orientations(model, t, orientations=8)
    for k in (1, 3, 5, 7):
        poses, _ = _lattice_poses(info, orientation_angles(8)[k])
        ref = classify_patches(model, extract_patches(t, info, poses, N)).reshape(info.shape)
        np.testing.assert_allclose(per[k], ref, atol=1e-5, rtol=0)


def test_nearest_lattice_pose_is_within_half_a_cell_diagonal_of_the_cell_centre():
    _, offset = _lattice_poses(GridInfo(resolution=0.05, width=60, height=50), math.pi / 4)
    assert offset.max() <= math.sqrt(0.5) + 1e-9


def test_segmentation_at_45_degrees_agrees_with_cell_centre_patches_within_tolerance():
    # Measured on this room map: 3.7 % of patch pixels differ; this He-initialised random
    # net differs by 0.035 on average, 0.24 at most (seeds 0-3: 0.03-0.05, 0.24-0.53).
    info = GridInfo(resolution=0.05, width=37, height=40)
    t = room_trinary(40, 37)
    model = seeded_model("dilated_fcn_lenet", N, seed=1)
    per = segment_orientations(model, t, orientations=8)
    diffs, pixels = [], []
    for k in (1, 3, 5, 7):
        phi = orientation_angles(8)[k]
        centre = extract_patches(t, info, cell_poses(info, phi), N)
        lattice = extract_patches(t, info, _lattice_poses(info, phi)[0], N)
        pixels.append(np.mean(centre != lattice))
        diffs.append(np.abs(per[k] - classify_patches(model, centre).reshape(info.shape)))
    d = np.stack(diffs)
    assert max(pixels) < 0.05
    assert d.mean() < 0.05
    assert d.max() < 0.3


def test_right_angle_canvases_are_the_flipped_map_rotated_by_np_rot90():
    t = random_trinary(9, 14, seed=5)
    c = N // 2
    for q, phi in enumerate(orientation_angles(4)):
        expected = np.pad(np.rot90(np.flipud(t), 3 - q), (c, c - 1), constant_values=0.5)
        np.testing.assert_array_equal(rotated_canvas(t, N, phi), expected)


def test_segment_is_the_max_over_orientations_with_unknown_cells_nan():
    t = random_trinary(21, 26, seed=6)
    model = seeded_model("dilated_fcn_lenet", N, seed=7, gain=2.0)
    out = segment(model, t)
    per = segment_orientations(model, t, orientations=8)
    unknown = t == 0.5
    assert out.dtype == np.float32 and out.shape == t.shape
    assert np.array_equal(np.isnan(out), unknown)
    np.testing.assert_array_equal(out[~unknown], per.max(axis=0)[~unknown])


def test_four_orientations_are_the_right_angles_of_eight():
    t = random_trinary(21, 26, seed=8)
    model = seeded_model("dilated_fcn_lenet", N, seed=9)
    eight = segment_orientations(model, t, orientations=8)
    four = segment_orientations(model, t, orientations=4)
    np.testing.assert_allclose(four, eight[::2], atol=1e-6, rtol=0)


@pytest.mark.parametrize(
    "window",
    [
        CellWindow(0, 7, 0, 9),
        CellWindow(8, 19, 11, 30),
        CellWindow(20, 26, 28, 33),
        CellWindow(13, 14, 2, 3),
        CellWindow(3, 25, 4, 20),
    ],
)
def test_segment_window_equals_the_full_segmentation_over_the_window(window):
    t = random_trinary(26, 33, seed=10)
    model = seeded_model("dilated_fcn_lenet", N, seed=11, gain=2.0)
    full = segment(model, t)
    part = segment_window(model, t, window)
    ref = full[window.slices]
    assert part.shape == window.shape
    assert np.array_equal(np.isnan(part), np.isnan(ref))
    np.testing.assert_allclose(part, ref, atol=1e-5, rtol=0)


def test_segment_window_of_none_is_the_whole_map():
    t = random_trinary(12, 15, seed=12)
    model = seeded_model("dilated_fcn_lenet", N, seed=13)
    whole = segment_window(model, t, None)
    np.testing.assert_array_equal(whole, segment_window(model, t, CellWindow(0, 12, 0, 15)))
    np.testing.assert_array_equal(whole, segment(model, t))


def test_a_windowed_canvas_is_the_whole_map_canvas_for_the_whole_map():
    t = random_trinary(9, 14, seed=5)
    for phi in orientation_angles(8):
        np.testing.assert_array_equal(
            rotated_canvas(t, N, phi, CellWindow(0, 9, 0, 14)), rotated_canvas(t, N, phi)
        )


@pytest.mark.parametrize(
    "window", [CellWindow(0, 0, 0, 5), CellWindow(0, 5, 3, 40), CellWindow(-1, 4, 0, 4)]
)
def test_a_window_outside_or_empty_is_a_value_error(window):
    model = seeded_model("dilated_fcn_lenet", N)
    with pytest.raises(ValueError, match="window"):
        segment_window(model, random_trinary(10, 10), window)


@pytest.mark.parametrize("window", [(2, 9, 4, 12), (slice(2, 9), slice(4, 12))])
def test_a_window_must_be_a_cell_window(window):
    model = seeded_model("dilated_fcn_lenet", N)
    with pytest.raises(TypeError, match="CellWindow"):
        segment_window(model, random_trinary(12, 15), window)
    with pytest.raises(TypeError, match="CellWindow"):
        rotated_canvas(random_trinary(12, 15), N, 0.0, window)


@pytest.mark.parametrize("orientations", [4, 8])
def test_a_map_change_moves_the_segmentation_only_within_the_influence_radius(orientations):
    t = random_trinary(45, 45, seed=14)
    model = seeded_model("dilated_fcn_lenet", N, seed=15, gain=2.0)
    before = segment_orientations(model, t, orientations=orientations).max(axis=0)
    t2 = t.copy()
    t2[22, 22] = 1.0 if t[22, 22] != 1.0 else 0.0
    after = segment_orientations(model, t2, orientations=orientations).max(axis=0)
    rows, cols = np.nonzero(np.abs(after - before) > 0)
    reach = np.maximum(np.abs(rows - 22), np.abs(cols - 22)).max()
    assert 0 < reach <= influence_radius(N, orientations)


@pytest.mark.parametrize("model_type", ["dilated_fcn_lenet", "fcn_lenet", "lenet"])
def test_tiling_a_canvas_does_not_change_the_result(model_type):
    t = random_trinary(13, 17, seed=16)
    model = seeded_model(model_type, N, seed=17, gain=2.0)
    whole = segment_orientations(model, t, orientations=8)
    tiled = segment_orientations(model, t, orientations=8, tile=8)
    np.testing.assert_allclose(tiled, whole, atol=1e-5, rtol=0)


def test_segment_map_at_the_model_resolution_equals_segment():
    info = GridInfo(resolution=0.05, width=24, height=19, origin_x=3.0)
    data = np.where(random_trinary(19, 24, seed=18) == 0.5, np.nan, random_trinary(19, 24, 18))
    grid = OccupancyGrid(info, data)
    model = seeded_model("dilated_fcn_lenet", N, seed=19)
    out = segment_map(grid, model, 0.05)
    assert out.info == info
    np.testing.assert_array_equal(out.data, segment(model, grid.trinary()))
    assert out.meta["model_type"] == "dilated_fcn_lenet" and out.meta["orientations"] == 8


def test_segment_map_resamples_a_coarser_map_to_the_model_resolution_and_back_by_max():
    info = GridInfo(resolution=0.10, width=13, height=11)
    t = random_trinary(11, 13, seed=20)
    grid = OccupancyGrid(info, np.where(t == 0.5, np.nan, t))
    model = seeded_model("dilated_fcn_lenet", N, seed=21, gain=2.0)
    out = segment_map(grid, model, 0.05)
    fine = segment_orientations(model, np.kron(t, np.ones((2, 2), np.float32))).max(axis=0)
    expected = fine.reshape(11, 2, 13, 2).max(axis=(1, 3))
    expected[t == 0.5] = np.nan
    assert out.info == info
    np.testing.assert_array_equal(out.data, expected)


def test_resampling_a_finer_map_takes_the_cell_under_each_new_centre():
    info = GridInfo(resolution=0.025, width=8, height=6)
    t = random_trinary(6, 8, seed=22)
    coarse, new = resample_trinary(t, info, 0.05)
    assert (new.width, new.height, new.resolution) == (4, 3, 0.05)
    np.testing.assert_array_equal(coarse, t[1::2, 1::2])


def test_segment_map_of_a_finer_map_gives_each_cell_the_model_cell_under_it():
    info = GridInfo(resolution=0.025, width=30, height=26)
    t = np.kron(random_trinary(13, 15, seed=24), np.ones((2, 2), np.float32))
    grid = OccupancyGrid(info, np.where(t == 0.5, np.nan, t))
    model = seeded_model("dilated_fcn_lenet", N, seed=25, gain=2.0)
    out = segment_map(grid, model, 0.05)
    coarse = segment_orientations(model, t[1::2, 1::2]).max(axis=0)
    expected = np.kron(coarse, np.ones((2, 2), np.float32))
    expected[t == 0.5] = np.nan
    np.testing.assert_array_equal(out.data, expected)


def test_bf16_autocast_is_close_to_fp32():
    t = room_trinary(30, 30)
    model = seeded_model("dilated_fcn_lenet", N, seed=23)
    a = segment(model, t)
    b = segment(model, t, dtype=torch.bfloat16)
    assert np.nanmax(np.abs(a - b)) < 0.05


def test_segment_keeps_the_model_in_training_mode_if_it_was():
    model = seeded_model("dilated_fcn_lenet", N).train()
    segment(model, random_trinary(10, 10))
    assert model.training


@pytest.mark.parametrize("orientations", [0, -8, 2.0, True])
def test_orientations_must_be_a_positive_int(orientations):
    model = seeded_model("dilated_fcn_lenet", N)
    with pytest.raises(ValueError, match="orientations"):
        segment(model, random_trinary(10, 10), orientations=orientations)


def _full_canvases(model, t, orientations=8, window=None):
    """The same segmentation computing every output of every canvas (no row bands)."""
    from navstack.learning import segmentation as seg
    from navstack.learning.patches import padded_map

    win = seg._check_window(window, t.shape)
    canvases = [
        seg._canvas(padded_map(t), model.input_size, float(phi), win)
        for phi in orientation_angles(orientations)
    ]
    run = seg._Runner(model, None, torch.float32)
    probs = seg._run_canvases(run, [c.values for c in canvases], tile=seg.DEFAULT_TILE)
    return np.stack([p[c.out_u, c.out_v] for p, c in zip(probs, canvases, strict=True)])


@pytest.mark.parametrize("window", [None, CellWindow(5, 31, 3, 40)])
def test_computing_only_the_needed_outputs_gives_the_full_canvases_result(window):
    t = room_trinary(44, 47, seed=21)
    model = seeded_model("dilated_fcn_lenet", N, seed=22, gain=2.0)
    banded = segment_orientations(model, t, orientations=8, window=window)
    np.testing.assert_allclose(banded, _full_canvases(model, t, 8, window), atol=1e-6, rtol=0)


def test_diagonal_canvases_compute_far_fewer_outputs_than_their_bounding_box():
    """At 45 degrees a square map's cells form a diamond in the canvas: the row bands cover
    it with under 80 % of the bounding box's outputs, every needed output inside a band."""
    from navstack.learning import segmentation as seg
    from navstack.learning.patches import padded_map

    n = 60
    t = random_trinary(100, 100, seed=23)
    cv = seg._canvas(padded_map(t), n, math.pi / 4, CellWindow(0, 100, 0, 100))
    tiles = seg._band_tiles((cv.out_u, cv.out_v), cv.values.shape[0], n, seg.DEFAULT_TILE)
    covered = np.zeros((cv.values.shape[0] - n + 1, cv.values.shape[1] - n + 1), bool)
    for rows, cols, kr, kq in tiles:
        assert rows.stop <= cv.values.shape[0] and cols.stop <= cv.values.shape[1]
        assert rows.stop - rows.start == kr + n - 1 and cols.stop - cols.start == kq + n - 1
        covered[rows.start : rows.start + kr, cols.start : cols.start + kq] = True
    assert covered[cv.out_u, cv.out_v].all()
    assert covered.sum() < 0.8 * covered.size


def test_known_only_skips_unknown_cells_and_keeps_the_known_ones():
    t = room_trinary(40, 37, seed=24)
    t[:, :9] = 0.5  # a band the laser never saw
    model = seeded_model("dilated_fcn_lenet", N, seed=25, gain=2.0)
    full = segment_orientations(model, t, orientations=8)
    known = segment_orientations(model, t, orientations=8, known_only=True)
    unknown = t == 0.5
    assert np.isnan(known[:, unknown]).all()
    np.testing.assert_allclose(known[:, ~unknown], full[:, ~unknown], atol=1e-6, rtol=0)
    np.testing.assert_allclose(segment(model, t), np.where(unknown, np.nan, full.max(0)), atol=1e-6)


@pytest.mark.parametrize("orientations", [8, 4, 3])
def test_segment_changed_keeps_every_heading_equal_to_a_full_pass(orientations):
    """Three changes in a row (one at the map's border, one turning cells unknown and
    back): after each, every heading's plane equals segment_orientations of the new map."""
    from navstack.learning.segmentation import segment_changed

    rng = np.random.default_rng(31)
    t = room_trinary(52, 47, seed=32)
    model = seeded_model("dilated_fcn_lenet", N, seed=33, gain=2.0)
    planes = segment_orientations(model, t, orientations=orientations, known_only=True)
    for win in (CellWindow(20, 26, 18, 23), CellWindow(0, 4, 40, 47), CellWindow(30, 33, 5, 12)):
        t = t.copy()
        t[win.slices] = rng.choice([0.0, 1.0, 0.5], size=win.shape).astype(np.float32)
        grown = segment_changed(model, t, win, planes)
        assert grown.row0 <= win.row0 and grown.row1 >= win.row1
        expected = segment_orientations(model, t, orientations=orientations, known_only=True)
        np.testing.assert_allclose(planes, expected, atol=1e-5, rtol=0)  # float order only


def test_segment_changed_touches_fewer_outputs_at_right_angles_than_the_grown_window():
    """At 0 degrees the recomputed outputs are the changed window grown by n - 1 (+1 for the
    resampling), not by the all-heading influence radius on every side."""
    from navstack.learning import segmentation as seg

    calls = []
    real = seg._run_canvases

    def spy(run, canvases, **kw):
        calls.append([len(u) for u, _ in kw["needed"]])
        return real(run, canvases, **kw)

    t = random_trinary(80, 80, seed=34)
    t[t == 0.5] = 0.0
    model = seeded_model("dilated_fcn_lenet", N, seed=35)
    planes = segment_orientations(model, t, orientations=8, known_only=True)
    win = CellWindow(38, 42, 38, 42)
    t[win.slices] = 1.0
    seg._run_canvases = spy
    try:
        grown = seg.segment_changed(model, t, win, planes)
    finally:
        seg._run_canvases = real
    (counts,) = calls
    assert counts[0] <= (4 + N + 1) ** 2 < grown.shape[0] * grown.shape[1]


@pytest.mark.parametrize("model_type", ["student"])
def test_segment_changed_with_other_networks_equals_a_full_pass(model_type):
    """The single-pass student (every heading one pass). (A stride-4 FCN's windowed
    segmentation differs from its full pass already: its pooling grid follows the canvas.)"""
    from navstack.learning.segmentation import segment_changed

    n = 96
    t = room_trinary(60, 58, seed=36)
    model = seeded_model(model_type, n, seed=37)
    planes = segment_orientations(model, t, orientations=8, known_only=True)
    win = CellWindow(27, 31, 25, 30)
    t = t.copy()
    t[win.slices] = 1.0 - t[win.slices]
    segment_changed(model, t, win, planes)
    expected = segment_orientations(model, t, orientations=8, known_only=True)
    np.testing.assert_allclose(planes, expected, atol=1e-5, rtol=0)

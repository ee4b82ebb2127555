"""Rotated patches: axis convention of DESIGN.md 3, unknown outside, vectorised chunks."""

from __future__ import annotations

import math

import numpy as np
import pytest
from learning_helpers import offset_info, random_trinary

from navstack.grid import UNKNOWN, GridInfo
from navstack.learning.patches import extract_patches

N = 20
C = N // 2
INFO = GridInfo(resolution=0.05, width=50, height=40, origin_x=1.0, origin_y=-2.0)


def _pose(info: GridInfo, row: int, col: int, theta: float) -> np.ndarray:
    x, y = info.cell_to_world(np.array([[row, col]]))[0]
    return np.array([[x, y, theta]])


def _single(row: int, col: int, info: GridInfo = INFO) -> np.ndarray:
    t = np.zeros(info.shape, dtype=np.float32)
    t[row, col] = 1.0
    return t


@pytest.mark.parametrize("theta", [0.0, 0.7, math.pi / 2, 2.5, -math.pi])
def test_patch_centre_is_the_cell_of_the_pose(theta):
    p = extract_patches(_single(20, 25), INFO, _pose(INFO, 20, 25, theta), N)[0]
    assert p[C, C] == 1.0
    assert p.sum() == 1.0


@pytest.mark.parametrize(
    ("theta", "cell"),
    [(0.0, (20, 31)), (math.pi / 2, (26, 25)), (math.pi, (20, 19)), (-math.pi / 2, (14, 25))],
)
def test_axis_minus_2_index_grows_forward_along_the_heading(theta, cell):
    p = extract_patches(_single(*cell), INFO, _pose(INFO, 20, 25, theta), N)[0]
    assert p[C + 6, C] == 1.0
    assert p.sum() == 1.0


@pytest.mark.parametrize(
    ("theta", "cell"),
    [(0.0, (26, 25)), (math.pi / 2, (20, 19)), (math.pi, (14, 25)), (-math.pi / 2, (20, 31))],
)
def test_axis_minus_1_index_grows_to_the_left_of_the_heading(theta, cell):
    p = extract_patches(_single(*cell), INFO, _pose(INFO, 20, 25, theta), N)[0]
    assert p[C, C + 6] == 1.0
    assert p.sum() == 1.0


def test_diagonal_heading_samples_the_nearest_cell_ahead():
    # 5 cells up and right is 5 * sqrt(2) = 7.07 cells ahead at 45 degrees
    p = extract_patches(_single(25, 30), INFO, _pose(INFO, 20, 25, math.pi / 4), N)[0]
    assert p[C + 7, C] == 1.0


def test_patch_at_heading_zero_is_the_transposed_map_window():
    t = random_trinary(*INFO.shape, seed=1)
    p = extract_patches(t, INFO, _pose(INFO, 20, 25, 0.0), N)[0]
    np.testing.assert_array_equal(p, t[20 - C : 20 + C, 25 - C : 25 + C].T)


def test_cells_off_the_map_read_unknown():
    t = np.zeros(INFO.shape, dtype=np.float32)
    p = extract_patches(t, INFO, _pose(INFO, 0, 0, 0.0), N)[0]
    assert np.all(p[:C, :] == UNKNOWN)  # behind the pose: x < 0
    assert np.all(p[:, :C] == UNKNOWN)  # right of it: y < 0
    assert np.all(p[C:, C:] == 0.0)


def test_a_pose_far_off_the_map_sees_only_unknown():
    t = np.zeros(INFO.shape, dtype=np.float32)
    poses = np.array([[1e12, -3e15, 0.3], [-50.0, 0.0, 0.0]])
    assert np.all(extract_patches(t, INFO, poses, N) == UNKNOWN)


def test_nan_cells_read_unknown():
    t = np.zeros(INFO.shape, dtype=np.float32)
    t[20, 25] = np.nan
    p = extract_patches(t, INFO, _pose(INFO, 20, 25, 1.0), N)[0]
    assert p[C, C] == UNKNOWN


def test_origin_yaw_turns_the_map_frame_under_the_world_heading():
    info = offset_info(40, 50)  # origin yaw 0.3 rad
    t = random_trinary(*info.shape, seed=2)
    world_heading = info.origin_yaw  # map-frame heading 0
    p = extract_patches(t, info, _pose(info, 20, 25, world_heading), N)[0]
    np.testing.assert_array_equal(p, t[20 - C : 20 + C, 25 - C : 25 + C].T)


def test_chunking_does_not_change_the_patches():
    rng = np.random.default_rng(3)
    t = random_trinary(*INFO.shape, seed=4)
    poses = np.column_stack(
        [rng.uniform(0.5, 3.8, 57), rng.uniform(-2.5, 0.3, 57), rng.uniform(-4, 4, 57)]
    )
    a = extract_patches(t, INFO, poses, N)
    b = extract_patches(t, INFO, poses, N, chunk_cells=3 * N * N)
    np.testing.assert_array_equal(a, b)


def test_patches_are_float32_n_by_n_and_empty_input_gives_no_patches():
    t = random_trinary(*INFO.shape)
    out = extract_patches(t, INFO, np.zeros((3, 3)), 24)
    assert out.shape == (3, 24, 24) and out.dtype == np.float32
    assert extract_patches(t, INFO, np.zeros((0, 3)), 24).shape == (0, 24, 24)


@pytest.mark.parametrize("poses", [np.zeros((4, 2)), np.array([[0.0, np.nan, 0.0]])])
def test_malformed_poses_are_a_value_error(poses):
    with pytest.raises(ValueError, match="poses"):
        extract_patches(np.zeros(INFO.shape, np.float32), INFO, poses, N)


def test_map_not_matching_the_grid_is_a_value_error():
    with pytest.raises(ValueError, match="grid shape"):
        extract_patches(np.zeros((3, 3), np.float32), INFO, np.zeros((1, 3)), N)

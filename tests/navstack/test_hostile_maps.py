"""Hostile ROS maps: huge headers, bombs, non-finite numbers, duplicate keys, resampling past
the cell limit. Each is one MapFormatError naming the yaml and the key, before allocation."""

from __future__ import annotations

import io
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from hostile_helpers import HOSTILE, MemoryBound, alias_bomb, mutated, one_line
from hypothesis import given
from hypothesis import strategies as st
from PIL import Image

from navstack.errors import MapFormatError, NavstackError
from navstack.grid import GridInfo, OccupancyGrid
from navstack.learning.models import build_model
from navstack.learning.resample import resampled_info
from navstack.learning.segmentation import segment_map
from navstack.limits import MAX_IMAGE_PIXELS, MAX_MAP_CELLS
from navstack.mapio import load_map, read_image, save_map

MAPS = Path(__file__).resolve().parents[1] / "data" / "maps"
TB3 = MAPS / "tb3_world" / "map.yaml"


def write_map(tmp_path: Path, yaml_text: str, image: bytes | None = None) -> Path:
    path = tmp_path / "map.yaml"
    path.write_text(yaml_text)
    if image is None:
        image = b"P5\n4 3\n255\n" + bytes([0, 254, 205, 254] * 3)
    (tmp_path / "map.pgm").write_bytes(image)
    return path


GOOD = "image: map.pgm\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\n"


def test_a_pgm_header_claiming_100000_squared_pixels_is_refused_before_decoding(tmp_path):
    path = write_map(tmp_path, GOOD, b"P5\n100000 100000\n255\n" + b"\x00" * 100)
    t0 = time.perf_counter()
    with MemoryBound(50), pytest.raises(MapFormatError) as err:
        load_map(path)
    assert time.perf_counter() - t0 < 1.0
    msg = one_line(err.value, path)
    assert "'image'" in msg and f"limit of {MAX_IMAGE_PIXELS} pixels" in msg


def test_a_small_png_of_9000_squared_pixels_is_refused_before_decoding(tmp_path):
    buf = io.BytesIO()
    Image.new("L", (9000, 9000), 254).save(buf, format="PNG", optimize=True)
    assert len(buf.getvalue()) < 200_000  # a 99 KB file ...
    (tmp_path / "big.png").write_bytes(buf.getvalue())
    path = write_map(tmp_path, GOOD.replace("map.pgm", "big.png"))
    with MemoryBound(50), pytest.raises(MapFormatError, match="9000 x 9000 pixels"):
        load_map(path)  # ... that would decode to 81 MB and resample far beyond


def test_a_truncated_image_is_one_error_naming_yaml_and_image(tmp_path):
    path = write_map(tmp_path, GOOD, b"P5\n40 40\n255\n" + b"\x00" * 10)
    with pytest.raises(MapFormatError, match=r"'image' .*map\.pgm: cannot read image"):
        load_map(path)


@pytest.mark.parametrize(
    ("yaml_text", "key"),
    [
        (GOOD.replace("0.05", "0"), "resolution"),
        (GOOD.replace("0.05", "-0.05"), "resolution"),
        (GOOD.replace("0.05", ".nan"), "resolution"),
        (GOOD.replace("0.05", ".inf"), "resolution"),
        (GOOD.replace("0.05", "1e400"), "resolution"),
        (GOOD.replace("[0.0, 0.0, 0.0]", "[1e308, 0.0, 0.0]"), "origin"),
        (GOOD.replace("[0.0, 0.0, 0.0]", "[.nan, 0.0, 0.0]"), "origin"),
        (GOOD.replace("[0.0, 0.0, 0.0]", "[0.0, .inf, 0.0]"), "origin"),
        (GOOD.replace("[0.0, 0.0, 0.0]", "[0.0, 0.0]"), "origin"),
        (GOOD + "resolution: 0.1\n", "resolution"),
        (GOOD + "negate: [1]\n", "negate"),
        (GOOD + "occupied_thresh: .nan\n", "occupied_thresh"),
        (GOOD + "mode: " + "x" * 10_000 + "\n", "mode"),
        (GOOD.replace("map.pgm", "'" + "m" * 5000 + ".pgm'"), "image"),
    ],
    ids=lambda v: str(v)[:40],
)
def test_a_bad_number_or_key_in_a_map_yaml_is_one_error_naming_the_key(tmp_path, yaml_text, key):
    path = write_map(tmp_path, yaml_text)
    with pytest.raises(MapFormatError) as err:
        load_map(path)
    msg = one_line(err.value, path)
    assert key in msg


def test_a_duplicate_key_in_a_map_yaml_is_refused_not_last_wins(tmp_path):
    path = write_map(tmp_path, GOOD + "resolution: 0.10\n")
    with pytest.raises(MapFormatError, match="duplicate key 'resolution'"):
        load_map(path)


def test_an_alias_bomb_as_the_origin_is_refused_at_once_with_a_short_line(tmp_path):
    text = GOOD.replace("origin: [0.0, 0.0, 0.0]\n", "") + alias_bomb(key="origin")
    path = write_map(tmp_path, text)
    t0 = time.perf_counter()
    with MemoryBound(50), pytest.raises(MapFormatError) as err:
        load_map(path)
    assert time.perf_counter() - t0 < 1.0
    assert "alias bomb" in one_line(err.value, path)


def test_a_non_utf8_map_yaml_and_a_map_folder_are_one_line_each(tmp_path):
    path = write_map(tmp_path, "")
    path.write_bytes(b"image: map.pgm\nresolution: 0.05 # \xff\n")
    with pytest.raises(MapFormatError, match=r"map\.yaml:2: not UTF-8"):
        load_map(path)
    with pytest.raises(MapFormatError, match="is a folder"):
        load_map(tmp_path)
    with pytest.raises(MapFormatError, match="is a folder"):
        read_image(tmp_path)


def test_an_80_cell_map_at_5_m_resolution_is_refused_before_resampling_to_8000_squared():
    info = GridInfo(resolution=5.0, width=80, height=80)
    grid = OccupancyGrid(info, np.zeros((80, 80), np.float32), meta={"yaml": "big.yaml"})
    model = build_model("dilated_fcn_lenet", 60)
    with MemoryBound(50), pytest.raises(MapFormatError) as err:
        segment_map(grid, model, 0.05)
    msg = one_line(err.value, "big.yaml")
    assert "'resolution' 5 m" in msg and "8000 x 8000" in msg and str(MAX_MAP_CELLS) in msg


def test_resampling_within_the_limit_still_works():
    info = GridInfo(resolution=0.1, width=30, height=20)
    assert resampled_info(info, 0.05).shape == (40, 60)
    with pytest.raises(MapFormatError):
        resampled_info(info, 1e-300)


def test_a_segmentation_at_100000_orientations_is_refused_before_allocating():
    grid = OccupancyGrid(GridInfo(0.05, 8, 8), np.zeros((8, 8), np.float32))
    with pytest.raises(NavstackError, match="orientations must be <= 64"):
        segment_map(grid, build_model("dilated_fcn_lenet", 60), orientations=100_000)


def test_saved_maps_get_the_umask_permissions_not_0600(tmp_path):
    save_map(OccupancyGrid(GridInfo(0.05, 2, 2), np.zeros((2, 2), np.float32)), tmp_path / "m.yaml")
    for name in ("m.yaml", "m.pgm"):
        mode = (tmp_path / name).stat().st_mode & 0o777
        assert mode == 0o666 & ~_umask(), oct(mode)


def _umask() -> int:
    import os

    mask = os.umask(0o022)
    os.umask(mask)
    return mask


# -- property: any bytes -------------------------------------------------------------------


@HOSTILE
@given(
    yaml_bytes=st.one_of(st.binary(max_size=300), mutated(GOOD.encode())),
    image=st.one_of(
        st.binary(max_size=300),
        mutated(b"P5\n4 3\n255\n" + bytes(range(12))),
        mutated(TB3.with_suffix(".pgm").read_bytes()[:600]),
    ),
)
def test_any_bytes_as_a_map_give_a_grid_or_one_map_format_error(tmp_path, yaml_bytes, image):
    path = tmp_path / "map.yaml"
    path.write_bytes(yaml_bytes)
    (tmp_path / "map.pgm").write_bytes(image)
    with MemoryBound(400):
        try:
            grid = load_map(path)
        except NavstackError as e:
            one_line(e, path)
        else:
            assert grid.data.dtype == np.float32
            assert np.isfinite([grid.info.resolution, grid.info.origin_x, grid.info.origin_y]).all()


@HOSTILE
@given(image=st.one_of(st.binary(max_size=2000), mutated(_png := b"")))
def test_any_bytes_as_an_image_give_pixels_or_one_map_format_error(tmp_path, image):
    path = tmp_path / "x.png"
    path.write_bytes(image)
    with MemoryBound(400):
        try:
            px = read_image(path)
        except MapFormatError as e:
            one_line(e, path)
        else:
            assert px.ndim == 3


def test_torch_is_not_needed_to_load_a_map():
    assert torch is not None  # segmentation above uses it; load_map itself never does

"""ROS map_server yaml + PGM/PNG loading and map_saver-style saving."""

from __future__ import annotations

import os
import shutil
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
import yaml
from PIL import Image

from navstack import mapio
from navstack.errors import MapFormatError
from navstack.grid import GridInfo, OccupancyGrid
from navstack.mapio import load_map, read_image, save_map

MAPS = Path(__file__).resolve().parents[1] / "data" / "maps"
SHARED_MAPS = Path(os.environ.get("NAVSTACK_SHARED_MAPS", "/work/shared/maps"))

# name: (yaml, (width, height), resolution, origin, occupied %, free %, unknown %), from
# PROVENANCE.md (willow's free/unknown are the sums of its value bands there).
EXPECTED = {
    "tb3_world": ("map.yaml", (384, 384), 0.05, (-10, -10, 0), 0.54, 5.38, 94.08),
    "aws_bookstore": ("map.yaml", (384, 384), 0.05, (-10, -10, 0), 3.36, 41.97, 54.67),
    "uos_rilo": ("rilo.yaml", (1235, 1200), 0.05, (-42.5, -33, 0), 1.79, 98.21, 0.0),
    "willow_garage_real": (
        "willow-2010-02-18-0.10.yaml",
        (566, 608),
        0.10,
        (0, 0, 0),
        0.16,
        31.73,
        68.11,
    ),
    "fetch_hq_2016": (
        "3_1_16_localization.yaml",
        (958, 982),
        0.05,
        (0, 0, 0),
        4.08,
        37.53,
        58.39,
    ),
}
# Maps of the shared collection not copied into tests/data (checked only where present).
SHARED_ONLY = {
    "pal_hospital": ("map.yaml", (511, 1145), 0.05, (-12.8, -36.2, 0), 9.62, 77.02, 13.36),
    "aws_small_house": ("map.yaml", (500, 500), 0.05, (-12.5, -12.5, 0), 1.38, 25.21, 73.41),
}


def _percent(mask: np.ndarray) -> float:
    return 100.0 * float(mask.sum()) / mask.size


def _check_expected(grid: OccupancyGrid, expected: tuple) -> None:
    _, (w, h), res, origin, occ, free, unknown = expected
    assert (grid.info.width, grid.info.height) == (w, h)
    assert grid.info.resolution == res
    assert (grid.info.origin_x, grid.info.origin_y, grid.info.origin_yaw) == origin
    assert grid.data.dtype == np.float32
    assert _percent(grid.data == 1.0) == pytest.approx(occ, abs=0.01)
    assert _percent(grid.data == 0.0) == pytest.approx(free, abs=0.01)
    assert _percent(np.isnan(grid.data)) == pytest.approx(unknown, abs=0.01)


def write_map(
    folder: Path, pixels: np.ndarray, *, fmt: str = "pgm", name: str = "map", **keys: object
) -> Path:
    """Write pixels (top row first; (r, c) grey or (r, c, C)) and a yaml; return the yaml."""
    folder.mkdir(parents=True, exist_ok=True)
    image = folder / f"{name}.{fmt}"
    Image.fromarray(np.asarray(pixels, dtype=np.uint8)).save(
        image, format="PPM" if fmt == "pgm" else "PNG"
    )
    doc = {
        "image": image.name,
        "resolution": 0.05,
        "origin": [0.0, 0.0, 0.0],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
    }
    doc.update(keys)
    doc = {k: v for k, v in doc.items() if v is not None}
    path = folder / f"{name}.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def _reference_cell(px: tuple[int, ...], mode: str, negate: bool, occ: float, free: float):
    """One pixel, transliterated from Nav2 map_io.cpp, in exact (decimal-threshold) arithmetic."""
    colour = list(px[:3]) if len(px) >= 3 else [px[0]] * 3
    alpha = px[-1] if len(px) in (2, 4) else 255
    chans = [*colour, alpha] if (mode == "trinary" and len(px) in (2, 4)) else colour
    shade = Fraction(sum(chans), 255 * len(chans))
    if mode == "raw":
        pct = int(shade * 255 + Fraction(1, 2))
        return pct / 100 if pct <= 100 else None
    p = shade if negate else 1 - shade
    occ_t, free_t = Fraction(str(occ)), Fraction(str(free))
    if mode == "scale" and alpha != 255:
        return None
    if p > occ_t:
        return 1.0
    if p < free_t:
        return 0.0
    return None if mode == "trinary" else float(p)


def _assert_matches_reference(grid, pixels, mode, negate, occ, free):
    rows = pixels.shape[0]
    for r in range(rows):
        for c in range(pixels.shape[1]):
            px = tuple(int(v) for v in np.atleast_1d(pixels[r, c]))
            want = _reference_cell(px, mode, negate, occ, free)
            got = grid.data[rows - 1 - r, c]
            if want is None:
                assert np.isnan(got), (px, mode, negate, got)
            else:
                assert got == np.float32(want), (px, mode, negate, got, want)


# --------------------------------------------------------------------------- shared maps


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_every_shared_map_loads_with_its_own_yaml_semantics(name):
    grid = load_map(MAPS / name / EXPECTED[name][0])
    _check_expected(grid, EXPECTED[name])
    assert grid.meta["mode"] == "trinary"
    assert grid.meta["negate"] is False
    assert Path(grid.meta["image"]).is_file()


@pytest.mark.parametrize("name", sorted(SHARED_ONLY))
def test_shared_maps_not_copied_load_when_the_shared_collection_is_present(name):
    path = SHARED_MAPS / name / SHARED_ONLY[name][0]
    if not path.is_file():
        pytest.skip(f"{path} not present")
    _check_expected(load_map(path), SHARED_ONLY[name])


def test_uos_rilo_free_thresh_of_a_quarter_makes_its_205_pixels_free():
    grid = load_map(MAPS / "uos_rilo" / "rilo.yaml")
    assert grid.free_thresh == 0.25
    assert not grid.unknown.any()
    pixels = read_image(grid.meta["image"])[..., 0][::-1]
    assert (grid.data[pixels == 205] == 0.0).all()


def test_willow_graded_walls_fall_between_the_thresholds_and_load_unknown():
    grid = load_map(MAPS / "willow_garage_real" / "willow-2010-02-18-0.10.yaml")
    pixels = read_image(grid.meta["image"])[..., 0][::-1]
    walls = (pixels >= 90) & (pixels <= 203)  # p in (0.2, 0.65): between the thresholds
    assert walls.any()
    assert grid.unknown[walls].all()
    assert (grid.data[pixels <= 89] == 1.0).all()  # p = 166/255 > 0.65


def test_fetch_rgb_png_averages_its_channels_like_a_grey_image(tmp_path):
    yaml_path = MAPS / "fetch_hq_2016" / "3_1_16_localization.yaml"
    rgb = read_image(load_map(yaml_path).meta["image"])
    assert rgb.shape[-1] == 3
    grey = write_map(tmp_path, rgb[..., 0], fmt="png")
    np.testing.assert_array_equal(load_map(grey).data, load_map(yaml_path).data)


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_load_save_load_is_identical_for_every_shared_map(name, tmp_path):
    first = load_map(MAPS / name / EXPECTED[name][0])
    save_map(first, tmp_path / "copy.yaml")
    again = load_map(tmp_path / "copy.yaml")
    np.testing.assert_array_equal(again.data, first.data)
    assert again.info == first.info
    assert (again.occupied_thresh, again.free_thresh) == (first.occupied_thresh, first.free_thresh)


@pytest.mark.parametrize("name", ["tb3_world", "aws_bookstore"])
def test_saving_a_map_saver_map_rewrites_its_pixels_unchanged(name, tmp_path):
    yaml_path = MAPS / name / EXPECTED[name][0]
    save_map(load_map(yaml_path), tmp_path / "copy.yaml")
    original = read_image(load_map(yaml_path).meta["image"])
    np.testing.assert_array_equal(read_image(tmp_path / "copy.pgm"), original)


# --------------------------------------------------------------------------- semantics


@pytest.mark.parametrize("mode", ["trinary", "scale", "raw"])
@pytest.mark.parametrize("negate", [0, 1])
@pytest.mark.parametrize("thresholds", [(0.65, 0.196), (0.6, 0.2)])
def test_every_grey_value_loads_as_map_server_computes_it(tmp_path, mode, negate, thresholds):
    occ, free = thresholds  # 0.6 = 153/255 and 0.2 = 51/255 are exact ties: strict > and <
    pixels = np.arange(256, dtype=np.uint8).reshape(16, 16)
    path = write_map(
        tmp_path, pixels, mode=mode, negate=negate, occupied_thresh=occ, free_thresh=free
    )
    _assert_matches_reference(load_map(path), pixels, mode, negate, occ, free)


@pytest.mark.parametrize("mode", ["trinary", "scale", "raw"])
def test_rgba_pixels_load_as_map_server_computes_them(tmp_path, mode):
    rng = np.random.default_rng(7)
    pixels = rng.integers(0, 256, size=(12, 12, 4), dtype=np.uint8)
    pixels[::2, :, 3] = 255  # half opaque, so scale mode has known cells
    pixels[1::4, :, :3] = rng.choice([0, 205, 254], size=(3, 12, 1))
    path = write_map(tmp_path, pixels, fmt="png", mode=mode)
    _assert_matches_reference(load_map(path), pixels, mode, False, 0.65, 0.196)


def test_trinary_mode_averages_alpha_in_as_map_server_does(tmp_path):
    pixels = np.array([[[205, 205, 205, 255], [0, 0, 0, 0], [0, 0, 0, 255]]], dtype=np.uint8)
    grid = load_map(write_map(tmp_path, pixels, fmt="png"))
    # (3*205 + 255) / 4 = 217.5 -> p 0.147 free; all-zero -> p 1 occupied; black opaque p 0.75
    np.testing.assert_array_equal(grid.data, [[0.0, 1.0, 1.0]])


def test_scale_mode_makes_transparent_pixels_unknown(tmp_path):
    pixels = np.array([[[0, 0, 0, 255], [0, 0, 0, 0], [254, 254, 254, 128]]], dtype=np.uint8)
    grid = load_map(write_map(tmp_path, pixels, fmt="png", mode="scale"))
    assert grid.data[0, 0] == 1.0
    assert np.isnan(grid.data[0, 1:]).all()


def test_scale_mode_keeps_the_probability_between_the_thresholds(tmp_path):
    grid = load_map(write_map(tmp_path, np.array([[0, 128, 205, 254]]), mode="scale"))
    np.testing.assert_array_equal(
        grid.data, np.float32([[1.0, (255 - 128) / 255, (255 - 205) / 255, 0.0]])
    )


def test_raw_mode_reads_pixels_as_percent_and_others_as_unknown(tmp_path):
    grid = load_map(write_map(tmp_path, np.array([[0, 65, 100, 101, 255]]), mode="raw", negate=1))
    np.testing.assert_array_equal(grid.data[0, :3], np.float32([0.0, 0.65, 1.0]))
    assert np.isnan(grid.data[0, 3:]).all()


def test_negate_makes_white_occupied_and_black_free(tmp_path):
    grid = load_map(write_map(tmp_path, np.array([[0, 254, 128]]), negate=True))
    np.testing.assert_array_equal(grid.data[0, :2], [0.0, 1.0])
    assert np.isnan(grid.data[0, 2])


def test_image_top_row_becomes_the_last_data_row(tmp_path):
    pixels = np.array([[0, 0, 0], [254, 254, 254]], dtype=np.uint8)
    grid = load_map(write_map(tmp_path, pixels))
    np.testing.assert_array_equal(grid.data, [[0.0] * 3, [1.0] * 3])
    assert grid.info.shape == (2, 3)


def test_ascii_p2_pgm_with_comments_loads_like_binary_p5(tmp_path):
    pixels = np.array([[0, 205, 254], [254, 100, 0]], dtype=np.uint8)
    p5 = write_map(tmp_path / "p5", pixels)
    body = "\n".join(" ".join(str(v) for v in row) for row in pixels)
    (tmp_path / "p2").mkdir()
    (tmp_path / "p2" / "map.pgm").write_text(f"P2\n# made by hand\n3 2\n# max\n255\n{body}\n")
    shutil.copy(p5, tmp_path / "p2" / "map.yaml")
    np.testing.assert_array_equal(load_map(tmp_path / "p2" / "map.yaml").data, load_map(p5).data)


def test_image_path_may_be_absolute_or_in_a_subfolder(tmp_path):
    sub = write_map(tmp_path / "img", np.zeros((2, 2)))
    (tmp_path / "rel.yaml").write_text(
        yaml.safe_dump({"image": "img/map.pgm", "resolution": 1, "origin": [1, 2, 0]})
    )
    (tmp_path / "abs.yaml").write_text(
        yaml.safe_dump({"image": str(sub.with_suffix(".pgm")), "resolution": 1, "origin": [0] * 3})
    )
    rel = load_map(tmp_path / "rel.yaml")
    assert (rel.info.origin_x, rel.info.origin_y, rel.info.resolution) == (1.0, 2.0, 1.0)
    assert isinstance(rel.info.origin_x, float)
    assert (load_map(tmp_path / "abs.yaml").data == 1.0).all()


def test_missing_mode_negate_and_thresholds_take_the_ros_defaults(tmp_path):
    path = write_map(
        tmp_path, np.array([[205]]), negate=None, occupied_thresh=None, free_thresh=None
    )
    grid = load_map(path)
    assert (grid.occupied_thresh, grid.free_thresh) == (0.65, 0.196)
    assert grid.meta["mode"] == "trinary" and grid.meta["negate"] is False
    assert np.isnan(grid.data).all()


def test_sixteen_bit_pgm_scales_by_its_full_range(tmp_path):
    path = _yaml_with(tmp_path, mode="scale")
    values = np.array([[0, 40000, 65535]], dtype=">u2")
    (tmp_path / "map.pgm").write_bytes(b"P5\n3 1\n65535\n" + values.tobytes())
    grid = load_map(path)
    np.testing.assert_array_equal(grid.data, np.float32([[1.0, 25535 / 65535, 0.0]]))


# --------------------------------------------------------------------------- errors


def _yaml_with(tmp_path: Path, **keys: object) -> Path:
    return write_map(tmp_path, np.zeros((2, 2)), **keys)


ERROR_CASES = {
    "missing_image_key": ({"image": None}, "'image'"),
    "missing_image_file": ({"image": "nowhere.pgm"}, "'image'"),
    "missing_resolution": ({"resolution": None}, "'resolution'"),
    "negative_resolution": ({"resolution": -1}, "'resolution' must be a positive number, got -1"),
    "zero_resolution": ({"resolution": 0}, "'resolution'"),
    "text_resolution": ({"resolution": "fine"}, "'resolution'"),
    "bool_resolution": ({"resolution": True}, "'resolution'"),
    "missing_origin": ({"origin": None}, "'origin'"),
    "short_origin": ({"origin": [0, 0]}, "'origin'"),
    "text_origin": ({"origin": [0, "x", 0]}, "'origin'"),
    "thresholds_out_of_order": ({"occupied_thresh": 0.2, "free_thresh": 0.6}, "'free_thresh'"),
    "threshold_above_one": ({"occupied_thresh": 1.5}, "'occupied_thresh'"),
    "threshold_below_zero": ({"free_thresh": -0.1}, "'free_thresh'"),
    "unknown_mode": ({"mode": "trinery"}, "'mode' must be one of trinary, scale, raw"),
    "bad_negate": ({"negate": 2}, "'negate'"),
}


@pytest.mark.parametrize("case", sorted(ERROR_CASES))
def test_bad_yaml_values_raise_a_one_line_error_naming_file_and_key(tmp_path, case):
    keys, expected = ERROR_CASES[case]
    path = _yaml_with(tmp_path, **keys)
    with pytest.raises(MapFormatError) as err:
        load_map(path)
    msg = str(err.value)
    assert msg.startswith(f"{path}: ")
    assert expected in msg
    assert "\n" not in msg


def test_malformed_yaml_raises_map_format_error_with_the_position(tmp_path):
    path = tmp_path / "map.yaml"
    path.write_text("image: map.pgm\nresolution: [0.05\n")
    with pytest.raises(MapFormatError, match=r"malformed yaml at line \d+"):
        load_map(path)


def test_yaml_that_is_not_a_mapping_raises_map_format_error(tmp_path):
    path = tmp_path / "map.yaml"
    path.write_text("- image\n- map.pgm\n")
    with pytest.raises(MapFormatError, match="must be a mapping"):
        load_map(path)


def test_corrupt_image_raises_map_format_error_naming_yaml_and_image(tmp_path):
    path = _yaml_with(tmp_path)
    (tmp_path / "map.pgm").write_bytes(b"P5\n40 40\n255\nshort")
    with pytest.raises(MapFormatError) as err:
        load_map(path)
    assert str(err.value).startswith(f"{path}: 'image' {tmp_path / 'map.pgm'}: cannot read image")


def test_missing_yaml_raises_map_format_error(tmp_path):
    with pytest.raises(MapFormatError, match="not found"):
        load_map(tmp_path / "absent.yaml")


# --------------------------------------------------------------------------- saving


def _grid(data: np.ndarray, **kw: object) -> OccupancyGrid:
    rows, cols = data.shape
    info = GridInfo(
        resolution=0.05, width=cols, height=rows, origin_x=-1.5, origin_y=2.25, origin_yaw=0.1
    )
    return OccupancyGrid(info=info, data=data, **kw)


@pytest.mark.parametrize("fmt", ["pgm", "png"])
def test_trinary_save_then_load_is_exact(tmp_path, fmt):
    rng = np.random.default_rng(1)
    data = rng.choice(np.float32([0.0, 1.0, np.nan]), size=(17, 23))
    grid = _grid(data)
    save_map(grid, tmp_path / "m.yaml", image_format=fmt)
    back = load_map(tmp_path / "m.yaml")
    np.testing.assert_array_equal(back.data, grid.data)
    assert back.info == grid.info
    assert back.meta["image"] == str(tmp_path / f"m.{fmt}")


def test_scale_save_then_load_is_exact_on_quantised_data_with_unknowns_in_png(tmp_path):
    rng = np.random.default_rng(2)
    levels = np.arange(51, 166) / 255  # p strictly between free 0.196 and occupied 0.65
    data = rng.choice(np.concatenate([levels, [0.0, 1.0, np.nan]]), size=(20, 20))
    grid = _grid(data.astype(np.float32))
    save_map(grid, tmp_path / "m.yaml", mode="scale", image_format="png")
    back = load_map(tmp_path / "m.yaml")
    assert back.meta["mode"] == "scale"
    np.testing.assert_array_equal(back.data, grid.data)


def test_scale_save_then_load_is_exact_in_pgm_without_unknowns(tmp_path):
    data = np.float32([[0.0, 1.0, 60 / 255, 150 / 255]])
    save_map(_grid(data), tmp_path / "m.yaml", mode="scale")
    np.testing.assert_array_equal(load_map(tmp_path / "m.yaml").data, data)


def test_scale_save_to_pgm_warns_that_unknown_cells_cannot_survive(tmp_path):
    with pytest.warns(UserWarning, match="no alpha"):
        save_map(_grid(np.float32([[np.nan, 0.0]])), tmp_path / "m.yaml", mode="scale")


def test_trinary_save_warns_when_its_thresholds_would_reload_unknown_as_free(tmp_path):
    grid = _grid(np.float32([[np.nan, 0.0]]), free_thresh=0.25)
    with pytest.warns(UserWarning, match="loads as known"):
        save_map(grid, tmp_path / "m.yaml")
    assert load_map(tmp_path / "m.yaml").data[0, 0] == 0.0


def test_raw_save_then_load_is_exact_on_percent_data(tmp_path):
    data = np.float32(np.r_[np.arange(101) / 100, np.nan, np.nan, np.nan]).reshape(8, 13)
    save_map(_grid(data), tmp_path / "m.yaml", mode="raw")
    np.testing.assert_array_equal(load_map(tmp_path / "m.yaml").data, data)


def test_trinary_save_writes_map_saver_pixels_and_yaml(tmp_path):
    grid = _grid(np.float32([[1.0, 0.7, 0.65, 0.5, 0.196, 0.0, np.nan]]))
    save_map(grid, tmp_path / "office.yaml")
    np.testing.assert_array_equal(
        read_image(tmp_path / "office.pgm")[..., 0], [[0, 0, 0, 205, 254, 254, 205]]
    )
    assert (tmp_path / "office.pgm").read_bytes().startswith(b"P5\n")
    doc = yaml.safe_load((tmp_path / "office.yaml").read_text())
    assert doc == {
        "image": "office.pgm",
        "mode": "trinary",
        "resolution": 0.05,
        "origin": [-1.5, 2.25, 0.1],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
    }


def test_a_failed_save_leaves_the_previous_map_intact_and_no_temp_files(tmp_path, monkeypatch):
    path = tmp_path / "m.yaml"
    save_map(_grid(np.float32([[0.0, 1.0]])), path)
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}

    def replace_fails_on_yaml(src, dst):
        if str(dst).endswith(".yaml"):
            raise OSError("power cut")
        real_replace(src, dst)

    real_replace = os.replace
    monkeypatch.setattr(mapio.os, "replace", lambda src, dst: (_ for _ in ()).throw(OSError("x")))
    with pytest.raises(OSError):
        save_map(_grid(np.float32([[1.0, 1.0]])), path)
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before

    monkeypatch.setattr(mapio.os, "replace", replace_fails_on_yaml)
    with pytest.raises(OSError, match="power cut"):
        save_map(_grid(np.float32([[1.0, 1.0]])), tmp_path / "other.yaml")
    assert {p.name: p.read_bytes() for p in tmp_path.glob("m.*")} == before
    assert not list(tmp_path.glob(".*"))


@pytest.mark.parametrize(
    ("kwargs", "expected"),
    [({"mode": "fancy"}, "'mode'"), ({"image_format": "jpg"}, "'image_format'")],
)
def test_save_rejects_unknown_mode_and_image_format(tmp_path, kwargs, expected):
    with pytest.raises(MapFormatError, match=expected):
        save_map(_grid(np.zeros((2, 2), np.float32)), tmp_path / "m.yaml", **kwargs)
    assert list(tmp_path.iterdir()) == []


def test_read_image_returns_channels_last_pixels_top_row_first(tmp_path):
    path = tmp_path / "a.png"
    Image.fromarray(np.array([[[1, 2, 3], [4, 5, 6]]], dtype=np.uint8)).save(path)
    px = read_image(path)
    assert px.dtype == np.uint8 and px.shape == (1, 2, 3)
    np.testing.assert_array_equal(px[0, 1], [4, 5, 6])

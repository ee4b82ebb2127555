"""The command line against hostile input: one line and exit status 2, inputs never
overwritten, pictures that honour the map's yaw."""

from __future__ import annotations

import math

import matplotlib.pyplot as plt
import numpy as np
import pytest

from navstack import cli
from navstack.grid import GridInfo, OccupancyGrid
from navstack.mapio import save_map


@pytest.fixture
def small_map(tmp_path):
    data = np.zeros((24, 30), np.float32)
    data[10:14, 10:20] = 1.0
    save_map(OccupancyGrid(GridInfo(0.05, 30, 24), data), tmp_path / "map.yaml")
    return tmp_path / "map.yaml"


@pytest.mark.parametrize("out", ["map.yaml", "map", "map.yml"])
def test_segment_refuses_an_out_that_would_overwrite_its_input_map(small_map, capsys, out):
    before = small_map.read_bytes(), small_map.with_suffix(".pgm").read_bytes()
    target = small_map.parent / out
    if out == "map.yml":  # the image of the output is the input's image
        save_map(OccupancyGrid(GridInfo(0.05, 2, 2), np.zeros((2, 2))), small_map.parent / "m.yaml")
        small_map = small_map.parent / "m.yaml"
        target = small_map.parent / "m.yml"
        before = small_map.read_bytes(), small_map.with_suffix(".pgm").read_bytes()
    rc = cli.main(["segment", str(small_map), "--out", str(target)])
    err = capsys.readouterr().err
    if out == "map.yml":
        assert rc == 0  # m.yml writes m.png, m.npy, m.heatmap.png: m.yaml and m.pgm stay
    else:
        assert rc == 2 and err.count("\n") == 1 and "would overwrite the input map" in err
    assert (small_map.read_bytes(), small_map.with_suffix(".pgm").read_bytes()) == before


def test_segment_refuses_100000_orientations_in_one_line(small_map, tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_:
        cli.main(
            [
                "segment",
                str(small_map),
                "--out",
                str(tmp_path / "o.yaml"),
                "--orientations",
                "100000",
            ]
        )
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "must be at most 64" in err


@pytest.mark.parametrize("yaw", [0.0, math.pi / 2, math.pi])
def test_the_heatmap_is_drawn_in_the_world_frame_of_a_rotated_origin(tmp_path, monkeypatch, yaw):
    info = GridInfo(0.1, 40, 10, origin_x=2.0, origin_y=-1.0, origin_yaw=yaw)
    grid = OccupancyGrid(info, np.zeros(info.shape, np.float32))
    figs = []
    real_close = plt.close
    monkeypatch.setattr(plt, "close", lambda fig: figs.append(fig))
    cli._heatmap(grid, np.zeros(info.shape, np.float32), tmp_path / "h.png")
    ax = figs[0].axes[0]
    corners = info.cell_to_world(np.array([[-0.5, -0.5], [9.5, 39.5], [-0.5, 39.5], [9.5, -0.5]]))
    np.testing.assert_allclose(ax.get_xlim(), (corners[:, 0].min(), corners[:, 0].max()), atol=1e-9)
    np.testing.assert_allclose(ax.get_ylim(), (corners[:, 1].min(), corners[:, 1].max()), atol=1e-9)
    # the map's far corner (cell [0, 39], x = 4 m along the map) lands where the yaw puts it
    im = ax.images[0]
    far = im.get_transform().transform([[2.0 + 4.0, -1.0]])
    want = ax.transData.transform([[2.0 + 4.0 * math.cos(yaw), -1.0 + 4.0 * math.sin(yaw)]])
    np.testing.assert_allclose(far, want, atol=1e-6)
    real_close(figs[0])


def test_a_usage_error_is_one_line(capsys):
    with pytest.raises(SystemExit) as exit_:
        cli.main(["run"])
    assert exit_.value.code == 2
    assert capsys.readouterr().err.count("\n") == 1

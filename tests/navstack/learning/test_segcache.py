"""Segmentation cache: in memory across layers, on disk beside the map, never wrong."""

from __future__ import annotations

import logging
import math
from pathlib import Path

import numpy as np
import pytest
import torch

import navstack.learning.segmentation as segmentation
from navstack.cli import main
from navstack.grid import GridInfo, OccupancyGrid
from navstack.layers.learned import LearnedLayer, LearnedParams
from navstack.learning import segcache
from navstack.learning.checkpoint import ModelConfig, save_checkpoint
from navstack.learning.models import build_model
from navstack.learning.segmentation import segment_map
from navstack.mapio import load_map, save_map

N = 20


def _model(seed: int = 0):
    torch_gen = torch.Generator().manual_seed(seed)
    model = build_model("dilated_fcn_lenet", N)
    with torch.no_grad():
        for p in model.parameters():
            scale = math.sqrt(2.0 / max(1, int(np.prod(p.shape[1:])))) if p.dim() > 1 else 0.1
            p.copy_(torch.randn(p.shape, generator=torch_gen) * scale)
    return model.eval()


@pytest.fixture
def map_file(tmp_path: Path) -> Path:
    rng = np.random.default_rng(3)
    data = rng.choice(np.array([0.0, 1.0, np.nan], np.float32), (40, 44), p=[0.8, 0.15, 0.05])
    path = tmp_path / "maps" / "room.yaml"
    save_map(OccupancyGrid(GridInfo(0.05, 44, 40, 0.5, -1.0, 0.0), data), path)
    return path


@pytest.fixture(autouse=True)
def _fresh_memory():
    segcache.clear_memory()
    yield
    segcache.clear_memory()


@pytest.fixture
def counted(monkeypatch) -> list[int]:
    """Counts the real segmentations (cache misses)."""
    calls = [0]
    real = segmentation.segment_map

    def spy(*a, **kw):
        calls[0] += 1
        return real(*a, **kw)

    monkeypatch.setattr(segmentation, "segment_map", spy)
    return calls


def _cache_files(map_file: Path) -> list[Path]:
    """The cached segmentations (network probabilities) beside ``map_file``."""
    files = (map_file.parent / segcache.CACHE_DIR).glob("*.npy")
    return sorted(f for f in files if not f.suffixes[-2].startswith(".s"))


def _output_files(map_file: Path) -> list[Path]:
    """The cached finished scores of ``navstack segment`` beside ``map_file``."""
    files = (map_file.parent / segcache.CACHE_DIR).glob("*.npy")
    return sorted(f for f in files if f.suffixes[-2].startswith(".s"))


def test_a_map_file_is_segmented_once_then_read_from_beside_it(map_file, counted):
    model = _model()
    grid = load_map(map_file)
    first = segcache.segment_cached(grid, model, 0.05)
    assert counted[0] == 1 and len(_cache_files(map_file)) == 1
    np.testing.assert_array_equal(first, segment_map(grid, model, 0.05).data)
    segcache.clear_memory()  # a new process: only the disk remains
    again = segcache.segment_cached(load_map(map_file), model, 0.05)
    assert counted[0] == 1
    np.testing.assert_array_equal(again, first)
    assert not again.flags.writeable  # the cache's own array


def test_the_key_holds_weights_orientations_dtype_and_map_content(map_file, counted):
    grid = load_map(map_file)
    segcache.segment_cached(grid, _model(0), 0.05)
    segcache.segment_cached(grid, _model(1), 0.05)
    segcache.segment_cached(grid, _model(0), 0.05, orientations=4)
    segcache.segment_cached(grid, _model(0), 0.05, dtype="bf16")
    changed = OccupancyGrid(grid.info, grid.data.copy(), meta=dict(grid.meta))
    changed.data[20, 20] = 1.0 - np.nan_to_num(changed.data[20, 20])
    segcache.segment_cached(changed, _model(0), 0.05)
    assert counted[0] == 5 and len(_cache_files(map_file)) == 5


@pytest.mark.parametrize(
    "damage", [b"not a numpy file", "wrong shape", "out of range"], ids=["bytes", "shape", "range"]
)
def test_a_damaged_cache_file_is_recomputed_and_replaced(map_file, counted, caplog, damage):
    model = _model()
    good = segcache.segment_cached(load_map(map_file), model, 0.05).copy()
    (path,) = _cache_files(map_file)
    if damage == "wrong shape":
        np.save(path, np.zeros((3, 3), np.float32))
    elif damage == "out of range":
        np.save(path, np.full(good.shape, 7.0, np.float32))
    else:
        path.write_bytes(damage)
    segcache.clear_memory()
    with caplog.at_level(logging.WARNING, logger="navstack.segcache"):
        again = segcache.segment_cached(load_map(map_file), model, 0.05)
    assert counted[0] == 2 and str(path) in caplog.text
    np.testing.assert_array_equal(again, good)
    np.testing.assert_array_equal(np.load(path), good)  # replaced with the right one


def test_an_unwritable_folder_is_not_cached_in_and_still_segments(map_file, counted, monkeypatch):
    def refuse(*a, **kw):
        raise PermissionError("read-only")

    monkeypatch.setattr(Path, "mkdir", refuse)
    probs = segcache.segment_cached(load_map(map_file), _model(), 0.05)
    assert probs.shape == (40, 44) and not _cache_files(map_file)
    assert not list(map_file.parent.glob(".*.tmp"))


def test_the_learned_layer_shares_the_cache_and_can_stay_off_the_disk(map_file, counted):
    model = _model()
    a = LearnedLayer(LearnedParams(cache=False), model=model)
    a.on_map(load_map(map_file))
    assert counted[0] == 1 and not _cache_files(map_file)
    b = LearnedLayer(LearnedParams(), model=model)  # a second navigator, same process
    b.on_map(load_map(map_file))
    assert counted[0] == 1  # from memory
    segcache.clear_memory()
    c = LearnedLayer(LearnedParams(), model=model)
    c.on_map(load_map(map_file))
    assert counted[0] == 2 and len(_cache_files(map_file)) == 1
    np.testing.assert_array_equal(a.probabilities, c.probabilities)
    c.probabilities[0, 0] = 0.25  # the layer's copy, not the cache's
    segcache.clear_memory()
    d = LearnedLayer(LearnedParams(), model=model)
    d.on_map(load_map(map_file))
    assert counted[0] == 2
    np.testing.assert_array_equal(d.probabilities, a.probabilities)


def test_navstack_segment_reuses_the_cache_and_no_cache_keeps_off_disk(map_file, counted, tmp_path):
    config = ModelConfig.of_model(_model(), resolution=0.05)
    ckpt = save_checkpoint(tmp_path / "ckpt", _model(), config)
    base = ["segment", str(map_file), "--model", str(ckpt)]
    assert main([*base, "--out", str(tmp_path / "a.yaml"), "--no-cache"]) == 0
    assert counted[0] == 1 and not _cache_files(map_file)
    assert not (tmp_path / "a.heatmap.png").exists()  # the picture is asked for
    segcache.clear_memory()
    assert main([*base, "--out", str(tmp_path / "b.yaml")]) == 0
    segcache.clear_memory()
    assert main([*base, "--out", str(tmp_path / "c.yaml"), "--raw"]) == 0
    assert counted[0] == 2 and len(_cache_files(map_file)) == 1
    assert len(_output_files(map_file)) == 2  # calibrated and raw scores apart
    a, b = np.load(tmp_path / "a.npy"), np.load(tmp_path / "b.npy")
    np.testing.assert_array_equal(a, b)
    c = np.load(tmp_path / "c.npy")
    assert not np.array_equal(np.nan_to_num(c), np.nan_to_num(b))  # raw: not fused


def _checkpoint(tmp_path: Path, seed: int = 0) -> Path:
    model = _model(seed)
    return save_checkpoint(tmp_path / "ckpt", model, ModelConfig.of_model(model, resolution=0.05))


def test_a_map_segmented_before_is_answered_without_torch_with_the_same_files(map_file, tmp_path):
    """The second `navstack segment` of a map reads the finished scores beside it: torch is
    never imported, and every output file has the first run's bytes."""
    import subprocess
    import sys

    ckpt = _checkpoint(tmp_path)
    code = (
        "import sys; from navstack.cli import main; "
        f"rc = main(['segment', {str(map_file)!r}, '--model', {str(ckpt)!r}, "
        "'--out', sys.argv[1]]); print(rc, 'torch' in sys.modules)"
    )
    outs = []
    for name in ("first", "second"):
        out = tmp_path / f"{name}.yaml"
        done = subprocess.run(
            [sys.executable, "-c", code, str(out)], capture_output=True, text=True, timeout=120
        )
        assert done.returncode == 0, done.stderr
        outs.append((out, done.stdout.split()[-2:]))
    assert outs[0][1] == ["0", "True"]  # segmented: the network ran
    assert outs[1][1] == ["0", "False"]  # answered from the cache: no torch
    for suffix in (".npy", ".png"):
        first = outs[0][0].with_suffix(suffix).read_bytes()
        assert outs[1][0].with_suffix(suffix).read_bytes() == first, suffix


def test_new_weights_in_the_same_checkpoint_folder_are_segmented_again(map_file, counted, tmp_path):
    base = ["segment", str(map_file), "--model", str(_checkpoint(tmp_path, 0))]
    assert main([*base, "--out", str(tmp_path / "a.yaml")]) == 0
    segcache.clear_memory()
    _checkpoint(tmp_path, 1)  # same folder, other weights
    assert main([*base, "--out", str(tmp_path / "b.yaml")]) == 0
    assert counted[0] == 2
    a, b = np.load(tmp_path / "a.npy"), np.load(tmp_path / "b.npy")
    assert not np.array_equal(np.nan_to_num(a), np.nan_to_num(b))


def test_a_damaged_cached_output_is_recomputed_and_replaced(map_file, counted, tmp_path, caplog):
    base = ["segment", str(map_file), "--model", str(_checkpoint(tmp_path))]
    assert main([*base, "--out", str(tmp_path / "a.yaml")]) == 0
    (out,) = _output_files(map_file)
    out.write_bytes(b"not numpy")
    segcache.clear_memory()
    with caplog.at_level(logging.WARNING, logger="navstack.segcache"):
        assert main([*base, "--out", str(tmp_path / "b.yaml")]) == 0
    assert "unreadable cached segmentation" in caplog.text
    np.testing.assert_array_equal(np.load(tmp_path / "a.npy"), np.load(tmp_path / "b.npy"))
    np.testing.assert_array_equal(np.load(out), np.load(tmp_path / "a.npy"))  # replaced


def test_an_unreadable_checkpoint_still_gets_the_checkpoint_error(map_file, tmp_path, capsys):
    rc = main(["segment", str(map_file), "--model", str(tmp_path / "nowhere"), "--out", "x.yaml"])
    assert rc != 0
    err = capsys.readouterr().err
    assert "nowhere" in err and len(err.strip().splitlines()) == 1


def test_the_output_cache_misses_when_anything_the_scores_depend_on_changes(
    map_file, counted, tmp_path
):
    """Orientations, the map's georeferencing and a config-only edit of the checkpoint (its
    calibration, say) each make a new key; the same request hits."""
    ckpt = _checkpoint(tmp_path)
    grid = load_map(map_file)
    key = segcache.output_key(grid, ckpt, orientations=8, raw=False)
    assert key == segcache.output_key(load_map(map_file), ckpt, orientations=8, raw=False)
    assert key != segcache.output_key(grid, ckpt, orientations=4, raw=False)
    assert key != segcache.output_key(grid, ckpt, orientations=8, raw=True)
    moved = map_file.parent / "moved.yaml"
    moved.write_text(map_file.read_text().replace("origin: [0.5", "origin: [0.75"))
    assert "origin: [0.75" in moved.read_text()
    assert key != segcache.output_key(load_map(moved), ckpt, orientations=8, raw=False)
    config = ckpt / "config.yml"
    config.write_text(config.read_text() + "note: calibrated again\n")
    assert key != segcache.output_key(grid, ckpt, orientations=8, raw=False)
    assert segcache.output_key(grid, tmp_path / "nowhere", orientations=8, raw=False) is None

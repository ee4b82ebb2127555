"""The student network run with numpy: equal to torch's, read without torch, refused when bad."""

from __future__ import annotations

import io
import pickle
import subprocess
import sys
import zipfile
from collections import OrderedDict
from pathlib import Path

import numpy as np
import pytest
import torch

from navstack.errors import CheckpointError
from navstack.grid import GridInfo, OccupancyGrid
from navstack.learning import BUNDLED_MODEL, PAPER_MODEL, numpy_student, segcache
from navstack.learning.checkpoint import ModelConfig, load_checkpoint, save_checkpoint
from navstack.learning.models import StudentNet
from navstack.learning.segmentation import segment_map
from navstack.mapio import load_map, save_map

BOOKSTORE = Path(__file__).resolve().parents[2] / "data" / "maps" / "aws_bookstore" / "map.yaml"


def _room(rows: int = 70, cols: int = 90, res: float = 0.05, seed: int = 0) -> OccupancyGrid:
    rng = np.random.default_rng(seed)
    data = np.zeros((rows, cols), np.float32)
    data[0, :] = data[-1, :] = data[:, 0] = data[:, -1] = 1.0
    for r, c in rng.integers(5, min(rows, cols) - 5, size=(12, 2)):
        data[r : r + 2, c : c + 3] = 1.0
    data[rows // 2 :, : cols // 4] = np.nan  # an unknown corner
    return OccupancyGrid(GridInfo(res, cols, rows, -1.0, 2.0, 0.0), data)


@pytest.fixture(scope="module")
def bundled():
    return load_checkpoint(BUNDLED_MODEL)[0], numpy_student.load(BUNDLED_MODEL)[0]


def test_the_state_dict_read_without_torch_is_torchs_bit_for_bit():
    ours = numpy_student.read_state_dict(BUNDLED_MODEL / "model.pkl")
    theirs = torch.load(BUNDLED_MODEL / "model.pkl", weights_only=True)
    assert set(ours) == set(theirs)
    for k, v in theirs.items():
        assert ours[k].dtype == np.float32 and np.array_equal(ours[k], v.numpy()), k


@pytest.mark.parametrize("res", [0.05, 0.08])
def test_numpy_segmentation_equals_torchs_on_the_maps_own_grid(bundled, res):
    torch_net, np_net = bundled
    grid = _room(res=res)
    want = segment_map(grid, torch_net, 0.05).data
    got = numpy_student.segment_map(grid, np_net, 0.05)
    assert got.shape == grid.info.shape and got.dtype == np.float32
    assert np.array_equal(np.isnan(got), np.isnan(want)) and np.isnan(got).any()
    np.testing.assert_allclose(got, want, atol=2e-5, rtol=0)


def test_numpy_segmentation_equals_torchs_on_a_real_map_in_several_bands(bundled, monkeypatch):
    torch_net, np_net = bundled
    grid = load_map(BOOKSTORE)
    window = OccupancyGrid(
        GridInfo(grid.info.resolution, 160, 230, 0.0, 0.0, 0.0), grid.data[40:270, 60:220]
    )
    monkeypatch.setattr(numpy_student, "BAND_FLOATS", 48 * 300 * 100)  # bands of ~100 rows
    got = numpy_student.segment_map(window, np_net, 0.05)
    want = segment_map(window, torch_net, 0.05).data
    np.testing.assert_allclose(got, want, atol=2e-5, rtol=0)


def test_a_student_of_other_widths_runs_the_same_with_numpy(tmp_path):
    torch.manual_seed(1)
    model = StudentNet(widths=(5, 7, 6, 4, 9, 3)).eval()
    save_checkpoint(tmp_path / "s", model, ModelConfig.of_model(model, resolution=0.05))
    net, cfg = numpy_student.load(tmp_path / "s")
    assert net.widths == (5, 7, 6, 4, 9, 3) and cfg.model_type == "student"
    grid = _room(seed=3)
    np.testing.assert_allclose(
        numpy_student.segment_map(grid, net), segment_map(grid, model).data, atol=2e-5
    )


def test_the_paper_network_is_not_run_with_numpy():
    with pytest.raises(CheckpointError, match="dilated_fcn_lenet network needs torch"):
        numpy_student.load(PAPER_MODEL)


def _torch_zip(tmp_path, payload: bytes, storages: dict[str, bytes] | None = None):
    path = tmp_path / "model.pkl"
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("archive/data.pkl", payload)
        for key, raw in (storages or {}).items():
            z.writestr(f"archive/data/{key}", raw)
    return path


class _Evil:
    def __reduce__(self):
        return (print, ("ran code from a checkpoint",))


def test_anything_but_a_plain_state_dict_is_refused_naming_the_file(tmp_path, capsys):
    path = _torch_zip(tmp_path, pickle.dumps({"convs.0.weight": _Evil()}, protocol=2))
    with pytest.raises(
        CheckpointError, match=r"model\.pkl: .*print is not part of a plain state dict"
    ):
        numpy_student.read_state_dict(path)
    assert "ran code" not in capsys.readouterr().out
    (tmp_path / "noise.pkl").write_bytes(b"not a zip at all" * 10)
    with pytest.raises(CheckpointError, match=r"noise\.pkl: corrupt or not a plain state dict"):
        numpy_student.read_state_dict(tmp_path / "noise.pkl")
    with pytest.raises(CheckpointError, match=r"model\.pkl: corrupt"):
        numpy_student.read_state_dict(_torch_zip(tmp_path, b"\x80\x02}q\x00(X"))


def test_a_truncated_or_overreaching_tensor_is_refused(tmp_path):
    buf = io.BytesIO()
    torch.save({"w": torch.arange(6, dtype=torch.float32).reshape(2, 3)}, buf)
    with zipfile.ZipFile(io.BytesIO(buf.getvalue())) as z:
        root = z.namelist()[0].split("/")[0]
        pkl = z.read(f"{root}/data.pkl")
        raw = z.read(f"{root}/data/0")
    ok = numpy_student.read_state_dict(_torch_zip(tmp_path, pkl, {"0": raw}))
    assert np.array_equal(ok["w"], np.arange(6, dtype=np.float32).reshape(2, 3))
    with pytest.raises(CheckpointError, match="'w': its storage is truncated"):
        numpy_student.read_state_dict(_torch_zip(tmp_path, pkl, {"0": raw[:8]}))


def test_weights_that_do_not_fit_a_student_are_refused_by_tensor(bundled):
    weights = numpy_student.read_state_dict(BUNDLED_MODEL / "model.pkl")
    bad = dict(weights, **{"head.weight": np.zeros((32, 7, 1, 1), np.float32)})
    with pytest.raises(CheckpointError, match=r"src: tensor 'head\.weight' has shape"):
        numpy_student.NumpyStudent(bad, "src")
    bad = dict(weights, **{"convs.2.bias": np.full(48, np.nan, np.float32)})
    with pytest.raises(CheckpointError, match="'convs.2.bias' holds NaN"):
        numpy_student.NumpyStudent(bad, "src")
    with pytest.raises(CheckpointError, match="unexpected tensor 'extra'"):
        numpy_student.NumpyStudent(dict(weights, extra=np.zeros(1, np.float32)), "src")


def test_the_runtime_choice_follows_the_probe(bundled):
    _, net = bundled
    assert numpy_student.pass_flops(net, 100, 100) > 0
    assert numpy_student.faster_than_torch(net, 100, 100, torch_start_s=1e9)
    assert not numpy_student.faster_than_torch(net, 4000, 4000, torch_start_s=0.5)


def test_the_segmentation_cache_keeps_the_runtimes_apart(bundled):
    torch_net, np_net = bundled
    grid = _room(seed=5)
    t = grid.trinary()
    k_np = segcache.cache_key(t, grid.info, np_net, 0.05, 8, "float32")
    k_torch = segcache.cache_key(t, grid.info, torch_net, 0.05, 8, "float32")
    assert k_np != k_torch
    a = segcache.segment_cached(grid, np_net, 0.05, disk=False)
    assert segcache.segment_cached(grid, np_net, 0.05, disk=False) is a  # from memory
    with pytest.raises(ValueError, match="float32 only"):
        segcache.segment_cached(_room(seed=6), np_net, 0.05, dtype="bf16", disk=False)


CLI_WITHOUT_TORCH = """
import sys
import navstack.learning.numpy_student as ns
from navstack.cli import main
ns.TORCH_START_S = 1e9  # the auto choice itself, not a busy machine's probe, is under test
rc = main(["segment", {map!r}, "--out", {out!r}])
assert rc == 0, rc
assert "torch" not in sys.modules, "navstack segment imported torch for the student"
"""


def test_navstack_segment_runs_the_bundled_student_without_torch(tmp_path):
    grid = _room(seed=7)
    save_map(grid, tmp_path / "map.yaml")
    code = CLI_WITHOUT_TORCH.format(map=str(tmp_path / "map.yaml"), out=str(tmp_path / "a"))
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)
    from navstack.cli import main

    assert main(["segment", str(tmp_path / "map.yaml"), "--out", str(tmp_path / "b"),
                 "--runtime", "torch", "--no-cache"]) == 0  # fmt: skip
    a, b = np.load(tmp_path / "a.npy"), np.load(tmp_path / "b.npy")
    assert np.array_equal(np.isnan(a), np.isnan(b))
    np.testing.assert_allclose(a, b, atol=2e-5)


def test_runtime_numpy_with_the_paper_network_is_one_line(tmp_path, capsys):
    from navstack.cli import main

    save_map(_room(seed=8), tmp_path / "map.yaml")
    rc = main(["segment", str(tmp_path / "map.yaml"), "--out", str(tmp_path / "o"),
               "--model", str(PAPER_MODEL), "--runtime", "numpy"])  # fmt: skip
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1
    assert "--runtime numpy runs a student network only" in err and "dilated_fcn_lenet" in err


def test_only_the_known_cells_box_is_run_and_it_equals_the_whole_pass(bundled):
    torch_net, np_net = bundled
    grid = _room(seed=9)
    data = grid.data.copy()
    data[:17, :] = np.nan  # unknown rows and columns around the known part
    data[:, 70:] = np.nan
    boxed = OccupancyGrid(grid.info, data)
    got = numpy_student.segment_map(boxed, np_net, 0.05)
    want = segment_map(boxed, torch_net, 0.05).data
    assert np.array_equal(np.isnan(got), np.isnan(want))
    np.testing.assert_allclose(got, want, atol=2e-5, rtol=0)
    empty = OccupancyGrid(grid.info, np.full_like(data, np.nan))
    assert np.isnan(numpy_student.segment_map(empty, np_net, 0.05)).all()


def _tensor_pickle(size, stride, numel=6, offset=0, entries=1) -> bytes:
    """A data.pkl whose tensors are rebuilt from the given (possibly hostile) fields, as
    torch.save writes them (the rebuild is pickled by name, never called here)."""
    storage = object()

    class Rebuild:
        def __reduce__(self):
            args = (storage, offset, size, stride, False, OrderedDict())
            return (torch._utils._rebuild_tensor_v2, args)

    class P(pickle._Pickler):  # the pure-Python pickler, for its persistent_id hook
        def persistent_id(self, obj):
            return ("storage", "FloatStorage", "0", "cpu", numel) if obj is storage else None

    buf = io.BytesIO()
    P(buf, protocol=2).dump({f"w{i}": Rebuild() for i in range(entries)})
    return buf.getvalue()


@pytest.mark.parametrize(
    ("size", "stride", "numel", "match"),
    [
        ((2**28,), (0,), 6, "more elements than its storage"),  # a tiny file, GBs of view
        ((2,), (1, 1), 6, "corrupt or not a plain state dict"),  # sizes and strides disagree
        (("2",), (1,), 6, "corrupt or not a plain state dict"),  # not an int
        ((2**64,), (0,), 6, "more elements"),
        ((2,), (2**70,), 6, "reaches past its storage"),
        (tuple([1] * 100), tuple([1] * 100), 6, "corrupt or not a plain state dict"),
        ((6,), (1,), 2**62, "truncated"),
    ],
)
def test_hostile_tensor_fields_are_one_checkpoint_error(tmp_path, size, stride, numel, match):
    raw = np.arange(6, dtype=np.float32).tobytes()
    path = _torch_zip(tmp_path, _tensor_pickle(size, stride, numel), {"0": raw})
    with pytest.raises(CheckpointError, match=match):
        numpy_student.read_state_dict(path)


def test_many_tensors_on_one_storage_read_it_once_and_stay_within_the_limit(tmp_path, monkeypatch):
    raw = np.arange(6, dtype=np.float32).tobytes()
    path = _torch_zip(tmp_path, _tensor_pickle((6,), (1,), entries=50), {"0": raw})
    assert len(numpy_student.read_state_dict(path)) == 50
    monkeypatch.setattr(numpy_student, "MAX_WEIGHTS_BYTES", 4 * 6 * 10)  # room for 10 of them
    with pytest.raises(CheckpointError, match="more elements than its storage or the limit"):
        numpy_student.read_state_dict(path)


def test_auto_runs_with_torch_what_only_torch_reads_and_when_torch_is_loaded(tmp_path, capsys):
    from navstack.cli import _segment_model, main
    from navstack.learning.models import StudentNet as Torch

    grid = _room(seed=10)
    model = StudentNet(widths=(4, 4, 4, 4, 4, 4)).to(torch.bfloat16)
    save_checkpoint(tmp_path / "bf16", model, ModelConfig.of_model(model, resolution=0.05))
    net, _ = _segment_model(tmp_path / "bf16", "auto", grid)
    assert isinstance(net, Torch)  # numpy cannot read bf16: torch runs it
    # torch is loaded in this process already: auto takes it, numpy only when asked
    assert isinstance(_segment_model(BUNDLED_MODEL, "auto", grid)[0], Torch)
    assert isinstance(_segment_model(BUNDLED_MODEL, "numpy", grid)[0], numpy_student.NumpyStudent)
    save_map(grid, tmp_path / "map.yaml")
    rc = main(["segment", str(tmp_path / "map.yaml"), "--out", str(tmp_path / "o"),
               "--model", str(tmp_path / "bf16"), "--runtime", "numpy"])  # fmt: skip
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "BFloat16Storage" in err

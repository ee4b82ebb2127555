"""Shared test setup."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import matplotlib
import pytest

matplotlib.use("Agg")

#: A third-party layer package (tests/data/plugin_pkg): installed by ``installed_plugin``.
PLUGIN_SRC = Path(__file__).resolve().parent / "data" / "plugin_pkg"


@pytest.fixture(autouse=True, scope="session")
def torch_single_thread() -> Iterator[None]:
    """Tiny convolutions run fastest on one thread and do not stall on a busy CI box."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture
def installed_plugin(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Path]:
    """The test plugin pip-installed (offline) into a temporary site dir on sys.path, so its
    layers are found through the ``navstack.layers`` entry points like any other package's."""
    from navstack.costmap import layer_registry

    src = tmp_path / "src"
    shutil.copytree(PLUGIN_SRC, src)  # the build writes egg-info next to the sources
    site = tmp_path / "site"
    env = {**os.environ, "PIP_DISABLE_PIP_VERSION_CHECK": "1", "PIP_NO_INPUT": "1"}
    cmd = [sys.executable, "-m", "pip", "install", "--no-deps", "--no-build-isolation"]
    cmd += ["--no-index", "--quiet", "--target", str(site), str(src)]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, check=False)
    assert proc.returncode == 0, proc.stderr
    monkeypatch.syspath_prepend(str(site))
    layer_registry.cache_clear()
    yield site
    layer_registry.cache_clear()
    for mod in [m for m in sys.modules if m.startswith("navstack_hello_layer")]:
        del sys.modules[mod]

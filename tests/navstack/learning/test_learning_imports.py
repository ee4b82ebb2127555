"""The learning package imports torch only when a torch-backed name is used."""

from __future__ import annotations

import subprocess
import sys

import pytest

import navstack.learning

TORCH_FREE = """
import sys
import navstack.learning, navstack.learning.dataset, navstack.learning.metrics
import navstack.learning.patches, navstack.learning.resample
assert "torch" not in sys.modules, "a torch-free learning module imported torch"
from navstack.learning import segment_map
assert "torch" in sys.modules and callable(segment_map)
"""


def test_the_package_and_its_data_modules_do_not_import_torch():
    # a fresh interpreter: this test process has torch loaded already
    subprocess.run([sys.executable, "-c", TORCH_FREE], check=True, timeout=120)


def test_every_exported_name_resolves():
    for name in navstack.learning.__all__:
        assert getattr(navstack.learning, name) is not None
    assert set(navstack.learning.__all__) <= set(dir(navstack.learning))


def test_an_unknown_name_is_an_attribute_error():
    with pytest.raises(AttributeError, match="no_such_name"):
        navstack.learning.no_such_name  # noqa: B018

"""Costmap layer plugins: static, inflation, obstacle, bumper and learned.

Each layer is a :class:`navstack.costmap.Layer` subclass registered under the
``navstack.layers`` entry-point group; the names below import lazily so that loading one
plugin does not import the others (the learned layer's torch above all).
"""

from __future__ import annotations

import importlib
from typing import Any

_LAZY = {
    "StaticLayer": "navstack.layers.static",
    "InflationLayer": "navstack.layers.inflation",
    "ObstacleLayer": "navstack.layers.obstacle",
    "BumperLayer": "navstack.layers.bumper",
    "LearnedLayer": "navstack.layers.learned",
}

__all__ = sorted(_LAZY)


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

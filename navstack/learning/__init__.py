"""Learned collision prediction (paper: Kollmitz et al., ICRA 2020; DESIGN.md 6).

- :mod:`~navstack.learning.models`: the dilated FCN LeNet and the LeNet baselines.
- :mod:`~navstack.learning.patches`: rotated occupancy patches around poses (DESIGN.md 3).
- :mod:`~navstack.learning.dataset`: collision-example datasets (table, maps, splits).
- :mod:`~navstack.learning.training`: training on patches, the paper's way.
- :mod:`~navstack.learning.segmentation`: whole-map segmentation at 8 orientations.
- :mod:`~navstack.learning.resample`: maps to and from the model's resolution.
- :mod:`~navstack.learning.checkpoint`: ``config.yml`` + ``model.pkl`` checkpoints.
- :mod:`~navstack.learning.metrics`: precision, recall and average precision (Table I).
- :mod:`~navstack.learning.online`: fine-tuning on the robot's own experience.

The names below import lazily: importing the package, :mod:`~navstack.learning.dataset`,
:mod:`~navstack.learning.patches`, :mod:`~navstack.learning.resample` or
:mod:`~navstack.learning.metrics` does not import torch (data-collection workers never
need it); the first use of a torch-backed name does.
"""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import Any

#: A checkpoint folder's files (:mod:`~navstack.learning.checkpoint`), named here so that
#: code that only looks at the files (the segmentation cache) need not import torch.
CONFIG_FILE = "config.yml"
WEIGHTS_FILE = "model.pkl"


def checkpoint_config_path(directory: str | Path) -> Path:
    """The config file of a checkpoint folder: ``config.yml``, or ``config.yaml`` when there
    is only that (the file may not exist; the loader says so)."""
    root = Path(directory)
    path = root / CONFIG_FILE
    if not path.is_file() and (root / "config.yaml").is_file():
        return root / "config.yaml"
    return path


_MODELS = Path(__file__).resolve().parent.parent / "data" / "models"
#: The paper's network as navstack trained it (the dilated FCN LeNet; its MODEL_CARD.md): the
#: teacher of the bundled student, and the per-heading network to fine-tune online.
PAPER_MODEL = _MODELS / "dilated_fcn_lenet_60"
#: The default model of the learned layer and of ``navstack segment``: the single-pass student
#: distilled from :data:`PAPER_MODEL` (within a point of its AP and hidden-cell recall, 13x
#: faster; its MODEL_CARD.md).
BUNDLED_MODEL = _MODELS / "student_96"

_LAZY = {
    "MODEL_TYPES": "navstack.learning.models",
    "CollisionNet": "navstack.learning.models",
    "DilatedFCNLeNet": "navstack.learning.models",
    "FCNLeNet": "navstack.learning.models",
    "LeNetPatch": "navstack.learning.models",
    "build_model": "navstack.learning.models",
    "ModelConfig": "navstack.learning.checkpoint",
    "load_checkpoint": "navstack.learning.checkpoint",
    "save_checkpoint": "navstack.learning.checkpoint",
    "average_precision": "navstack.learning.metrics",
    "evaluate_map": "navstack.learning.metrics",
    "precision_recall_at": "navstack.learning.metrics",
    "extract_patches": "navstack.learning.patches",
    "classify_patches": "navstack.learning.segmentation",
    "influence_radius": "navstack.learning.segmentation",
    "segment": "navstack.learning.segmentation",
    "segment_map": "navstack.learning.segmentation",
    "segment_orientations": "navstack.learning.segmentation",
    "segment_window": "navstack.learning.segmentation",
}

__all__ = sorted(_LAZY)


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value  # later look-ups skip __getattr__
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})

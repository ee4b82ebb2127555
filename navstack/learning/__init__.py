"""Learned collision prediction (paper: Kollmitz et al., ICRA 2020; DESIGN.md 6).

- :mod:`~navstack.learning.models`: the dilated FCN LeNet and the LeNet baselines.
- :mod:`~navstack.learning.patches`: rotated occupancy patches around poses (DESIGN.md 3).
- :mod:`~navstack.learning.segmentation`: whole-map segmentation at 8 orientations.
- :mod:`~navstack.learning.checkpoint`: ``config.yml`` + ``model.pkl`` checkpoints.
- :mod:`~navstack.learning.metrics`: precision, recall and average precision (Table I).
"""

from navstack.learning.checkpoint import ModelConfig, load_checkpoint, save_checkpoint
from navstack.learning.metrics import (
    average_precision,
    evaluate_map,
    precision_recall_at,
)
from navstack.learning.models import (
    MODEL_TYPES,
    CollisionNet,
    DilatedFCNLeNet,
    FCNLeNet,
    LeNetPatch,
    build_model,
)
from navstack.learning.patches import extract_patches
from navstack.learning.segmentation import (
    classify_patches,
    influence_radius,
    segment,
    segment_map,
    segment_orientations,
    segment_window,
)

__all__ = [
    "MODEL_TYPES",
    "CollisionNet",
    "DilatedFCNLeNet",
    "FCNLeNet",
    "LeNetPatch",
    "ModelConfig",
    "average_precision",
    "build_model",
    "classify_patches",
    "evaluate_map",
    "extract_patches",
    "influence_radius",
    "load_checkpoint",
    "precision_recall_at",
    "save_checkpoint",
    "segment",
    "segment_map",
    "segment_orientations",
    "segment_window",
]

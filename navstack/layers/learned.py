"""The learned-collision layer: the static map segmented by the collision network.

The layer's score of a cell (:func:`navstack.learning.scoring.layer_scores`) is the network's
collision probability, calibrated by the checkpoint's calibration when it has one, and 1
where the map is occupied. Cells whose score exceeds ``threshold`` become LETHAL, so the
planner treats a table top it has never seen like the legs it has. With ``graded``, cells
below the threshold get a proportional cost, so paths also keep away from likely collisions.
Cells unknown in the map have no opinion (NO_INFORMATION), so unknown stays unknown.

The map is segmented once when it arrives and again when the map or the model changes; a
changed map is re-segmented only inside the window its changed cells can influence.

With ``online: true`` the layer learns while the robot works: each bump fine-tunes a copy of
the network on the robot's experience (:mod:`navstack.learning.online`), which is swapped in at
the start of a control cycle (:meth:`LearnedLayer.on_pose`). The fine-tuned network is the
layer's memory (:meth:`LearnedLayer.state`), carried across runs and restarts.
"""

from __future__ import annotations

import dataclasses
import threading
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar, Literal

import numpy as np

from navstack.costmap import (
    FREE_SPACE,
    INSCRIBED_INFLATED_OBSTACLE,
    LETHAL_OBSTACLE,
    NO_INFORMATION,
    Bounds,
    CellWindow,
    CostLayer,
    Costmap,
    window_to_bounds,
)
from navstack.errors import FieldError
from navstack.experience import CollisionExample
from navstack.geometry import Pose
from navstack.grid import GridInfo, OccupancyGrid
from navstack.learning.calibration import Calibration
from navstack.learning.scoring import layer_scores

if TYPE_CHECKING:
    import torch

#: The model shipped with navstack (trained on the training split; see its MODEL_CARD.md).
BUNDLED_MODEL = Path(__file__).resolve().parent.parent / "data" / "models" / "dilated_fcn_lenet_60"


@dataclass(frozen=True)
class LearnedParams:
    """Parameters of the learned layer (``type: learned``)."""

    #: Checkpoint directory (config.yml + model.pkl); None = the bundled model.
    model: str | None = None
    threshold: float = 0.5
    orientations: int = 8
    #: Cost proportional to the probability below the threshold (else FREE there).
    graded: bool = False
    #: Learn while operating: fine-tune on the robot's bumps and free driving, swap the
    #: network in between control cycles and re-segment.
    online: bool = False
    #: ``background`` (a thread; the swap happens when it is done) or ``sync`` (fine-tune at
    #: the bump, so runs are reproducible).
    online_mode: Literal["background", "sync"] = "background"
    online_lr: float = 0.005
    online_steps: int = 150
    #: Segment under bf16 autocast (faster on AMX CPUs); fp32 otherwise.
    bf16: bool = False
    #: Fields holding paths, resolved against the config file by navstack.config.
    path_fields: ClassVar[tuple[str, ...]] = ("model",)

    def __post_init__(self) -> None:
        if not 0.0 < self.threshold <= 1.0:
            raise FieldError("threshold", f"must be in (0, 1], got {self.threshold}")
        if self.orientations < 1:
            raise FieldError("orientations", f"must be >= 1, got {self.orientations}")


def probability_to_costs(probs: np.ndarray, threshold: float, *, graded: bool) -> np.ndarray:
    """(rows, cols) uint8 costs from collision probabilities; NaN -> NO_INFORMATION."""
    costs = np.full(probs.shape, NO_INFORMATION, dtype=np.uint8)
    known = ~np.isnan(probs)
    p = np.where(known, probs, 0.0)
    if graded:
        graded_cost = np.floor(p / threshold * (INSCRIBED_INFLATED_OBSTACLE - 1)).astype(np.int64)
        costs[known] = np.clip(graded_cost, 0, INSCRIBED_INFLATED_OBSTACLE - 1)[known]
    else:
        costs[known] = FREE_SPACE
    costs[known & (p > threshold)] = LETHAL_OBSTACLE
    return costs


class LearnedLayer(CostLayer):
    """Segments the static map with a collision network and marks likely collisions."""

    type_name = "learned"
    Params = LearnedParams

    def __init__(
        self,
        params: LearnedParams | None = None,
        *,
        name: str | None = None,
        combination: str | None = None,
        enabled: bool = True,
        model: torch.nn.Module | None = None,
    ) -> None:
        super().__init__(params, name=name, combination=combination, enabled=enabled)
        self._lock = threading.Lock()
        self._model = model
        self._model_resolution = 0.05
        self._calibration: Calibration | None = None
        #: True once the network differs from the configured checkpoint (fine-tuned/restored).
        self._adapted = False
        self._grid: OccupancyGrid | None = None
        self._trinary: np.ndarray | None = None
        #: (rows, cols) float32 network collision probabilities, NaN = unknown.
        self.probabilities: np.ndarray | None = None
        #: (rows, cols) float32 scores the costs come from: calibrated, fused with the map.
        self.scores: np.ndarray | None = None
        self.segmentations = 0
        self._learner = None
        if self.params.online:
            from navstack.learning.online import OnlineLearner, OnlineParams

            self._learner = OnlineLearner(
                params=OnlineParams(lr=self.params.online_lr, steps=self.params.online_steps),
                mode=self.params.online_mode,
            )

    # -- learning while operating ------------------------------------------------------------
    @property
    def learner(self):
        """The online learner (None unless ``online: true``)."""
        return self._learner

    @property
    def consumes_experience(self) -> bool:
        return self._learner is not None

    def on_pose(self, pose: Pose, velocity: tuple[float, float], time: float) -> None:
        """Swap in a fine-tuned network if one is ready (between two control cycles)."""
        self.poll_model()

    def on_experience(
        self, example: CollisionExample, experience: Sequence[CollisionExample]
    ) -> None:
        """A bump starts a fine-tune of the current network on all the experience so far."""
        if self._learner is None or example.label != 1 or self._grid is None:
            return
        model = self.model  # loads the checkpoint (and its resolution) on first use
        self._learner.params = dataclasses.replace(
            self._learner.params, resolution=self._model_resolution
        )
        self._learner.submit(model, experience, self._grid)
        self.poll_model()

    def poll_model(self) -> bool:
        """Swap in a fine-tuned network if one is ready; True when the costs changed."""
        if self._learner is None:
            return False
        new = self._learner.poll()
        if new is None:
            return False
        self.set_model(new)
        self._adapted = True
        return True

    # -- memory --------------------------------------------------------------------------------
    def state(self) -> dict[str, Any] | None:
        """The fine-tuned network (waiting for a fine-tune in progress); None while the
        network is still the configured checkpoint."""
        if self._learner is not None:
            self._learner.wait()
            self.poll_model()
        if not self._adapted:
            return None
        from navstack.learning.checkpoint import model_state

        return {"resolution": self._model_resolution, **model_state(self.model)}

    def restore(self, state: dict[str, Any]) -> None:
        """Use the network of :meth:`state` instead of the configured checkpoint."""
        from navstack.learning.checkpoint import model_from_state

        try:
            resolution = float(state["resolution"])
        except (KeyError, TypeError, ValueError):
            raise ValueError("learned memory needs a 'resolution'") from None
        self.set_model(model_from_state(state, source=self.name), resolution=resolution)
        self._adapted = True

    def close(self) -> None:
        """Wait for a fine-tune in progress to finish (a result not yet swapped in is not
        used any more)."""
        if self._learner is not None:
            self._learner.wait()

    # -- model -------------------------------------------------------------------------------
    @property
    def model(self):
        """The network in use, loaded from ``params.model`` (or the bundled one) on first use."""
        if self._model is None:
            from navstack.learning.checkpoint import load_checkpoint

            path = Path(self.params.model) if self.params.model else BUNDLED_MODEL
            self._model, cfg = load_checkpoint(path)
            self._model_resolution = float(cfg.resolution)
            self._calibration = cfg.calibration
        return self._model

    def set_model(self, model, *, resolution: float | None = None) -> None:
        """Swap in a new network (atomically: between two updates) and re-segment the map."""
        with self._lock:
            self._model = model
            if resolution is not None:
                self._model_resolution = float(resolution)
            if self._grid is not None:
                self._segment_all()

    # -- map ---------------------------------------------------------------------------------
    def match_size(self, info: GridInfo) -> None:
        super().match_size(info)
        self._trinary = None  # a new grid: the next map is segmented whole

    def on_map(self, grid: OccupancyGrid) -> None:
        with self._lock:
            old, self._grid = self._trinary, grid
            new = grid.trinary()
            if (
                old is None
                or old.shape != new.shape
                or self.probabilities is None
                or self._model_resolution_differs(grid.info)
            ):
                self._segment_all()
                return
            changed = np.argwhere(old != new)
            if len(changed) == 0:
                return
            self._segment_changed(new, changed)

    def _model_resolution_differs(self, info: GridInfo) -> bool:
        return abs(info.resolution - self._model_resolution) > 1e-9

    def _segment_all(self) -> None:
        from navstack.learning.segmentation import segment_map

        grid = self._grid
        seg = segment_map(
            grid,
            self.model,
            self._model_resolution,
            orientations=self.params.orientations,
            dtype="bf16" if self.params.bf16 else "float32",
        )
        self._trinary = grid.trinary()
        self._set_probabilities(seg.data, None)

    def _segment_changed(self, trinary: np.ndarray, changed: np.ndarray) -> None:
        """Re-segment only the cells the changed ones can influence (the receptive field)."""
        from navstack.learning.segmentation import influence_radius, segment_window

        r = influence_radius(int(self.model.input_size), self.params.orientations)
        win = CellWindow(
            int(changed[:, 0].min()),
            int(changed[:, 0].max()) + 1,
            int(changed[:, 1].min()),
            int(changed[:, 1].max()) + 1,
        ).grow(r, trinary.shape)
        part = segment_window(
            self.model,
            trinary,
            win,
            orientations=self.params.orientations,
            dtype="bf16" if self.params.bf16 else "float32",
        )
        probs = self.probabilities.copy()
        probs[win.slices] = part
        self._trinary = trinary
        self._set_probabilities(probs, win)

    def _set_probabilities(self, probs: np.ndarray, win: CellWindow | None) -> None:
        self.probabilities = probs.astype(np.float32)
        self.scores = layer_scores(self.probabilities, self._trinary, self._calibration)
        self._costs = probability_to_costs(
            self.scores, self.params.threshold, graded=self.params.graded
        )
        self.segmentations += 1
        info = self._grid.info
        self.touch(Bounds.of_info(info) if win is None else window_to_bounds(info, win))

    def update_costs(self, master: Costmap, bounds: Bounds) -> None:
        with self._lock:
            super().update_costs(master, bounds)

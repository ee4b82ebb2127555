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
import math
import threading
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar, Literal

import numpy as np
from scipy.ndimage import label as ndi_label
from scipy.ndimage import maximum_filter1d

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
from navstack.geometry import Pose, disc_cells
from navstack.grid import OCCUPIED, GridInfo, OccupancyGrid
from navstack.learning import BUNDLED_MODEL, PAPER_MODEL  # noqa: F401 (re-exported)
from navstack.learning.calibration import Calibration
from navstack.learning.scoring import OCCUPIED_FLOOR, layer_scores
from navstack.limits import MAX_ONLINE_STEPS, MAX_ORIENTATIONS, check_finite_fields
from navstack.planning.paths import densify

if TYPE_CHECKING:
    import torch


def model_folder(params: LearnedParams) -> Path:
    """The checkpoint folder a learned layer with ``params`` loads."""
    if params.model:
        return Path(params.model)
    return BUNDLED_MODEL


#: Metres beyond the robot's radius either side of a trial path within which :meth:`doubt`
#: softens predictions: the replanned path may shift a little from the trial's, and what lies
#: further stays believed (a weak line crossed at one end stays a wall at the other).
DOUBT_CORRIDOR = 0.25


@dataclass(frozen=True)
class LearnedParams:
    """Parameters of the learned layer (``type: learned``)."""

    #: Checkpoint directory (config.yml + model.pkl); None = the bundled model (the student).
    model: str | None = None
    #: Cells whose score is above it are LETHAL (and inflated like any obstacle).
    threshold: float = 0.5
    orientations: int = 8
    #: Below the threshold, a prediction is not a wall: the cells where the robot's centre
    #: would bring its body onto a cell scoring at least ``graded_min`` cost
    #: ``graded_cost * min(1, score / graded_full)`` (the highest such score within the robot's
    #: radius; ``graded_full`` None = the threshold), so the planner goes around when it can
    #: and crosses when it must. Else FREE there.
    graded: bool = False
    graded_min: float = 0.1
    graded_cost: int = 200
    graded_full: float | None = None
    #: Cells the robot's body has swept without a bump are proven free from then on: cells
    #: whose centre came within ``swept_radius`` metres of the robot's centre (keep it below
    #: the robot radius minus half a cell diagonal). They are part of the layer's memory.
    clear_swept: bool = False
    swept_radius: float = 0.24
    #: Active confirmation: the robot drives at most ``speed_limit`` m/s while a cell scoring
    #: above ``speed_limit_score`` (and not proven free) lies within ``speed_limit_distance``
    #: metres of its footprint (None: no limit).
    speed_limit: float | None = None
    speed_limit_score: float = 0.2
    speed_limit_distance: float = 0.3
    #: A bump confirms the prediction it met: the predicted cells (scoring at least
    #: ``confirm_min``) connected to the impact point, up to ``confirm_radius`` metres from it,
    #: become LETHAL from then on (a glass wall or a table top found by one bump is known
    #: whole). 0 = off. Confirmed cells are part of the layer's memory.
    confirm_radius: float = 0.0
    confirm_min: float = 0.2
    #: Confirmed cells are LETHAL; else (with ``graded``) they cost the most a cell can short
    #: of an obstacle, so a passage a bump confirmed is still crossed when nothing else leads
    #: to the goal.
    confirm_lethal: bool = False
    #: Active confirmation of a short way: predictions scoring above the threshold but at
    #: most ``doubt_max`` (never the map's cells, nor a bump's) may be doubted. When the first
    #: plan to a goal is longer than ``doubt_ratio`` times the plan through them plus
    #: ``doubt_margin`` metres (a doorway a weak prediction closes), the ones the short plan
    #: crosses (within ``DOUBT_CORRIDOR`` of its body) cost what :meth:`LearnedLayer.relax`
    #: makes them, and the robot drives at most ``doubt_speed`` m/s near them (None: no limit)
    #: until its passage clears them (``clear_swept``) or a bump confirms them
    #: (``confirm_radius``; both required). For the run on this map, not memory. None = off.
    doubt_max: float | None = None
    doubt_ratio: float = 2.0
    doubt_margin: float = 1.0
    doubt_speed: float | None = None
    #: No path: soften the weakest predictions first. Each :meth:`LearnedLayer.relax` softens
    #: the predictions scoring at most the next of these levels (increasing, above the
    #: threshold), the navigator plans again, and only when there is still no way the next
    #: level follows, then all of them. () = all at once.
    relax_levels: tuple[float, ...] = ()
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
    #: Keep the static map's segmentation on disk beside its map.yaml (``.navstack-cache/``)
    #: and start from it next time (navstack.learning.segcache); false: memory only.
    cache: bool = True
    #: Fields holding paths, resolved against the config file by navstack.config.
    path_fields: ClassVar[tuple[str, ...]] = ("model",)

    def __post_init__(self) -> None:
        check_finite_fields(self)  # NaN passes none of the checks below, infinity some
        if not 0.0 < self.threshold <= 1.0:
            raise FieldError("threshold", f"must be in (0, 1], got {self.threshold}")
        if not 1 <= self.orientations <= MAX_ORIENTATIONS:
            raise FieldError(
                "orientations", f"must be in [1, {MAX_ORIENTATIONS}], got {self.orientations}"
            )
        if not self.online_lr > 0:
            raise FieldError("online_lr", f"must be > 0, got {self.online_lr}")
        if not 1 <= self.online_steps <= MAX_ONLINE_STEPS:
            raise FieldError(
                "online_steps", f"must be in [1, {MAX_ONLINE_STEPS}], got {self.online_steps}"
            )
        if self.graded_full is not None and not 0.0 < self.graded_full <= 1.0:
            raise FieldError("graded_full", f"must be in (0, 1] or null, got {self.graded_full}")
        for key in ("graded_min", "speed_limit_score", "confirm_min"):
            if not 0.0 <= getattr(self, key) <= 1.0:
                raise FieldError(key, f"must be in [0, 1], got {getattr(self, key)}")
        if not 0 <= self.graded_cost <= INSCRIBED_INFLATED_OBSTACLE - 1:
            raise FieldError("graded_cost", f"must be in [0, 252], got {self.graded_cost}")
        for key in ("swept_radius", "speed_limit_distance", "confirm_radius"):
            v = getattr(self, key)
            if not (math.isfinite(v) and v >= 0):
                raise FieldError(key, f"must be a finite number >= 0, got {v}")
        for key in ("speed_limit", "doubt_speed"):
            v = getattr(self, key)
            if v is not None and not (math.isfinite(v) and v > 0):
                raise FieldError(key, f"must be > 0 or null, got {v}")
        if self.doubt_max is not None and not self.threshold < self.doubt_max <= 1.0:
            raise FieldError(
                "doubt_max",
                f"must be in (threshold, 1] or null, got {self.doubt_max} "
                f"(threshold {self.threshold})",
            )
        if self.doubt_max is not None:  # passing clears a doubted prediction, a bump confirms it
            if not self.clear_swept:
                raise FieldError("doubt_max", "needs clear_swept: true (passing clears a doubt)")
            if not self.confirm_radius > 0:
                raise FieldError("doubt_max", "needs confirm_radius > 0 (a bump confirms a doubt)")
            if self.confirm_min > self.threshold:
                raise FieldError(
                    "doubt_max",
                    f"needs confirm_min <= threshold ({self.confirm_min} > {self.threshold}): "
                    "a bump must confirm every doubted prediction",
                )
        object.__setattr__(self, "relax_levels", tuple(float(v) for v in self.relax_levels))
        levels = self.relax_levels
        if any(not self.threshold < v < 1.0 for v in levels) or list(levels) != sorted(set(levels)):
            raise FieldError(
                "relax_levels",
                f"must increase strictly, each in (threshold, 1), got {list(levels)} "
                f"(threshold {self.threshold})",
            )
        if not (math.isfinite(self.doubt_ratio) and self.doubt_ratio >= 1.0):
            raise FieldError("doubt_ratio", f"must be a finite number >= 1, got {self.doubt_ratio}")
        if not (math.isfinite(self.doubt_margin) and self.doubt_margin >= 0.0):
            raise FieldError(
                "doubt_margin", f"must be a finite number >= 0, got {self.doubt_margin}"
            )


def disc_footprint(radius_cells: float) -> np.ndarray:
    """(2r + 1, 2r + 1) bool: the cell offsets within ``radius_cells`` of the centre."""
    r = math.floor(radius_cells)
    dr, dc = np.mgrid[-r : r + 1, -r : r + 1]
    return dr**2 + dc**2 <= radius_cells**2 + 1e-9


def disc_maximum(a: np.ndarray, disc: np.ndarray) -> np.ndarray:
    """``scipy.ndimage.maximum_filter(a, footprint=disc, mode="constant")`` for a disc
    footprint (every row a centred run of cells), exactly and a few times faster: the
    maximum over the disc's rows of 1-D running maxima, one per distinct row width."""
    r = disc.shape[0] // 2
    rows = a.shape[0]
    padded = np.zeros((rows + 2 * r, *a.shape[1:]), dtype=a.dtype)
    padded[r : r + rows] = a
    runs: dict[int, np.ndarray] = {}
    out = None
    for dr in range(-r, r + 1):
        half = int(disc[dr + r].sum()) // 2
        if half not in runs:
            runs[half] = (
                maximum_filter1d(padded, size=2 * half + 1, axis=1, mode="constant")
                if half
                else padded
            )
        m = runs[half][r + dr : r + dr + rows]
        out = m.copy() if out is None else np.maximum(out, m, out=out)
    return out


def scores_to_costs(
    scores: np.ndarray,
    threshold: float,
    *,
    graded: bool = False,
    graded_min: float = 0.1,
    graded_cost: int = 200,
    graded_full: float | None = None,
    radius_cells: float = 0.0,
    hard: np.ndarray | None = None,
) -> np.ndarray:
    """(rows, cols) uint8 costs from layer scores; NaN -> NO_INFORMATION.

    Above ``threshold`` LETHAL; with ``graded``, a known cell within ``radius_cells`` of a
    cell scoring in [graded_min, threshold] costs ``graded_cost * s / threshold`` for the
    highest such score s (``min(1, s / graded_full)`` when given), since the robot's centre
    there would put its body on that cell; and one within ``radius_cells`` of a ``hard`` cell
    (graded or not) the highest cost short of an obstacle, unless it is LETHAL itself.
    """
    costs = np.full(scores.shape, NO_INFORMATION, dtype=np.uint8)
    known = ~np.isnan(scores)
    s = np.where(known, scores, 0.0)
    costs[known] = FREE_SPACE
    r = math.floor(radius_cells)
    disc = disc_footprint(radius_cells)

    def spread(a: np.ndarray) -> np.ndarray:  # the highest value within the robot's radius
        return disc_maximum(a, disc) if r > 0 else a

    cost = np.zeros(scores.shape, dtype=np.float64)
    if graded:
        g = np.where((s >= graded_min) & (s <= threshold), s, 0.0)
        if g.any():
            g = spread(g)
        full = threshold if graded_full is None else graded_full
        cost = np.minimum(
            np.rint(graded_cost * np.minimum(g / full, 1.0)), INSCRIBED_INFLATED_OBSTACLE - 1
        )
    if hard is not None and hard.any():
        cost[spread(hard)] = INSCRIBED_INFLATED_OBSTACLE - 1
    costs[known] = cost[known].astype(np.uint8)
    costs[known & (s > threshold)] = LETHAL_OBSTACLE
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
        if self.params.online and model is not None:
            self._check_online(model, "model")
        self._model = model
        #: The network as configured (loaded, given or set_model'd), never a fine-tuned one:
        #: a heading-free network's head is refitted from it on all the experience.
        self._configured = model
        self._model_resolution = 0.05
        self._calibration: Calibration | None = None
        #: True once the network differs from the configured checkpoint (fine-tuned/restored).
        self._adapted = False
        self._grid: OccupancyGrid | None = None
        self._trinary: np.ndarray | None = None
        self._proven: np.ndarray | None = None
        self._confirmed: np.ndarray | None = None
        #: Set by :meth:`relax`: no prediction scoring at most this is LETHAL from then on (a
        #: fine-tuned network's new ones neither; inf: none at all), except the cells a bump
        #: has confirmed since (``_found``). None: strict.
        self._relax_level: float | None = None
        self._found: np.ndarray | None = None  # sized with the grid, like _confirmed
        #: Doubted predictions (:meth:`doubt`; not memory) and the trial plan's switch.
        self._doubted: np.ndarray | None = None
        self._doubting = False
        #: (rows, cols) float32 network collision probabilities, NaN = unknown.
        self.probabilities: np.ndarray | None = None
        #: Per-heading outputs (K, rows, cols) of the cells whose every heading is known
        #: (``_planes_valid``), kept from the first map change on: a later change inside them
        #: re-segments each heading's own influence only.
        self._planes: np.ndarray | None = None
        self._planes_valid: np.ndarray | None = None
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

    @property
    def consumes_bumps(self) -> bool:
        return self.params.confirm_radius > 0

    def on_bump(self, bump, pose: Pose) -> None:
        """With ``confirm_radius``, the bump confirms the prediction connected to it."""
        p = self.params
        if p.confirm_radius <= 0 or self.info is None or self.scores is None:
            return
        with self._lock:
            info = self.info
            near = disc_cells(info, bump.point, p.confirm_radius)
            win = CellWindow.around(near)
            local = np.zeros(win.shape, dtype=bool)
            rel = near - (win.row0, win.col0)
            local[rel[:, 0], rel[:, 1]] = True
            sl = win.slices
            s = np.nan_to_num(self.scores[sl], nan=0.0)
            predicted = local & (s >= p.confirm_min) & ~self._proven[sl]
            seed = disc_cells(info, bump.point, info.resolution * 1.5) - (win.row0, win.col0)
            seed = seed[(seed >= 0).all(axis=1) & (seed < win.shape).all(axis=1)]
            labels, _ = ndi_label(predicted, structure=np.ones((3, 3), dtype=bool))
            ids = np.unique(labels[seed[:, 0], seed[:, 1]])
            hit = np.isin(labels, ids[ids > 0])
            if not hit.any():
                return
            self._confirmed[sl] |= hit
            if self._relax_level is not None:
                self._found[sl] |= hit  # found again: as strict as before the relaxing
            self._refresh(win)

    def on_pose(self, pose: Pose, velocity: tuple[float, float], time: float) -> None:
        """Swap in a fine-tuned network if one is ready (between two control cycles), and
        with ``clear_swept`` take the cells under the robot's body as proven free."""
        self.poll_model()
        if not self.params.clear_swept or self.info is None or self.scores is None:
            return
        cells = disc_cells(self.info, pose[:2], self.params.swept_radius)
        new = cells[~self._proven[cells[:, 0], cells[:, 1]]]
        if len(new) == 0:
            return
        with self._lock:
            self._proven[new[:, 0], new[:, 1]] = True
            win = CellWindow.around(new)
            self._refresh(win)

    def relax(self) -> bool:
        """No path: from now on the predictions scoring at most the next of ``relax_levels``
        (all of them once those are spent: the network's, a fine-tuned one's, a confirmed
        one's) are not LETHAL: they cost the most a cell can short of an obstacle, so the
        planner crosses them when nothing else leads to the goal; what a bump meets since is
        confirmed and LETHAL again, until the planner finds no way once more and this softens
        it too (the bumper layer's marks and the collision limit stay). The map's occupied
        cells stay LETHAL. For the rest of this layer's life (not memory: a fresh navigator
        starts strict). True when some cost changed."""
        if self.scores is None or self._grid is None:
            return False
        with self._lock:
            was, s, lethal = self._still_strict()
            for level in (*self.params.relax_levels, math.inf):
                if level <= was:
                    continue
                self._relax_level = level
                if (lethal & (s <= level)).any():  # else the next level, in this same call
                    self._refresh(None)
                    return True
            # every level spent (no path again, say): what bumps confirmed since goes last
            if self._found.any():
                self._found[...] = False
                self._refresh(None)
                return True
        return False

    def _still_strict(self) -> tuple[float, np.ndarray, np.ndarray]:
        """(the level relaxed so far, or the threshold; the scores, NaN as 0; the predictions
        above it, which a next :meth:`relax` step may soften: not the map's cells, nor those a
        bump found since relaxing, which soften last)."""
        was = self.params.threshold if self._relax_level is None else self._relax_level
        s = np.nan_to_num(self.scores, nan=0.0)
        return was, s, (s > was) & (self._trinary != OCCUPIED) & ~self._found

    def relaxes_further(self) -> bool:
        """True while ``relax_levels`` leave predictions a next :meth:`relax` would soften."""
        if self.scores is None or self._relax_level == math.inf or not self.params.relax_levels:
            return False
        return bool(self._still_strict()[2].any() or self._found.any())

    # -- doubt: active confirmation of a short way ------------------------------------------------
    def _doubtable(self, index: tuple, scores: np.ndarray) -> np.ndarray:
        """Which of ``scores`` (the layer's strict scores at the grid ``index``: slices or
        cell arrays) may be doubted."""
        p = self.params
        s = np.nan_to_num(scores, nan=0.0)
        return (
            (s > p.threshold)
            & (s <= p.doubt_max)
            & (self._trinary[index] != OCCUPIED)
            & ~self._confirmed[index]
        )

    def doubt_detour(self) -> tuple[float, float] | None:
        p = self.params
        if p.doubt_max is None or self._relax_level is not None:
            return None
        return (p.doubt_ratio, p.doubt_margin)

    def what_if_doubted(self, on: bool) -> bool:
        if self.doubt_detour() is None or self.scores is None or self._grid is None:
            return False
        with self._lock:
            if on == self._doubting:
                return False
            full = (slice(None), slice(None))
            if on and not (self._doubtable(full, self.scores) & ~self._doubted).any():
                return False
            self._doubting = on
            self._refresh(None)
        return True

    def doubt(self, path: np.ndarray) -> bool:
        if self.doubt_detour() is None or self.scores is None or self.info is None:
            return False
        path = np.asarray(path, dtype=np.float64).reshape(-1, 2)
        if len(path) == 0:
            return False
        with self._lock:
            info = self.info
            robot = self.layered.robot_radius if self.layered else 0.3
            reach = robot + info.resolution + DOUBT_CORRIDOR
            rc = info.world_to_cell(densify(path, info.resolution / 2))
            rc = rc[info.in_bounds(rc)]
            swept = np.zeros(info.shape, dtype=bool)
            swept[rc[:, 0], rc[:, 1]] = True
            swept = disc_maximum(swept, disc_footprint(reach / info.resolution))
            full = (slice(None), slice(None))
            new = swept & self._doubtable(full, self.scores) & ~self._doubted
            if not new.any():
                return False
            self._doubted |= new
            self._refresh(CellWindow.around(np.argwhere(new)))
        return True

    @property
    def doubted(self) -> np.ndarray | None:
        """(rows, cols) bool: the predictions :meth:`doubt` softened (None before a map)."""
        return self._doubted

    @property
    def relaxed(self) -> bool:
        """Whether :meth:`relax` has softened predictions (any level)."""
        return self._relax_level is not None

    def speed_limit(self, pose: Pose) -> float | None:
        """``speed_limit`` while an unproven prediction (not a cell the map shows occupied)
        lies near the robot's footprint; ``doubt_speed`` while a doubted one it has not yet
        cleared or confirmed does."""
        p = self.params
        if p.speed_limit is None and p.doubt_speed is None:
            return None
        if self.scores is None or self.info is None:
            return None
        reach = (self.layered.robot_radius if self.layered else 0.3) + p.speed_limit_distance
        cells = disc_cells(self.info, pose[:2], reach)
        r, c = cells[:, 0], cells[:, 1]
        limits = []
        if p.speed_limit is not None:
            predicted = self._trinary[r, c] != OCCUPIED  # not what the map shows
            if np.any(predicted & (self.scores[r, c] > p.speed_limit_score)):
                limits.append(p.speed_limit)
        if p.doubt_speed is not None and self.doubt_detour() is not None:
            # doubted and still soft: not cleared (proven), confirmed, nor occupied on the map
            doubted = self._doubted[r, c]
            if doubted.any() and (doubted & self._doubtable((r, c), self.scores[r, c])).any():
                limits.append(p.doubt_speed)
        return min(limits) if limits else None

    def on_experience(
        self, example: CollisionExample, experience: Sequence[CollisionExample]
    ) -> None:
        """A bump starts a fine-tune of the current network on all the experience so far."""
        if self._learner is None or example.label != 1 or self._grid is None:
            return
        model = self.model  # loads the checkpoint (and its resolution) on first use
        if getattr(model, "orientation_free", False):
            model = self._configured  # its head is refitted on all the experience: no drift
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
        self._use(new)
        self._adapted = True
        return True

    # -- memory --------------------------------------------------------------------------------
    def state(self) -> dict[str, Any] | None:
        """The fine-tuned network (waiting for a fine-tune in progress) and the cells proven
        free; None while there is neither."""
        if self._learner is not None:
            self._learner.wait()
            self.poll_model()
        out: dict[str, Any] = {}
        if self._proven is not None and self._proven.any():
            out["proven_free"] = self._proven.copy()
        if self._confirmed is not None and self._confirmed.any():
            out["confirmed"] = self._confirmed.copy()
        if self._adapted:
            from navstack.learning.checkpoint import model_state

            out.update(resolution=self._model_resolution, **model_state(self.model))
        return out or None

    def restore(self, state: dict[str, Any]) -> None:
        """Take back the network, the proven-free and the confirmed cells of :meth:`state`."""
        masks = {}
        for key in ("proven_free", "confirmed"):
            mask = state.get(key)
            if mask is None:
                continue
            mask = np.asarray(mask)
            if self._proven is None or mask.shape != self._proven.shape or mask.dtype != bool:
                raise ValueError(
                    f"learned memory: {key} must be a bool grid of shape "
                    f"{None if self._proven is None else self._proven.shape}"
                )
            masks[key] = mask.copy()
        if masks:
            with self._lock:
                self._proven = masks.get("proven_free", self._proven)
                self._confirmed = masks.get("confirmed", self._confirmed)
                if self.scores is not None:
                    self._refresh(None)
        if "weights" in state:
            from navstack.learning.checkpoint import model_from_state

            try:
                resolution = float(state["resolution"])
            except (KeyError, TypeError, ValueError):
                raise ValueError("learned memory needs a 'resolution'") from None
            new = model_from_state(state, source=self.name)
            # the configured network; loading it now also brings its checkpoint's calibration
            base = self._configured if self._configured is not None else self.model
            if (new.model_type, new.input_size) != (base.model_type, base.input_size):
                raise ValueError(
                    f"learned memory holds a {new.model_type} network (input {new.input_size})"
                    f" but the layer runs a {base.model_type} (input {base.input_size}): "
                    "start without that memory or configure its network"
                )
            if self.params.online:
                self._check_online(new, "memory")
            self._use(new, resolution)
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

            path = model_folder(self.params)
            model, cfg = load_checkpoint(path)
            self._model = self._configured = model
            self._model_resolution = float(cfg.resolution)
            self._calibration = cfg.calibration
        return self._model

    @staticmethod
    def _check_online(model, source) -> None:
        """FieldError naming ``online`` when ``model`` is one a bump cannot teach: not a torch
        network (the numpy runtime of the student only runs it), or one whose parameters the
        fine-tune trains are frozen (a heading-free network's head)."""
        import torch

        if not isinstance(model, torch.nn.Module):
            trained = []
        elif getattr(model, "orientation_free", False):
            trained = list(model.head_parameters()) if hasattr(model, "head_parameters") else []
        else:
            trained = list(model.parameters())
        if not trained or not all(p.requires_grad for p in trained):
            raise FieldError(
                "online",
                f"{source}: a {type(model).__name__} has no trainable torch parameters to "
                "fine-tune (a heading-free network: its head); give a torch network (a "
                "checkpoint folder loads as one)",
            )

    def set_model(self, model, *, resolution: float | None = None) -> None:
        """Swap in a new network (atomically: between two updates) and re-segment the map; it
        is the layer's configured network from now on."""
        if self.params.online:
            self._check_online(model, "set_model")
        self._use(model, resolution)
        self._configured = model

    def _use(self, model, resolution: float | None = None) -> None:
        """Run ``model`` (a fine-tuned or remembered one: the configured network stays)."""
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
        self._proven = np.zeros(info.shape, dtype=bool)
        self._confirmed = np.zeros(info.shape, dtype=bool)
        self._found = np.zeros(info.shape, dtype=bool)
        self._doubted = np.zeros(info.shape, dtype=bool)

    def on_map(self, grid: OccupancyGrid) -> None:
        if self._proven is None or self._proven.shape != grid.info.shape:
            self.match_size(grid.info)  # used on its own, without a costmap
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
        from navstack.learning.segcache import segment_cached

        grid = self._grid
        self._planes = self._planes_valid = None  # a new map or network
        probs = segment_cached(
            grid,
            self.model,
            self._model_resolution,
            orientations=self.params.orientations,
            dtype="bf16" if self.params.bf16 else "float32",
            disk=self.params.cache,
        )
        self._trinary = grid.trinary()
        self._set_probabilities(probs.copy(), None)

    def _segment_changed(self, trinary: np.ndarray, changed: np.ndarray) -> None:
        """Re-segment only the cells the changed ones can influence (the receptive field):
        every heading of the grown window the first time a change lands there, afterwards
        each heading's own influenced outputs (``segment_changed``) on the kept planes."""
        from navstack.learning.segmentation import (
            influence_radius,
            segment_changed,
            segment_orientations,
        )

        k = self.params.orientations
        dtype = "bf16" if self.params.bf16 else "float32"
        r = influence_radius(int(self.model.input_size), k)
        cells = CellWindow.around(changed)
        win = cells.grow(r, trinary.shape)
        planes, valid = self._planes, self._planes_valid
        if planes is not None and valid[win.slices].all():
            segment_changed(self.model, trinary, cells, planes, dtype=dtype)
            part = planes[(slice(None), *win.slices)].max(axis=0)
        else:
            fresh = segment_orientations(
                self.model, trinary, orientations=k, window=win, dtype=dtype, known_only=True
            )
            if planes is None:
                planes = np.full((k, *trinary.shape), np.nan, dtype=np.float32)
                valid = np.zeros(trinary.shape, dtype=bool)
                self._planes, self._planes_valid = planes, valid
            planes[(slice(None), *win.slices)] = fresh
            valid[win.slices] = True
            part = fresh.max(axis=0)  # unknown cells: NaN in every plane, so here too
        probs = self.probabilities.copy()
        probs[win.slices] = part
        self._trinary = trinary
        self._set_probabilities(probs, win)

    def _set_probabilities(self, probs: np.ndarray, win: CellWindow | None) -> None:
        self.probabilities = probs.astype(np.float32)
        self.segmentations += 1
        self._refresh(win)

    def _refresh(self, win: CellWindow | None) -> None:
        """Scores and costs again from the probabilities, inside ``win`` (all when None)."""
        info = self._grid.info
        if win is None:
            win = CellWindow(0, info.height, 0, info.width)
        p = self.params
        radius = (self.layered.robot_radius if self.layered else 0.0) / info.resolution
        reach = math.ceil(radius) + 1 if p.graded else 0
        # the scores change inside win; graded costs up to the robot's radius around it
        outer = win.grow(reach, info.shape)
        ctx = outer.grow(reach, info.shape)
        sl = ctx.slices
        scores = layer_scores(self.probabilities[sl], self._trinary[sl], self._calibration)
        scores[self._proven[sl] & (self._trinary[sl] != OCCUPIED)] = 0.0
        confirmed = self._confirmed[sl] & (self._trinary[sl] != OCCUPIED)
        if p.confirm_lethal or not p.graded:
            scores[confirmed] = OCCUPIED_FLOOR - 1e-6  # found by a bump: lethal
            hard = None
        else:
            scores[confirmed] = np.maximum(scores[confirmed], p.threshold)
            hard = confirmed
        if self.scores is None or self.scores.shape != info.shape:
            self.scores = np.full(info.shape, np.nan, dtype=np.float32)
        self.scores[sl] = scores
        soft = None
        if self._relax_level is not None:  # crossed when nothing else leads to the goal
            sc = np.nan_to_num(scores, nan=0.0)
            soft = (sc > p.threshold) & (sc <= self._relax_level) & ~self._found[sl]
            soft &= self._trinary[sl] != OCCUPIED
        elif p.doubt_max is not None and (self._doubting or self._doubted[sl].any()):
            soft = self._doubtable(sl, scores)  # doubted, or all in a trial plan
            if not self._doubting:
                soft &= self._doubted[sl]
        if soft is not None and soft.any():
            scores = scores.copy()
            scores[soft] = p.threshold
            hard = soft if hard is None else hard | soft
        costs = scores_to_costs(
            scores,
            p.threshold,
            graded=p.graded,
            graded_min=p.graded_min,
            graded_cost=p.graded_cost,
            graded_full=p.graded_full,
            radius_cells=radius,
            hard=hard,
        )
        self._costs[outer.slices] = costs[outer.relative_to(ctx)]
        self.touch(window_to_bounds(info, outer))

    def update_costs(self, master: Costmap, bounds: Bounds) -> None:
        with self._lock:
            super().update_costs(master, bounds)

"""How good a collision model is where it is used: Table I metrics, calibration, and floor lost.

A *case* is one map with its truth: the robot's occupancy map, ground-truth labels
(COLLISION / FREE / IGNORE, DESIGN.md 4), the collidable cells the laser cannot see, the
floor the robot's centre can truly reach, and an oracle map of the true footprints. Cases
come from procedural worlds (:func:`world_case`: the map explored as the collection does) or
from files (:func:`file_case`: any ROS map with a truth map, e.g. the outside check's).

For each case the model is run exactly as the robot runs it, inside a learned costmap built
from a stack config (:func:`evaluate_cases`), and every valid cell of every case is pooled.
Three scores are compared: the map alone ("occupancy only": its trinary value), the
network's own probability ("network"), and the learned layer's score ("layer": calibrated,
with the map's occupied cells at 1). For each: precision and recall at 0.5 and at the
layer's operating threshold, precision with a one-cell tolerance, average precision, the
expected calibration error, and the recall of the cells only the robot's body meets (above or
below the laser's height). Beside them, the share of truly reachable floor that each costmap
forbids the robot's centre (lethal or inscribed after inflation): the laser map's, the
learned costmap's and the oracle's (true footprints, same inflation).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.ndimage as ndi

from navstack.config import CostmapConfig, PluginConfig, StackConfig, build_costmap
from navstack.costmap import blocked_mask, layer_class
from navstack.errors import ConfigError
from navstack.grid import OccupancyGrid
from navstack.learning.calibration import expected_calibration_error
from navstack.learning.metrics import UNKNOWN_SCORE, average_precision, precision_recall_at
from sims.geometry import rasterize
from sims.ground_truth import (
    COLLISION,
    FREE,
    IGNORE,
    collision_labels,
    obstacle_cells,
    reachable_free,
)
from sims.mapping import explore_world
from sims.robot import RobotSpec
from sims.world import World
from sims.worlds import generate_world, split_worlds

_EIGHT = np.ones((3, 3), dtype=bool)


@dataclass
class Case:
    """One map and its truth, all on the map's grid."""

    name: str
    grid: OccupancyGrid
    truth: np.ndarray  # int8 COLLISION / FREE / IGNORE
    hidden: np.ndarray  # bool: collidable cells the laser does not see
    reachable: np.ndarray  # bool: cells the robot centre can truly reach
    oracle: OccupancyGrid  # the true footprints as a map
    #: bool: collidable cells of objects the laser sees no part of (a low bed, a frameless
    #: glass partition): nothing in the map to predict them from. Glass panes set in walls and
    #: framed glass doors are parts of objects it sees. None when unknown (a case from files).
    unseen: np.ndarray | None = None


def world_case(world: World, *, resolution: float = 0.05, robot: RobotSpec = RobotSpec()) -> Case:
    """The case of a procedural world: its map explored as ``navstack world`` does."""
    grid = explore_world(world, seed=world.seed, resolution=resolution, robot=robot)
    info = grid.info
    obstacles = obstacle_cells(world, info, robot)
    seen = [p for p in world.parts() if p.laser_visible(robot.laser.height)]
    unseen = [
        p
        for item in world.items
        if not any(q.laser_visible(robot.laser.height) for q in item.parts)
        for p in item.parts
        if p.robot_collidable(robot.body_z_min, robot.body_z_max)
    ]
    oracle = OccupancyGrid(info=info, data=np.where(obstacles, 1.0, 0.0), meta={"kind": "oracle"})
    hidden = obstacles & ~rasterize(seen, info)
    return Case(
        name=world.name,
        grid=grid,
        truth=collision_labels(world, info, robot),
        hidden=hidden,
        reachable=reachable_free(world, info, obstacles, robot),
        oracle=oracle,
        unseen=rasterize(unseen, info) & hidden,
    )


def file_case(
    map_path: str | Path,
    truth_path: str | Path,
    hidden_path: str | Path | None = None,
    *,
    robot: RobotSpec = RobotSpec(),
) -> Case:
    """A case from files: a ROS map, its truth map (COLLISION occupied, FREE free, IGNORE
    unknown, as ``navstack world`` writes ``collision.yaml``) and optionally a map whose
    occupied cells are the collidable cells the laser cannot see."""
    from navstack.mapio import load_map
    from sims.ground_truth import grid_to_labels

    grid = load_map(map_path)
    truth_grid = load_map(truth_path)
    if truth_grid.info.shape != grid.info.shape:
        raise ConfigError(
            f"{truth_path}: truth grid {truth_grid.info.shape} differs from the map's "
            f"{grid.info.shape} ({map_path})"
        )
    truth = grid_to_labels(truth_grid)
    hidden = np.zeros(grid.info.shape, dtype=bool)
    if hidden_path is not None:
        hidden_grid = load_map(hidden_path)
        if hidden_grid.info.shape != grid.info.shape:
            raise ConfigError(f"{hidden_path}: grid differs from the map's ({map_path})")
        hidden = hidden_grid.occupied
    obstacles = truth != FREE
    distance = ndi.distance_transform_edt(~obstacles) * grid.info.resolution
    oracle = OccupancyGrid(info=grid.info, data=np.where(obstacles, 1.0, 0.0))
    return Case(
        name=Path(map_path).stem,
        grid=grid,
        truth=truth,
        hidden=hidden,
        reachable=(truth == FREE) & (distance > robot.radius),
        oracle=oracle,
    )


def learned_config(model: str | Path, base: StackConfig | None = None) -> StackConfig:
    """``base`` (default: static, learned, inflation with their defaults) with every learned
    layer using the checkpoint ``model``; a base without a learned layer gets one after the
    static layer."""
    learned = layer_class("learned")
    plugins = list((base or StackConfig()).costmap.plugins)
    if not any(p.type == "learned" for p in plugins):
        at = next((i + 1 for i, p in enumerate(plugins) if p.type == "static"), 0)
        plugins.insert(at, PluginConfig(name="learned_layer", type="learned", params=None))
    out = []
    for p in plugins:
        if p.type == "learned":
            params = p.params if p.params is not None else learned.Params()
            p = dataclasses.replace(p, params=dataclasses.replace(params, model=str(model)))
        out.append(p)
    base = base or StackConfig()
    return dataclasses.replace(base, costmap=dataclasses.replace(base.costmap, plugins=tuple(out)))


def _without_learned(costmap: CostmapConfig) -> CostmapConfig:
    return dataclasses.replace(
        costmap, plugins=tuple(p for p in costmap.plugins if p.type != "learned")
    )


def _forbidden(costmap: CostmapConfig, grid: OccupancyGrid, reachable: np.ndarray) -> float:
    lc = build_costmap(costmap, grid)
    lc.update()
    return float(np.count_nonzero(blocked_mask(lc.costs) & reachable) / max(reachable.sum(), 1))


@dataclass
class _Pool:
    """Per-cell arrays of the valid cells, gathered over cases."""

    y: list
    hidden: list
    seen_object: list
    near: list
    scores: dict

    @classmethod
    def empty(cls) -> _Pool:
        return cls([], [], [], [], {"occupancy_only": [], "network": [], "layer": []})


def _metrics(
    y: np.ndarray,
    s: np.ndarray,
    hidden: np.ndarray,
    seen_object: np.ndarray,
    near: np.ndarray,
    t: float,
) -> dict[str, float]:
    p5, r5 = precision_recall_at(y, s, 0.5)
    pt, rt = precision_recall_at(y, s, t)
    pred = s > t
    hid = y.astype(bool) & hidden
    hid_seen = hid & seen_object
    return {
        "precision": p5,
        "recall": r5,
        "precision_at_threshold": pt,
        "recall_at_threshold": rt,
        "precision_1cell_at_threshold": float(
            np.count_nonzero(pred & near) / max(np.count_nonzero(pred), 1)
        ),
        "hidden_recall_at_threshold": float(
            np.count_nonzero(pred & hid) / max(np.count_nonzero(hid), 1)
        ),
        # the part of it a map-only model can know of: hidden cells of objects the laser
        # sees some part of (a table top over its legs), not of objects it never sees
        "hidden_seen_object_recall_at_threshold": float(
            np.count_nonzero(pred & hid_seen) / max(np.count_nonzero(hid_seen), 1)
        ),
        "ap": average_precision(y, s),
        "ece": expected_calibration_error(s, y),
    }


def evaluate_cases(
    cases: list[Case],
    model: str | Path,
    *,
    config: StackConfig | None = None,
    label: str = "",
    progress: bool = True,
) -> dict:
    """Pooled and per-case metrics of the checkpoint ``model`` run as ``config``'s learned
    layer (see the module docstring), with the floor each costmap forbids."""
    from tqdm import tqdm

    from navstack.layers.learned import LearnedLayer

    config = learned_config(model, config)
    plain = _without_learned(config.costmap)
    threshold = next(p.params.threshold for p in config.costmap.plugins if p.type == "learned")
    pool, per_case = _Pool.empty(), []
    forbid = {"laser_map": [], "learned": [], "oracle": []}
    seg_time = 0.0
    for case in tqdm(cases, desc=f"evaluate {label}", unit="map", disable=not progress):
        t0 = time.perf_counter()
        lc = build_costmap(config, case.grid)
        lc.update()
        seg_time += time.perf_counter() - t0
        layer = next(la for la in lc.layers if isinstance(la, LearnedLayer))
        valid = case.truth != IGNORE
        y = (case.truth[valid] == COLLISION).astype(np.int64)
        near = ndi.binary_dilation(case.truth == COLLISION, structure=_EIGHT)[valid]
        scores = {
            "occupancy_only": case.grid.trinary()[valid],
            "network": layer.probabilities[valid],
            "layer": layer.scores[valid],
        }
        scores = {k: np.where(np.isnan(v), UNKNOWN_SCORE, v) for k, v in scores.items()}
        reach = case.reachable
        floor = {
            "laser_map": _forbidden(plain, case.grid, reach),
            "learned": float(
                np.count_nonzero(blocked_mask(lc.costs) & reach) / max(reach.sum(), 1)
            ),
            "oracle": _forbidden(plain, case.oracle, reach),
        }
        hidden = case.hidden[valid]
        seen_object = ~case.unseen[valid] if case.unseen is not None else np.ones_like(hidden)
        pool.y.append(y)
        pool.hidden.append(hidden)
        pool.seen_object.append(seen_object)
        pool.near.append(near)
        for k, v in scores.items():
            pool.scores[k].append(v)
        for k, v in floor.items():
            forbid[k].append((v, int(reach.sum())))
        per_case.append(
            {
                "name": case.name,
                "valid_cells": int(y.size),
                "collision_cells": int(y.sum()),
                "hidden_collision_cells": int(np.count_nonzero(y.astype(bool) & hidden)),
                "unseen_object_collision_cells": None
                if case.unseen is None
                else int(np.count_nonzero(y.astype(bool) & hidden & ~seen_object)),
                **{
                    k: _metrics(y, v, hidden, seen_object, near, threshold)
                    for k, v in scores.items()
                },
                "forbidden_floor": floor,
            }
        )
    y = np.concatenate(pool.y)
    hidden = np.concatenate(pool.hidden)
    seen_object = np.concatenate(pool.seen_object)
    near = np.concatenate(pool.near)
    return {
        "label": label,
        "cases": len(cases),
        "threshold": threshold,
        "valid_cells": int(y.size),
        "collision_cells": int(y.sum()),
        "hidden_collision_cells": int(np.count_nonzero(y.astype(bool) & hidden)),
        "unseen_object_collision_cells": None
        if any(case.unseen is None for case in cases)
        else int(np.count_nonzero(y.astype(bool) & hidden & ~seen_object)),
        **{
            k: _metrics(y, np.concatenate(v), hidden, seen_object, near, threshold)
            for k, v in pool.scores.items()
        },
        "forbidden_floor": {
            k: float(sum(f * n for f, n in v) / max(sum(n for _, n in v), 1))
            for k, v in forbid.items()
        },
        "segmentation_s": seg_time,
        "per_case": per_case,
    }


def evaluate_split(
    model: str | Path,
    split: str,
    *,
    config: StackConfig | None = None,
    resolution: float = 0.05,
    worlds: list[tuple[str, int]] | None = None,
    progress: bool = True,
) -> dict:
    """:func:`evaluate_cases` over the worlds of ``split`` (or the given ``worlds``)."""
    pairs = worlds if worlds is not None else split_worlds(split)
    cases = [world_case(generate_world(c, s), resolution=resolution) for c, s in pairs]
    result = evaluate_cases(cases, model, config=config, label=split, progress=progress)
    result["split"] = split
    return result


def map_metrics(probabilities: np.ndarray, truth: np.ndarray) -> dict[str, float]:
    """Precision and recall at 0.5 and AP of one (rows, cols) score map against its truth
    (unknown, NaN, scores 0.5)."""
    valid = truth != IGNORE
    y = (truth[valid] == COLLISION).astype(np.int64)
    s = np.where(np.isnan(probabilities), UNKNOWN_SCORE, probabilities)[valid]
    p, r = precision_recall_at(y, s, 0.5)
    return {"precision": p, "recall": r, "ap": average_precision(y, s)}


_METHODS = (
    ("occupancy_only", "occupancy only"),
    ("network", "network"),
    ("layer", "learned layer"),
)


def format_scores(result: dict) -> str:
    """Table I style in percent, the three scores side by side, then the floor forbidden."""
    t = result["threshold"]
    head = (
        f"{'':16} {'prec.':>6} {'recall':>6} {'AP':>6} {'ECE':>6} | at {t:.2f}: "
        f"{'prec.':>6} {'±1cell':>6} {'recall':>6} {'hidden':>6}"
    )
    rows = [head]
    marked = result["hidden_collision_cells"] > 0  # else no recall of hidden cells to give
    for key, name in _METHODS:
        s = result[key]
        hidden = f"{100 * s['hidden_recall_at_threshold']:6.2f}" if marked else f"{'n/a':>6}"
        rows.append(
            f"{name:16} {100 * s['precision']:6.2f} {100 * s['recall']:6.2f} "
            f"{100 * s['ap']:6.2f} {100 * s['ece']:6.2f} |          "
            f"{100 * s['precision_at_threshold']:6.2f} "
            f"{100 * s['precision_1cell_at_threshold']:6.2f} "
            f"{100 * s['recall_at_threshold']:6.2f} {hidden}"
        )
    f = result["forbidden_floor"]
    lay, occ = result["layer"], result["occupancy_only"]
    rows.append(
        f"reachable floor forbidden: laser map {100 * f['laser_map']:.1f}%, learned costmap "
        f"{100 * f['learned']:.1f}%, oracle {100 * f['oracle']:.1f}%"
    )
    rows.append(
        f"learned layer - occupancy only: AP {100 * (lay['ap'] - occ['ap']):+.1f} points "
        f"({result['cases']} {result['label']} maps, {result['valid_cells']} valid cells, "
        + (
            f"{result['hidden_collision_cells']} of {result['collision_cells']} collision cells "
            "hidden from the laser)"
            if marked
            else f"{result['collision_cells']} collision cells, none marked hidden from the "
            "laser: --hidden gives them)"
        )
    )
    unseen = result.get("unseen_object_collision_cells")
    if unseen is not None:
        rows.append(
            f"{unseen} of the hidden collision cells are on objects the laser sees no part of; "
            "hidden recall at the threshold on the others: learned layer "
            f"{100 * lay['hidden_seen_object_recall_at_threshold']:.1f}%"
        )
    return "\n".join(rows)


__all__ = [
    "Case",
    "evaluate_cases",
    "evaluate_split",
    "file_case",
    "format_scores",
    "learned_config",
    "map_metrics",
    "world_case",
]

"""An outside check: ground-truth collision maps of public Gazebo worlds, scored against their maps.

The AWS RoboMaker small house and bookstore are Gazebo worlds of furnished buildings whose
2D maps were made by a simulated TurtleBot3. Their collision geometry says what a round robot
(DESIGN.md 4: radius 0.275 m, body 0 to 1.1 m, laser at 0.30 m) would really hit, so it is a
ground truth the project never trains on. This script reads a checkout of such a world (the
project never stores its files; it reads the checkout it is given) and:

1. rasterises the collision geometry onto the map's grid (``sims.gazebo.collision_cells``):
   cells the body hits, cells the laser slice at 0.30 m meets, hidden = hit but not seen;
2. measures the frame alignment: the F1 overlap of the map's occupied cells with the cells
   where the laser-height slice meets a surface, over every integer-cell translation within
   ``--search`` cells (and, as a check only, small rotations); the best translation is
   applied when it beats zero offset by at least ``--min-gain`` F1 (``--offset`` overrides);
3. labels the ground truth by the project's wavefront (``sims.gazebo.truth_labels``, the same
   rule as ``sims.ground_truth.collision_labels``) from ``--free-point`` (map frame);
4. scores "occupancy only" (the map's trinary value as the collision score; the baseline of
   the paper's Table I) against it: precision and recall at 0.5 and average precision over
   the cells whose truth is not IGNORE.

Writes to ``--out``: truth.yaml/.pgm (COLLISION occupied, FREE free, IGNORE unknown, as
``sims.ground_truth.labels_to_grid``), hidden.yaml/.pgm (hidden collidable cells occupied,
else free), alignment.json, metrics.json and overlay.png. The truth maps are derived from the
world's geometry, so keep them out of the repository; ``--results DIR`` copies only the
small outputs (alignment.json, metrics.json, overlay.png) there.

``--map-source navstack`` scores a map navstack makes itself instead of the repository's (whose
bookstore map is warped against its world, so that no offset aligns it):
``sims.gazebo.rebuild_world`` rebuilds the world as a navstack world on a grid (the laser-height
cross-sections as parts the laser sees, the other collidable cells as parts only the robot
hits), ``sims.mapping.explore_world`` maps it with the project's laser mapping and default
``ExplorationParams``, seeded by ``--seed``, and the truth is labelled on the same cells. With
``--map`` the grid takes that map's resolution and cell lattice (else ``--resolution``, lattice
through 0, 0). Writes to ``--out``: map.yaml/.pgm (the navstack map, thresholds applied),
truth.yaml/.pgm, hidden.yaml/.pgm, metrics_navstack.json (the same scores, plus the rebuild's
part counts, its agreement with ``collision_cells``, the exploration's time and an alignment
check that the map lies in the world's frame) and overlay_navstack.png; ``--results`` copies
the last two.

Free points are the first pose of each repository's routes/route.yaml (map frame): the small
house (5.18, 1.50), the bookstore (-1.04, 5.24). (The bookstore README's "initial position"
(0.5, 1.0) lies within 0.275 m of a desk's collision mesh, so it cannot seed the wavefront.)

Reproduce (the mirrors lack some texture blobs, so extract only what the check reads; git
prints "invalid object" for the absent textures, harmlessly):

    for r in small-house bookstore; do
      d=/tmp/aws_${r/-/_}; mkdir -p $d
      git --git-dir=/work/.mirror/aws-robotics+aws-robomaker-$r-world/repo archive HEAD -- \
          worlds 'models/*/model.sdf' 'models/*/model.config' 'models/*/meshes/*_collision.DAE' \
          | tar -x -C $d
    done
    python experiments/outside_check.py --world-dir /tmp/aws_small_house \
        --world worlds/small_house.world --map /work/shared/maps/aws_small_house/map.yaml \
        --free-point 5.18 1.50 --out /tmp/outside/aws_small_house \
        --results experiments/results/outside/aws_small_house
    python experiments/outside_check.py --world-dir /tmp/aws_bookstore \
        --world worlds/bookstore.world --map /work/shared/maps/aws_bookstore/map.yaml \
        --free-point -1.04 5.24 --out /tmp/outside/aws_bookstore \
        --results experiments/results/outside/aws_bookstore
    for w in small_house:5.18,1.50 bookstore:-1.04,5.24; do
      n=${w%%:*}; p=${w#*:}
      python experiments/outside_check.py --map-source navstack --world-dir /tmp/aws_$n \
          --world worlds/$n.world --map /work/shared/maps/aws_$n/map.yaml \
          --free-point ${p%,*} ${p#*,} --name aws_$n --out /tmp/outside/aws_${n}_navstack \
          --results experiments/results/outside/aws_$n
    done
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import shutil
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from navstack.errors import NavstackError, ScenarioError  # noqa: E402
from navstack.grid import GridInfo, OccupancyGrid  # noqa: E402
from navstack.learning.metrics import average_precision, precision_recall_at  # noqa: E402
from navstack.mapio import load_map, save_map  # noqa: E402
from sims import gazebo  # noqa: E402
from sims.ground_truth import COLLISION, FREE, IGNORE, labels_to_grid  # noqa: E402
from sims.mapping import ExplorationParams, explore_world  # noqa: E402
from sims.robot import RobotSpec  # noqa: E402

SMALL_OUTPUTS = ("alignment.json", "metrics.json", "overlay.png")
NAVSTACK_OUTPUTS = ("metrics_navstack.json", "overlay_navstack.png")


# --------------------------------------------------------------------------- alignment


def _best(f1: np.ndarray, pad: int) -> tuple[int, int, float]:
    i, j = np.unravel_index(int(np.argmax(f1)), f1.shape)
    return int(i - pad), int(j - pad), float(f1[i, j])


def _tolerant_f1(occupied: np.ndarray, world: np.ndarray, cells: int = 1) -> float:
    """F1 where a cell matches when the other set has a cell within ``cells`` (8-connected)."""
    if not occupied.any() or not world.any():
        return 0.0
    p = float((occupied & gazebo.dilate(world, cells)).sum() / occupied.sum())
    r = float((world & gazebo.dilate(occupied, cells)).sum() / world.sum())
    return 2 * p * r / (p + r) if p + r else 0.0


def _outline(collisions, info: GridInfo, laser_height: float) -> np.ndarray:
    return gazebo.section_cells(collisions, info, laser_height)[0]


def measure_alignment(world, grid: OccupancyGrid, args) -> dict:
    """F1 of the map's occupied cells with the laser-height outline over translations (and
    small rotations, as a check), plus per-quadrant best translations (a warped map shows
    different ones)."""
    info, pad = grid.info, args.search
    occ = grid.occupied
    big = gazebo.padded_grid(info, pad)
    outline = _outline(world.collisions, big, args.laser_height)
    f1 = gazebo.translation_f1(occ, outline, pad)
    dr, dc, best = _best(f1, pad)
    zero = float(f1[pad, pad])

    def on_map(dr_: int, dc_: int) -> np.ndarray:
        return outline[pad - dr_ : pad - dr_ + info.height, pad - dc_ : pad - dc_ + info.width]

    # Quadrants about the centre of the geometry: each part of the map on its own.
    lo, hi = world.bounds()
    centre = info.world_to_cell(np.array([[(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2]]))[0]
    rows, cols = np.mgrid[0 : info.height, 0 : info.width]
    quadrants = {}
    for name, sel in (
        ("south_west", (rows < centre[0]) & (cols < centre[1])),
        ("south_east", (rows < centre[0]) & (cols >= centre[1])),
        ("north_west", (rows >= centre[0]) & (cols < centre[1])),
        ("north_east", (rows >= centre[0]) & (cols >= centre[1])),
    ):
        m = occ & sel
        fq = gazebo.translation_f1(occ, outline, pad, region=sel)
        qa, qb, qbest = _best(fq, pad)
        quadrants[name] = {
            "occupied_cells": int(m.sum()),
            "best_dr": qa,
            "best_dc": qb,
            "f1_best": round(qbest, 4),
            "f1_zero": round(float(fq[pad, pad]), 4),
        }

    rotations = []
    for deg in np.arange(-args.rotate, args.rotate + 1e-9, args.rotate_step):
        if abs(deg) < 1e-9:
            rotations.append({"degrees": 0.0, "dr": dr, "dc": dc, "f1": round(best, 4)})
            continue
        rot = gazebo.rotated(world.collisions, math.radians(deg))
        fr = gazebo.translation_f1(occ, _outline(rot, big, args.laser_height), pad)
        a, b, v = _best(fr, pad)
        rotations.append({"degrees": round(float(deg), 3), "dr": a, "dc": b, "f1": round(v, 4)})
    best_rot = max(rotations, key=lambda r: r["f1"])

    if args.offset == "auto":
        apply = (dr, dc) if best - zero >= args.min_gain else (0, 0)
        rule = f"best translation if its F1 beats zero offset by >= {args.min_gain}"
    elif args.offset == "none":
        apply, rule = (0, 0), "--offset none"
    else:
        a, b = (int(v) for v in args.offset.split(","))
        apply, rule = (a, b), f"--offset {args.offset}"
    spread = max(
        (max(abs(q["best_dr"] - dr), abs(q["best_dc"] - dc)) for q in quadrants.values()
         if q["occupied_cells"]),
        default=0,
    )  # fmt: skip
    return {
        "score": "F1 of the map's occupied cells with the cells where the laser-height slice "
        "meets a collision surface (sims.gazebo.section_cells outline)",
        "convention": "the map shows world point p at p + (dc, dr) cells; the truth is "
        "rasterised on sims.gazebo.shifted_grid(map grid, dr, dc)",
        "laser_height": args.laser_height,
        "resolution": info.resolution,
        "search_cells": pad,
        "f1_zero": round(zero, 4),
        "f1_zero_within_1_cell": round(_tolerant_f1(occ, on_map(0, 0)), 4),
        "best": {
            "dr": dr,
            "dc": dc,
            "dx_m": round(dc * info.resolution, 4),
            "dy_m": round(dr * info.resolution, 4),
            "f1": round(best, 4),
            "f1_within_1_cell": round(_tolerant_f1(occ, on_map(dr, dc)), 4),
        },
        "applied": {
            "dr": apply[0],
            "dc": apply[1],
            "dx_m": round(apply[1] * info.resolution, 4),
            "dy_m": round(apply[0] * info.resolution, 4),
            "rule": rule,
        },
        "quadrants": quadrants,
        "quadrants_agree": spread <= 1,
        "quadrant_spread_cells": int(spread),
        "warning": None
        if spread <= 1
        else (
            f"the quadrants' best translations differ by up to {spread} cells from the "
            "global one: the map is not a rigid copy of the world (a warped SLAM map), so "
            "no single offset aligns it and cell-wise scores against this truth are unreliable"
        ),
        "rotation_check": {
            "about": "world origin",
            "best": best_rot,
            "all": rotations,
        },
    }


# --------------------------------------------------------------------------- scoring


def occupancy_scores(grid: OccupancyGrid, truth: np.ndarray) -> dict:
    """Occupancy only: the map's trinary value (free 0, unknown 0.5, occupied 1) as the
    collision score of every cell whose truth is not IGNORE."""
    valid = truth != IGNORE
    labels = (truth[valid] == COLLISION).astype(np.int64)
    scores = grid.trinary()[valid].astype(np.float64)
    p, r = precision_recall_at(labels, scores, 0.5)
    return {
        "precision": round(float(p), 4),
        "recall": round(float(r), 4),
        "ap": round(float(average_precision(labels, scores)), 4),
        "n_valid": int(valid.sum()),
        "n_positive": int(labels.sum()),
    }


def world_truth(world, grid: OccupancyGrid, dr: int, dc: int, args):
    """(cells, labels) of the world on the map's cells, the geometry moved by (dr, dc)."""
    info = gazebo.shifted_grid(grid.info, dr, dc)
    cells = gazebo.collision_cells(
        world,
        info,
        body=(args.body_bottom, args.body_top),
        laser_height=args.laser_height,
        ground_clearance=args.ground_clearance,
    )
    # The free point is in the map frame, i.e. on the map's own grid.
    rc = grid.info.world_to_cell(np.array([args.free_point]))[0]
    point = info.cell_to_world(rc[None])[0]
    try:
        labels = gazebo.truth_labels(cells.collidable, info, tuple(point), args.radius)
    except ScenarioError:
        x, y = args.free_point
        raise ScenarioError(
            f"{args.map}: --free-point ({x:g}, {y:g}) (map frame, offset ({dr}, {dc}) cells) is "
            f"off the map or within {args.radius:g} m of collision geometry of {args.world}"
        ) from None
    return cells, labels


def counts(cells: gazebo.CollisionCells, labels: np.ndarray) -> dict:
    collision = labels == COLLISION
    hidden = cells.hidden
    n_coll = int(collision.sum())
    return {
        "collidable_cells": int(cells.collidable.sum()),
        "laser_visible_cells": int(cells.laser_visible.sum()),
        "hidden_cells": int(hidden.sum()),
        "collision_cells": n_coll,
        "free_cells": int((labels == FREE).sum()),
        "hidden_collision_cells": int((collision & hidden).sum()),
        "share_collision_hidden": round(float((collision & hidden).sum()) / max(n_coll, 1), 4),
    }


# --------------------------------------------------------------------------- picture


def overlay(path: Path, grid: OccupancyGrid, labels, cells, free_point, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    info = grid.info
    occ, unknown = grid.occupied, grid.unknown
    collision = labels == COLLISION
    hidden = cells.hidden
    img = np.ones((*info.shape, 3))
    img[unknown] = (0.86, 0.86, 0.86)
    img[labels == FREE] = (1.0, 1.0, 1.0)
    img[(labels == IGNORE) & cells.collidable] = (0.93, 0.85, 0.70)  # unreachable geometry
    layers = [
        (
            collision & ~hidden & ~occ,
            (0.15, 0.45, 1.0),
            "truth COLLISION, laser-visible, not in map",
        ),
        (collision & hidden & ~occ, (0.95, 0.15, 0.75), "truth COLLISION, hidden from laser"),
        (occ & ~collision, (0.0, 0.0, 0.0), "map occupied, not truth COLLISION"),
        (occ & collision & ~hidden, (0.0, 0.65, 0.2), "map occupied = truth COLLISION"),
        (occ & collision & hidden, (0.55, 0.0, 0.45), "map occupied = hidden COLLISION"),
    ]
    for mask, colour, _ in layers:
        img[mask] = colour
    rows = np.flatnonzero((cells.collidable | occ).any(axis=1))
    cols = np.flatnonzero((cells.collidable | occ).any(axis=0))
    m = 10
    r0, r1 = max(rows.min() - m, 0), min(rows.max() + m, info.height - 1)
    c0, c1 = max(cols.min() - m, 0), min(cols.max() + m, info.width - 1)
    res = info.resolution
    extent = (
        info.origin_x + c0 * res,
        info.origin_x + (c1 + 1) * res,
        info.origin_y + r0 * res,
        info.origin_y + (r1 + 1) * res,
    )
    w, h = extent[1] - extent[0], extent[3] - extent[2]
    fig, ax = plt.subplots(figsize=(min(14.0, 0.55 * w + 2.0), min(12.0, 0.55 * h + 2.5)))
    ax.imshow(img[r0 : r1 + 1, c0 : c1 + 1], origin="lower", extent=extent, interpolation="nearest")
    ax.plot(*free_point, marker="*", color="gold", markeredgecolor="k", markersize=14)
    handles = [Patch(color=c, label=t) for _, c, t in layers]
    handles += [
        Patch(color=(0.93, 0.85, 0.70), label="collidable, unreachable (IGNORE)"),
        Patch(color=(0.86, 0.86, 0.86), label="map unknown, IGNORE"),
    ]
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.06), ncol=2, fontsize=8)
    ax.set_title(title, fontsize=10)
    ax.set_xlabel("x (m, map frame)")
    ax.set_ylabel("y (m)")
    fig.tight_layout()
    fig.savefig(path, dpi=90, bbox_inches="tight")
    plt.close(fig)


# --------------------------------------------------------------------------- navstack maps


def _robot(args: argparse.Namespace) -> RobotSpec:
    """The project's robot (sims.robot.RobotSpec) with this run's radius, body and laser."""
    base = RobotSpec()
    return dataclasses.replace(
        base,
        radius=args.radius,
        body_z_min=args.body_bottom,
        body_z_max=args.body_top,
        laser=dataclasses.replace(base.laser, height=args.laser_height),
    )


def run_navstack(args: argparse.Namespace) -> dict:
    """--map-source navstack: rebuild the world (sims.gazebo.rebuild_world), explore it with
    sims.mapping.explore_world as the project's own worlds are (default ExplorationParams,
    seeded), and score that map against the truth on the same cells."""
    t0 = time.time()
    name = args.name or args.out.name
    world = load_gazebo(args)
    body = (args.body_bottom, args.body_top)
    ref = load_map(args.map) if args.map else None
    resolution = ref.info.resolution if ref else args.resolution
    align = (ref.info.origin_x, ref.info.origin_y) if ref else (0.0, 0.0)
    info = gazebo.rebuild_grid(
        world, resolution, body=body, ground_clearance=args.ground_clearance, align=align
    )
    t = time.time()
    rebuilt = gazebo.rebuild_world(
        world,
        info,
        tuple(args.free_point),
        name=name,
        body=body,
        laser_height=args.laser_height,
        ground_clearance=args.ground_clearance,
    )
    rebuild_s = time.time() - t
    cells = rebuilt.cells
    try:
        labels = gazebo.truth_labels(cells.collidable, info, tuple(args.free_point), args.radius)
    except ScenarioError:
        x, y = args.free_point
        raise ScenarioError(
            f"{args.world}: --free-point ({x:g}, {y:g}) is off the world's grid or within "
            f"{args.radius:g} m of its collision geometry"
        ) from None
    robot = _robot(args)
    agreement = gazebo.rebuild_agreement(rebuilt, robot)

    t = time.time()
    local = explore_world(rebuilt.world, seed=args.seed, resolution=resolution, robot=robot)
    explore_s = time.time() - t
    grid = rebuilt.to_gazebo(local)

    args.out.mkdir(parents=True, exist_ok=True)
    save_map(grid.classified(), args.out / "map.yaml")
    save_map(labels_to_grid(labels, info), args.out / "truth.yaml")
    save_map(
        OccupancyGrid(info=info, data=cells.hidden.astype(np.float32)), args.out / "hidden.yaml"
    )

    # the map is made in the world's own frame: the best translation should be zero
    check = argparse.Namespace(**{**vars(args), "rotate": 0.0, "offset": "none"})
    alignment = measure_alignment(world, grid, check)
    occ, free, unknown = grid.occupied, grid.free, grid.unknown
    metrics = {
        "world": name,
        "world_file": args.world,
        "map_source": "navstack",
        "map": "map.yaml: sims.mapping.explore_world of the world rebuilt by "
        "sims.gazebo.rebuild_world (laser-visible cross-section pieces, hidden cells as "
        "parts the laser does not see)",
        "free_point_map_frame": list(args.free_point),
        "grid": {
            "resolution": info.resolution,
            "width": info.width,
            "height": info.height,
            "origin": [round(info.origin_x, 6), round(info.origin_y, 6)],
            "lattice_of": str(args.map) if args.map else None,
        },
        "robot": {
            "radius": args.radius,
            "body": [args.body_bottom, args.body_top],
            "ground_clearance": args.ground_clearance,
            "laser_height": args.laser_height,
        },
        "collisions": len(world.collisions),
        "static_collisions": sum(c.static for c in world.collisions),
        "open_sections": list(cells.open_sections),
        "skipped": world.skipped,
        "notes": [n.replace(str(args.world_dir), "WORLD_DIR") for n in world.notes],
        "rebuild": {**rebuilt.counts, "seconds": round(rebuild_s, 2)},
        "rebuild_agreement": agreement,
        "exploration": {
            "seed": args.seed,
            "poses": int(local.meta.get("exploration_poses", 0)),
            "seconds": round(explore_s, 1),
            "params": dataclasses.asdict(ExplorationParams()),
        },
        "map_cells": {
            "occupied": int(occ.sum()),
            "free": int(free.sum()),
            "unknown": int(unknown.sum()),
            "neither": int((~occ & ~free & ~unknown).sum()),
        },
        "alignment_check": {
            "f1_zero": alignment["f1_zero"],
            "f1_zero_within_1_cell": alignment["f1_zero_within_1_cell"],
            "best": alignment["best"],
            "quadrants_agree": alignment["quadrants_agree"],
        },
        **counts(cells, labels),
        "occupancy_only": occupancy_scores(grid, labels),
        "false_positives": false_positives(grid, labels),
    }
    (args.out / "metrics_navstack.json").write_text(json.dumps(metrics, indent=2) + "\n")
    o = metrics["occupancy_only"]
    title = (
        f"{name}: truth from {args.world}; map by navstack laser mapping of the rebuilt world "
        f"(seed {args.seed}, {metrics['exploration']['poses']} poses); "
        f"P {o['precision']:.3f} R {o['recall']:.3f} AP {o['ap']:.3f}"
    )
    overlay(args.out / "overlay_navstack.png", grid, labels, cells, args.free_point, title)
    if args.results:
        args.results.mkdir(parents=True, exist_ok=True)
        for f in NAVSTACK_OUTPUTS:
            shutil.copy2(args.out / f, args.results / f)
    metrics["seconds"] = round(time.time() - t0, 1)
    return {"alignment": alignment, "metrics": metrics}


def false_positives(grid: OccupancyGrid, labels: np.ndarray) -> dict:
    """Map-occupied cells whose truth is FREE, and how many of them touch (8-connected) a
    COLLISION cell: a laser return that range noise put into the free cell beside a surface."""
    fp = grid.occupied & (labels == FREE)
    near = fp & gazebo.dilate(labels == COLLISION, 1)
    return {
        "cells": int(fp.sum()),
        "beside_collision": int(near.sum()),
        "share_beside_collision": round(float(near.sum()) / max(int(fp.sum()), 1), 4),
    }


def report_navstack(result: dict) -> str:
    m = result["metrics"]
    o, rb, ag, ex = m["occupancy_only"], m["rebuild"], m["rebuild_agreement"], m["exploration"]
    fp = m["false_positives"]
    col, vis = ag["collidable"], ag["laser_visible"]
    b = m["alignment_check"]["best"]
    return "\n".join(
        [
            f"{m['world']} (navstack map): {m['collisions']} collisions, {m['seconds']} s",
            f"  rebuilt: {rb['parts']} parts ({rb['visible_pieces']} cross-section pieces, "
            f"{rb['sheet_strips']} sheet strips, {rb['hidden_rectangles']} hidden rectangles), "
            f"{rb['seconds']} s",
            f"  agreement with collision_cells: collidable {col['only_rebuilt']} extra / "
            f"{col['only_gazebo']} missing of {col['cells']}; laser-visible "
            f"{vis['only_rebuilt']} extra / {vis['only_gazebo']} missing of {vis['cells']}; "
            f"labels equal: {ag['labels_equal']}",
            f"  explored: {ex['poses']} poses, seed {ex['seed']}, {ex['seconds']} s; map F1 "
            f"{m['alignment_check']['f1_zero']:.3f} at offset 0, best at ({b['dr']}, {b['dc']})",
            f"  cells: collidable {m['collidable_cells']}, laser-visible "
            f"{m['laser_visible_cells']}, hidden {m['hidden_cells']}; COLLISION "
            f"{m['collision_cells']}, of which hidden {m['hidden_collision_cells']} "
            f"({100 * m['share_collision_hidden']:.1f} %)",
            f"  occupancy only: precision {o['precision']:.3f}, recall {o['recall']:.3f}, "
            f"AP {o['ap']:.3f} over {o['n_valid']} cells ({o['n_positive']} COLLISION); "
            f"{fp['cells']} occupied cells are FREE, {fp['beside_collision']} of them beside "
            "a COLLISION cell",
        ]
    )


# --------------------------------------------------------------------------- main


def parse_args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--world-dir", type=Path, required=True, help="checkout of the world repo")
    ap.add_argument("--world", required=True, help="world file, relative to --world-dir")
    ap.add_argument(
        "--model-dir",
        type=Path,
        action="append",
        default=[],
        help="extra model directories (GAZEBO_MODEL_PATH); WORLD_DIR/models is always searched",
    )
    ap.add_argument(
        "--map-source",
        choices=("repo", "navstack"),
        default="repo",
        help="repo: score the world's own map (--map); navstack: rebuild the world from its "
        "collision geometry, map it with navstack's laser mapping and score that map",
    )
    ap.add_argument(
        "--map",
        type=Path,
        help="the world's ROS map yaml (required for --map-source repo; with navstack, "
        "optional: the rebuilt grid then takes its resolution and cell lattice)",
    )
    ap.add_argument(
        "--free-point", type=float, nargs=2, required=True, metavar=("X", "Y"),
        help="a point the robot can stand on, map frame (seeds the wavefront)",
    )  # fmt: skip
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--results", type=Path, help="copy alignment/metrics/overlay here")
    ap.add_argument("--name", help="world name for the outputs (default: the --out folder name)")
    ap.add_argument("--offset", default="auto", help="auto, none, or DR,DC cells")
    ap.add_argument("--search", type=int, default=40, help="translation search, +- cells")
    ap.add_argument("--min-gain", type=float, default=0.02)
    ap.add_argument("--rotate", type=float, default=3.0, help="rotation check, +- degrees")
    ap.add_argument("--rotate-step", type=float, default=0.5)
    ap.add_argument("--laser-height", type=float, default=gazebo.LASER_HEIGHT)
    ap.add_argument("--body-bottom", type=float, default=gazebo.BODY_BAND[0])
    ap.add_argument("--body-top", type=float, default=gazebo.BODY_BAND[1])
    ap.add_argument("--ground-clearance", type=float, default=gazebo.GROUND_CLEARANCE)
    ap.add_argument("--radius", type=float, default=0.275)
    ap.add_argument("--seed", type=int, default=0, help="navstack: exploration seed")
    ap.add_argument(
        "--resolution", type=float, default=0.05, help="navstack without --map: cell size, m"
    )
    args = ap.parse_args(argv)
    if args.map_source == "repo" and args.map is None:
        ap.error("--map is required with --map-source repo")
    return args


def load_gazebo(args: argparse.Namespace) -> gazebo.GazeboWorld:
    return gazebo.load_world(
        args.world_dir / args.world,
        [args.world_dir / "models", *args.model_dir],
        search_roots=[args.world_dir],
    )


def run(args: argparse.Namespace) -> dict:
    if args.map_source == "navstack":
        return run_navstack(args)
    t0 = time.time()
    name = args.name or args.out.name
    world = load_gazebo(args)
    grid = load_map(args.map)
    alignment = measure_alignment(world, grid, args)
    dr, dc = alignment["applied"]["dr"], alignment["applied"]["dc"]
    cells, labels = world_truth(world, grid, dr, dc, args)

    args.out.mkdir(parents=True, exist_ok=True)
    save_map(labels_to_grid(labels, grid.info), args.out / "truth.yaml")
    hidden = OccupancyGrid(info=grid.info, data=cells.hidden.astype(np.float32))
    save_map(hidden, args.out / "hidden.yaml")

    metrics = {
        "world": name,
        "world_file": args.world,
        "map": str(args.map),
        "free_point_map_frame": list(args.free_point),
        "offset_applied_cells": [dr, dc],
        "robot": {
            "radius": args.radius,
            "body": [args.body_bottom, args.body_top],
            "ground_clearance": args.ground_clearance,
            "laser_height": args.laser_height,
        },
        "collisions": len(world.collisions),
        "static_collisions": sum(c.static for c in world.collisions),
        "open_sections": list(cells.open_sections),
        "skipped": world.skipped,
        "notes": [n.replace(str(args.world_dir), "WORLD_DIR") for n in world.notes],
        **counts(cells, labels),
        "occupancy_only": occupancy_scores(grid, labels),
    }
    if (dr, dc) != (0, 0):
        cells0, labels0 = world_truth(world, grid, 0, 0, args)
        metrics["at_zero_offset"] = {
            **counts(cells0, labels0),
            "occupancy_only": occupancy_scores(grid, labels0),
        }
    alignment["world"] = name
    (args.out / "alignment.json").write_text(json.dumps(alignment, indent=2) + "\n")
    (args.out / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
    b = alignment["best"]
    title = (
        f"{name}: truth from {args.world} on {args.map.name}; offset applied ({dr}, {dc}) cells; "
        f"best F1 {b['f1']:.3f} at ({b['dr']}, {b['dc']}), {alignment['f1_zero']:.3f} at 0"
    )
    overlay(args.out / "overlay.png", grid, labels, cells, args.free_point, title)
    if args.results:
        args.results.mkdir(parents=True, exist_ok=True)
        for f in SMALL_OUTPUTS:
            shutil.copy2(args.out / f, args.results / f)
    metrics["seconds"] = round(time.time() - t0, 1)
    return {"alignment": alignment, "metrics": metrics}


def report(result: dict) -> str:
    if result["metrics"].get("map_source") == "navstack":
        return report_navstack(result)
    a, m = result["alignment"], result["metrics"]
    o = m["occupancy_only"]
    q = ", ".join(f"{k} ({v['best_dr']},{v['best_dc']})" for k, v in a["quadrants"].items())
    rot = a["rotation_check"]["best"]
    lines = [
        f"{m['world']}: {m['collisions']} collisions ({len(m['open_sections'])} open at the laser "
        f"height), {m['seconds']} s",
        f"  alignment: F1 {a['f1_zero']:.3f} at offset 0; best {a['best']['f1']:.3f} at "
        f"(dr, dc) = ({a['best']['dr']}, {a['best']['dc']}) cells; applied "
        f"({a['applied']['dr']}, {a['applied']['dc']}); quadrants {q}; best rotation "
        f"{rot['degrees']} deg (F1 {rot['f1']:.3f})",
        f"  cells: collidable {m['collidable_cells']}, laser-visible {m['laser_visible_cells']}, "
        f"hidden {m['hidden_cells']}; COLLISION {m['collision_cells']}, of which hidden "
        f"{m['hidden_collision_cells']} ({100 * m['share_collision_hidden']:.1f} %)",
        f"  occupancy only: precision {o['precision']:.3f}, recall {o['recall']:.3f}, "
        f"AP {o['ap']:.3f} over {o['n_valid']} cells ({o['n_positive']} COLLISION)",
    ]
    if a.get("warning"):
        lines.append(f"  WARNING: {a['warning']}")
    if "at_zero_offset" in m:
        z = m["at_zero_offset"]["occupancy_only"]
        lines.append(
            f"  (at offset 0: precision {z['precision']:.3f}, recall {z['recall']:.3f}, "
            f"AP {z['ap']:.3f})"
        )
    return "\n".join(lines)


def main(argv=None) -> int:
    args = parse_args(argv)
    try:
        result = run(args)
    except NavstackError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(report(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())

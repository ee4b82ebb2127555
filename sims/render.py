"""Pictures of worlds and maps (matplotlib, Agg): what is there, what the laser saw, the truth."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Circle, Polygon

from navstack.grid import GridInfo, OccupancyGrid
from sims.ground_truth import COLLISION, FREE
from sims.robot import RobotSpec
from sims.world import World

VISIBLE_COLOUR = "#404040"
HIDDEN_COLOUR = "#d62728"
GLASS_COLOUR = "#17becf"


def draw_parts(ax, world: World, robot: RobotSpec = RobotSpec()) -> None:
    """True footprints: seen by the laser in grey, hit-but-unseen in red, glass in cyan."""
    for part in world.parts():
        if part.transparent:
            colour, alpha = GLASS_COLOUR, 0.8
        elif part.laser_visible(robot.laser.height):
            colour, alpha = VISIBLE_COLOUR, 0.9
        elif part.robot_collidable(robot.body_z_min, robot.body_z_max):
            colour, alpha = HIDDEN_COLOUR, 0.35
        else:
            continue
        if part.kind == "circle":
            patch = Circle(part.points[0], part.radius, color=colour, alpha=alpha, lw=0)
        else:
            patch = Polygon(np.asarray(part.points), closed=True, color=colour, alpha=alpha, lw=0)
        ax.add_patch(patch)
    ax.set_xlim(0, world.width)
    ax.set_ylim(0, world.height)
    ax.set_aspect("equal")


def extent(info: GridInfo) -> tuple[float, float, float, float]:
    """imshow extent (left, right, bottom, top) of a grid with yaw 0."""
    w, h = info.size_m
    return (info.origin_x, info.origin_x + w, info.origin_y, info.origin_y + h)


def occupancy_image(grid: OccupancyGrid) -> np.ndarray:
    """(rows, cols) grey levels like map_saver: free white, occupied black, unknown grey."""
    img = np.full(grid.info.shape, 0.8, dtype=np.float32)
    img[grid.free] = 1.0
    img[grid.occupied] = 0.0
    return img


def missed_cells(labels: np.ndarray, occupancy: OccupancyGrid) -> np.ndarray:
    """(rows, cols) bool: true collision cells the occupancy map shows as free or unknown."""
    return (labels == COLLISION) & ~occupancy.occupied


def render_world(
    world: World,
    occupancy: OccupancyGrid,
    labels: np.ndarray,
    path: str | Path,
    robot: RobotSpec = RobotSpec(),
) -> None:
    """Side by side: true footprints, the occupancy map, ground truth with the laser's misses."""
    info = occupancy.info
    ext = extent(info)
    fig, axes = plt.subplots(1, 3, figsize=(15, 5.4))
    draw_parts(axes[0], world, robot)
    axes[0].set_title("true footprints (red: hit but unseen)")
    axes[1].imshow(
        occupancy_image(occupancy),
        cmap="gray",
        vmin=0,
        vmax=1,
        origin="lower",
        extent=ext,
        interpolation="nearest",
    )
    axes[1].set_title("occupancy map (2D laser)")
    gt = np.full((*info.shape, 3), 0.8, dtype=np.float32)
    gt[labels == FREE] = 1.0
    gt[labels == COLLISION] = 0.0
    miss = missed_cells(labels, occupancy)
    gt[miss] = (0.84, 0.15, 0.16)
    axes[2].imshow(gt, origin="lower", extent=ext, interpolation="nearest")
    n_coll = int((labels == COLLISION).sum())
    frac = miss.sum() / max(n_coll, 1)
    axes[2].set_title(f"ground truth (red: missed by the laser, {100 * frac:.0f}%)")
    for ax in axes:
        ax.set_xlim(ext[0], ext[1])
        ax.set_ylim(ext[2], ext[3])
        ax.set_xlabel("x [m]")
    axes[0].set_ylabel("y [m]")
    fig.suptitle(f"{world.name} ({world.category})")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def draw_map(ax, world: World, occupancy: OccupancyGrid, robot: RobotSpec) -> None:
    """The occupancy map with the true footprints drawn over it."""
    ax.imshow(
        occupancy_image(occupancy),
        cmap="gray",
        vmin=0,
        vmax=1,
        origin="lower",
        extent=extent(occupancy.info),
        interpolation="nearest",
        alpha=0.8,
    )
    draw_parts(ax, world, robot)


def render_run(world: World, occupancy: OccupancyGrid, rec, path, robot: RobotSpec = RobotSpec()):
    """One run: map, true footprints, global path, driven trajectory and bump points."""
    fig, ax = plt.subplots(figsize=(7, 7 * world.height / max(world.width, 1e-9) + 0.6))
    draw_map(ax, world, occupancy, robot)
    if len(rec.global_path):
        ax.plot(
            rec.global_path[:, 0],
            rec.global_path[:, 1],
            "--",
            color="#1f77b4",
            lw=1.2,
            label="last global path",
        )
    tr = rec.trajectory
    if len(tr):
        ax.plot(tr[:, 0], tr[:, 1], "-", color="#2ca02c", lw=2, label="driven")
    ax.plot(*rec.start[:2], "o", color="#2ca02c", ms=8, label="start")
    ax.plot(*rec.goal[:2], "*", color="#ff7f0e", ms=14, label="goal")
    if rec.collision_points:
        pts = np.asarray(rec.collision_points)
        ax.plot(pts[:, 0], pts[:, 1], "x", color="#d62728", ms=10, mew=2.5, label="bumps")
    ax.set_title(
        f"run {rec.run}: {rec.outcome} ({rec.reason}), {rec.collisions} collisions, "
        f"{rec.time_s:.0f} s"
    )
    ax.legend(loc="upper right", fontsize=7, framealpha=0.8)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def render_run_animation(world, occupancy, rec, path, robot: RobotSpec = RobotSpec()) -> None:
    """A GIF of the run: the robot's disc moving along its trajectory, bumps as they happen."""
    from matplotlib.animation import FuncAnimation, PillowWriter

    fig, ax = plt.subplots(figsize=(6, 6 * world.height / max(world.width, 1e-9) + 0.4))
    draw_map(ax, world, occupancy, robot)
    (trail,) = ax.plot([], [], "-", color="#2ca02c", lw=2)
    (plan,) = ax.plot([], [], "--", color="#1f77b4", lw=1)
    (hits,) = ax.plot([], [], "x", color="#d62728", ms=9, mew=2)
    disc = Circle((0, 0), robot.radius, fill=False, color="#2ca02c", lw=1.5)
    ax.add_patch(disc)
    frames = rec.frames or [(rec.trajectory, rec.global_path, rec.collision_points)]

    def draw(k):
        tr, gp, bp = frames[k]
        trail.set_data(tr[:, 0], tr[:, 1])
        if len(gp):
            plan.set_data(gp[:, 0], gp[:, 1])
        if bp:
            b = np.asarray(bp)
            hits.set_data(b[:, 0], b[:, 1])
        disc.center = (tr[-1, 0], tr[-1, 1])
        return trail, plan, hits, disc

    anim = FuncAnimation(fig, draw, frames=len(frames), blit=False)
    anim.save(path, writer=PillowWriter(fps=10))
    plt.close(fig)

"""Pictures of worlds and maps (matplotlib, Agg): what is there, what the laser saw, the truth."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Circle, Polygon  # noqa: E402

from navstack.grid import GridInfo, OccupancyGrid  # noqa: E402
from sims.ground_truth import COLLISION, FREE  # noqa: E402
from sims.robot import RobotSpec  # noqa: E402
from sims.worlds import World  # noqa: E402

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
    axes[1].imshow(occupancy_image(occupancy), cmap="gray", vmin=0, vmax=1, origin="lower",
                   extent=ext, interpolation="nearest")
    axes[1].set_title("occupancy map (2D laser)")
    gt = np.full(info.shape + (3,), 0.8, dtype=np.float32)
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

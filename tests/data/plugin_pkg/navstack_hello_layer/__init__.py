"""Minimal third-party costmap layers, installed by the tests through the entry points.

``HelloLayer`` marks the cell at a configured point LETHAL; ``TallyLayer`` counts the scans it
is given and keeps every bump point, and remembers both across runs (its ``state``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from navstack.costmap import LETHAL_OBSTACLE, NO_INFORMATION, Costmap, Layer


@dataclass(frozen=True)
class HelloParams:
    x: float = 0.0
    y: float = 0.0


class HelloLayer(Layer):
    """Marks the one cell containing (x, y)."""

    type_name = "hello"
    Params = HelloParams

    def update_costs(self, master: Costmap, bounds) -> None:
        own = np.full(master.costs.shape, NO_INFORMATION, dtype=np.uint8)
        rc = master.world_to_cell(np.array([[self.params.x, self.params.y]]))
        if master.in_bounds(rc)[0]:
            own[rc[0, 0], rc[0, 1]] = LETHAL_OBSTACLE
        self.combine_into(master, bounds, own)


class TallyLayer(Layer):
    """Counts scans and keeps every bump point; both are its memory."""

    type_name = "tally"

    def __init__(self, params=None, **kwargs) -> None:
        super().__init__(params, **kwargs)
        self.scans = 0
        self.bumps: list[list[float]] = []

    def on_scan(self, pose, scan) -> None:
        self.scans += 1

    def on_bump(self, bump, pose) -> None:
        self.bumps.append([float(bump.point[0]), float(bump.point[1])])

    def state(self) -> dict:
        return {"scans": self.scans, "bumps": np.array(self.bumps).reshape(-1, 2)}

    def restore(self, state: dict) -> None:
        self.scans = int(state["scans"])
        self.bumps = np.asarray(state["bumps"]).tolist()

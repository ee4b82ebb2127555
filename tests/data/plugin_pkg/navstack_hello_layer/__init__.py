"""A minimal third-party costmap layer: marks the cell at a configured point LETHAL."""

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

"""Static layer: the occupancy map as costs (Nav2 ``StaticLayer``)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from navstack.costmap import (
    FREE_SPACE,
    LETHAL_OBSTACLE,
    NO_INFORMATION,
    Bounds,
    CostLayer,
)
from navstack.grid import GridInfo, OccupancyGrid


@dataclass(frozen=True)
class StaticParams:
    """Parameters of the static layer.

    track_unknown_space: unknown map cells become NO_INFORMATION (else FREE_SPACE), as in Nav2.
    """

    track_unknown_space: bool = True


def occupancy_to_costs(grid: OccupancyGrid, *, track_unknown_space: bool = True) -> np.ndarray:
    """(rows, cols) uint8 costs of an occupancy map with map_server trinary semantics.

    Occupied -> LETHAL_OBSTACLE, free -> FREE_SPACE; unknown and cells between the thresholds
    -> NO_INFORMATION, or FREE_SPACE when not tracking unknown space.
    """
    unknown_cost = NO_INFORMATION if track_unknown_space else FREE_SPACE
    costs = np.full(grid.info.shape, unknown_cost, dtype=np.uint8)
    costs[grid.free] = FREE_SPACE
    costs[grid.occupied] = LETHAL_OBSTACLE
    return costs


class StaticLayer(CostLayer):
    """Writes the occupancy map into the master; the master grid is the map's grid.

    The default combination ``true_overwrite`` copies every cell, unknown included (Nav2's
    ``updateWithTrueOverwrite``): the map's unknown is information, not a lack of opinion.
    Any other combination works as for every layer (see ``navstack.costmap.COMBINATIONS``).
    """

    type_name = "static"
    Params = StaticParams
    default_combination = "true_overwrite"

    def __init__(
        self,
        params: StaticParams | None = None,
        *,
        name: str | None = None,
        combination: str | None = None,
        enabled: bool = True,
    ) -> None:
        super().__init__(params, name=name, combination=combination, enabled=enabled)
        self._grid: OccupancyGrid | None = None

    @property
    def grid(self) -> OccupancyGrid | None:
        """The occupancy map shown by this layer."""
        return self._grid

    def match_size(self, info: GridInfo) -> None:
        super().match_size(info)
        if self._grid is not None and self._grid.info == info:
            self._load(self._grid)

    def on_map(self, grid: OccupancyGrid) -> None:
        self._load(grid)

    def _load(self, grid: OccupancyGrid) -> None:
        self._grid = grid
        self._costs = occupancy_to_costs(grid, track_unknown_space=self.params.track_unknown_space)
        self.touch(Bounds.of_info(grid.info))

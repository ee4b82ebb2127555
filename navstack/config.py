"""The stack config (Nav2 style): costmap layers, planner, controller, smoother, behaviours.

A config YAML becomes the frozen :class:`StackConfig` here, through the one converter in
:mod:`navstack.schema` (unknown keys with did-you-mean, wrong types, values out of range, all
named by file and key path). Past this point code never reads a dict.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

from navstack.behavior import BehaviorParams
from navstack.costmap import COMBINATIONS, Combination, LayeredCostmap, create_layer, layer_class
from navstack.errors import ConfigError, FieldError
from navstack.grid import OccupancyGrid
from navstack.limits import check_finite_fields, quote
from navstack.planning.dijkstra import PlannerParams
from navstack.planning.dwa import DwaParams
from navstack.planning.smoother import SmootherParams
from navstack.schema import (
    convert,
    from_dict,
    join_path,
    locate,
    read_yaml_file,
    unknown_key_error,
)

# -- costmap section ---------------------------------------------------------------------------
_PLUGIN_KEYS = ("name", "type", "enabled", "combination")


@dataclass(frozen=True)
class PluginConfig:
    """One costmap layer: its name, registered ``type``, and the layer class's own params.

    In YAML the layer's parameters sit beside ``name`` and ``type``::

        - {name: inflation_layer, type: inflation, inflation_radius: 0.55}
    """

    name: str
    type: str
    enabled: bool = True
    combination: Combination | None = None
    params: Any = None

    @classmethod
    def from_config(cls, data: Any, *, path: str, source: str) -> PluginConfig:
        """Parse ``{name, type, enabled?, combination?, **params}``; params by the layer class."""
        if not isinstance(data, Mapping):
            raise ConfigError(
                f"{locate(source, path)}: expected a mapping with 'type', got {quote(data)}"
            )
        if "type" not in data:
            raise ConfigError(f"{locate(source, join_path(path, 'type'))}: missing key")
        type_name = convert(str, data["type"], path=join_path(path, "type"), source=source)
        layer_cls = layer_class(type_name, locate(source, join_path(path, "type")))
        name = convert(
            str, data.get("name", type_name), path=join_path(path, "name"), source=source
        )
        enabled = convert(
            bool, data.get("enabled", True), path=join_path(path, "enabled"), source=source
        )
        combination = convert(
            Combination | None,
            data.get("combination"),
            path=join_path(path, "combination"),
            source=source,
        )
        rest = {k: v for k, v in data.items() if k not in _PLUGIN_KEYS}
        param_names = [f.name for f in dataclasses.fields(layer_cls.Params) if f.init]
        for key in rest:
            if key not in param_names:
                raise unknown_key_error(key, [*_PLUGIN_KEYS, *param_names], path, source)
        params = from_dict(layer_cls.Params, rest, path=path, source=source)
        params = _resolve_paths(params, source)
        return cls(
            name=name, type=type_name, enabled=enabled, combination=combination, params=params
        )


def _resolve_paths(params: Any, source: str) -> Any:
    """Relative paths named in the Params' ``path_fields`` are relative to the config file,
    as map_server resolves a map's image against its yaml."""
    names = getattr(type(params), "path_fields", ())
    base = Path(source).parent
    if not names or not Path(source).is_file():
        return params
    changes = {}
    for name in names:
        value = getattr(params, name)
        if isinstance(value, str) and value and not Path(value).is_absolute():
            changes[name] = str(base / value)
    return dataclasses.replace(params, **changes) if changes else params


def _default_plugins() -> tuple[PluginConfig, ...]:
    return tuple(
        PluginConfig(name=f"{t}_layer", type=t, params=layer_class(t).Params())
        for t in ("static", "inflation")
    )


@dataclass(frozen=True)
class CostmapConfig:
    """Layered costmap: robot radius (m), update rate (Hz) and the layers in order."""

    robot_radius: float = 0.275
    #: Added to the radius for costs (Nav2's footprint_padding): covers the up to half a cell
    #: by which a rasterised obstacle or the robot's own cell can be nearer than it looks.
    footprint_padding: float = 0.03
    update_frequency: float = 5.0
    plugins: tuple[PluginConfig, ...] = field(default_factory=_default_plugins)

    @property
    def padded_radius(self) -> float:
        """The radius the costmap and the controller plan with."""
        return self.robot_radius + self.footprint_padding

    def __post_init__(self) -> None:
        check_finite_fields(self)
        if not self.robot_radius > 0:
            raise FieldError("robot_radius", f"must be > 0, got {self.robot_radius}")
        if not self.footprint_padding >= 0:
            raise FieldError("footprint_padding", f"must be >= 0, got {self.footprint_padding}")
        if not self.update_frequency > 0:
            raise FieldError("update_frequency", f"must be > 0, got {self.update_frequency}")
        names = [p.name for p in self.plugins]
        for i, n in enumerate(names):
            if n in names[:i]:
                raise FieldError(f"plugins[{i}].name", f"{quote(n)} is used twice")


@dataclass(frozen=True)
class StackConfig:
    """The whole stack: costmap, global planner, local controller, smoother, behaviour tree."""

    costmap: CostmapConfig = field(default_factory=CostmapConfig)
    planner: PlannerParams = field(default_factory=PlannerParams)
    controller: DwaParams = field(default_factory=DwaParams)
    smoother: SmootherParams = field(default_factory=SmootherParams)
    behavior: BehaviorParams = field(default_factory=BehaviorParams)
    #: Keys of earlier versions and where they went (answered instead of "unknown key").
    moved_keys: ClassVar[dict[str, str]] = {
        "bumper_persist_across_runs": "whether memory persists across runs is the "
        "scenario's setting now: memory: {across_runs: true|false}"
    }

    def __post_init__(self) -> None:
        # One control loop: the smoother steps (and the back-up is sampled) once per cycle.
        if abs(self.smoother.rate_hz - self.controller.controller_frequency) > 1e-9:
            raise FieldError(
                "smoother.rate_hz",
                f"({self.smoother.rate_hz}) must equal "
                f"controller.controller_frequency ({self.controller.controller_frequency})",
            )


def config_from_dict(data: Any, source: str = "<config>") -> StackConfig:
    """Validate already-parsed YAML data into a :class:`StackConfig`."""
    return from_dict(StackConfig, data, path="", source=source)


def load_config(path: str | Path) -> StackConfig:
    """Read a stack config YAML file; every error is a ConfigError naming the file."""
    return config_from_dict(read_yaml_file(path, "config"), str(path))


def build_costmap(config: StackConfig | CostmapConfig, grid: OccupancyGrid) -> LayeredCostmap:
    """The layered costmap a config describes, on ``grid``'s cells, with ``grid`` as its map."""
    costmap = config.costmap if isinstance(config, StackConfig) else config
    layers = [
        create_layer(p.type, p.name, p.params, combination=p.combination, enabled=p.enabled)
        for p in costmap.plugins
    ]
    return LayeredCostmap(grid.info, layers, robot_radius=costmap.padded_radius, occupancy=grid)


__all__ = [
    "COMBINATIONS",
    "CostmapConfig",
    "PluginConfig",
    "StackConfig",
    "build_costmap",
    "config_from_dict",
    "load_config",
]

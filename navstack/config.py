"""Stack config: YAML -> typed, validated, frozen dataclasses (Nav2 style).

YAML becomes dataclasses here and nowhere else. :func:`from_dict` converts a mapping into any
dataclass by its type hints; an unknown key names its path and the closest valid key, a wrong
type says what was expected::

    configs/x.yaml: costmap.plugins[1].inflation_radiuss: unknown key
        (did you mean inflation_radius?)
    configs/x.yaml: costmap.resolution: expected float, got 'abc'
"""

from __future__ import annotations

import dataclasses
import difflib
import re
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, TypeVar

import yaml

from navstack.behavior import BehaviorParams
from navstack.costmap import COMBINATIONS, LayeredCostmap, create_layer, layer_class
from navstack.errors import ConfigError
from navstack.grid import OccupancyGrid
from navstack.planning.astar import AStarParams
from navstack.planning.dwa import DwaParams
from navstack.planning.smoother import SmootherParams

T = TypeVar("T")

_TYPE_NAMES = {bool: "bool", int: "int", float: "float", str: "str", type(None): "null"}


def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


def _where(source: str, path: str) -> str:
    return f"{source}: {path}" if path else source


def _type_name(tp: Any) -> str:
    if tp in _TYPE_NAMES:
        return _TYPE_NAMES[tp]
    origin = typing.get_origin(tp)
    if origin is Literal:
        return "one of " + ", ".join(repr(a) for a in typing.get_args(tp))
    if origin in (typing.Union, types.UnionType):
        return " | ".join(_type_name(a) for a in typing.get_args(tp))
    if origin in (tuple, list):
        return "a list"
    if dataclasses.is_dataclass(tp) or origin in (dict, Mapping):
        return "a mapping"
    return getattr(tp, "__name__", str(tp))


def _unknown_key(key: Any, valid: list[str], path: str, source: str) -> ConfigError:
    close = difflib.get_close_matches(str(key), valid, n=1)
    hint = f"did you mean {close[0]}?" if close else f"valid keys: {', '.join(valid) or 'none'}"
    return ConfigError(f"{_where(source, _join(path, str(key)))}: unknown key ({hint})")


def _construct(cls: type[T], kwargs: dict[str, Any], path: str, source: str) -> T:
    """Build the dataclass; its own validation errors get the file and key path."""
    try:
        return cls(**kwargs)
    except (ConfigError, ValueError) as exc:
        msg = str(exc)
        first = re.split(r"[\s:.\[]", msg, maxsplit=1)[0]
        names = {f.name for f in dataclasses.fields(cls)}
        if path and (msg.startswith(f"{path}.") or msg.startswith(f"{path}:")):
            where = f"{source}: {msg}"
        elif first in names:
            where = f"{source}: {_join(path, msg)}"
        else:
            where = f"{_where(source, path)}: {msg}"
        raise ConfigError(where) from None


def from_dict(cls: type[T], data: Any, *, path: str = "", source: str = "<config>") -> T:
    """Convert ``data`` (a mapping, or None for all defaults) into the dataclass ``cls``.

    Handles nested dataclasses, tuples and lists, Optional and unions, Literal, bool, int, float
    (an int is accepted for a float, a bool is never an int) and str. A dataclass may define a
    classmethod ``from_config(data, *, path, source)`` to parse itself (plugins do).
    """
    custom = cls.__dict__.get("from_config")
    if custom is not None:
        return cls.from_config(data, path=path, source=source)
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise ConfigError(f"{_where(source, path)}: expected a mapping, got {data!r}")
    hints = typing.get_type_hints(cls)
    fields = [f for f in dataclasses.fields(cls) if f.init]
    valid = [f.name for f in fields]
    for key in data:
        if key not in valid:
            raise _unknown_key(key, valid, path, source)
    kwargs: dict[str, Any] = {}
    for f in fields:
        sub = _join(path, f.name)
        if f.name in data:
            kwargs[f.name] = convert(hints[f.name], data[f.name], path=sub, source=source)
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise ConfigError(
                f"{_where(source, sub)}: missing key (expected {_type_name(hints[f.name])})"
            )
    return _construct(cls, kwargs, path, source)


def convert(tp: Any, value: Any, *, path: str, source: str) -> Any:
    """Check and convert one YAML ``value`` to the type hint ``tp``; ConfigError if it fails."""

    def fail() -> ConfigError:
        return ConfigError(f"{_where(source, path)}: expected {_type_name(tp)}, got {value!r}")

    if tp is Any:
        return value
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        return from_dict(tp, value, path=path, source=source)
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        if value is None:
            if type(None) in args:
                return None
            raise fail()
        options = [a for a in args if a is not type(None)]
        if len(options) == 1:
            return convert(options[0], value, path=path, source=source)
        for option in options:
            try:
                return convert(option, value, path=path, source=source)
            except ConfigError:
                continue
        raise fail()
    if origin is Literal:
        for a in args:
            if type(a) is type(value) and a == value:
                return value
        close = difflib.get_close_matches(str(value), [str(a) for a in args], n=1)
        hint = f" (did you mean {close[0]}?)" if close else ""
        raise ConfigError(f"{_where(source, path)}: expected {_type_name(tp)}, got {value!r}{hint}")
    if origin in (tuple, list):
        if not isinstance(value, (list, tuple)):
            raise fail()
        if origin is tuple and args and not (len(args) == 2 and args[1] is Ellipsis):
            if len(value) != len(args):
                raise ConfigError(
                    f"{_where(source, path)}: expected a list of {len(args)} items, got {value!r}"
                )
            items = [
                convert(a, v, path=f"{path}[{i}]", source=source)
                for i, (a, v) in enumerate(zip(args, value, strict=True))
            ]
        else:
            item = args[0] if args else Any
            items = [
                convert(item, v, path=f"{path}[{i}]", source=source) for i, v in enumerate(value)
            ]
        return tuple(items) if origin is tuple else items
    if origin in (dict, Mapping):
        if not isinstance(value, Mapping):
            raise fail()
        kt, vt = args if args else (Any, Any)
        return {
            convert(kt, k, path=path, source=source): convert(
                vt, v, path=_join(path, str(k)), source=source
            )
            for k, v in value.items()
        }
    if tp is bool:
        if isinstance(value, bool):
            return value
        raise fail()
    if tp is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        raise fail()
    if tp is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        raise fail()
    if tp is str:
        if isinstance(value, str):
            return value
        raise fail()
    if tp is Path:
        if isinstance(value, str):
            return Path(value)
        raise fail()
    if tp is type(None):
        if value is None:
            return None
        raise fail()
    if isinstance(tp, type) and isinstance(value, tp):
        return value
    raise fail()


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
    combination: Literal["max", "overwrite", "max_skip_unknown"] | None = None
    params: Any = None

    @classmethod
    def from_config(cls, data: Any, *, path: str, source: str) -> PluginConfig:
        """Parse ``{name, type, enabled?, combination?, **params}``; params by the layer class."""
        if not isinstance(data, Mapping):
            raise ConfigError(
                f"{_where(source, path)}: expected a mapping with 'type', got {data!r}"
            )
        if "type" not in data:
            raise ConfigError(f"{_where(source, _join(path, 'type'))}: missing key")
        type_name = convert(str, data["type"], path=_join(path, "type"), source=source)
        layer_cls = layer_class(type_name, _where(source, _join(path, "type")))
        name = convert(str, data.get("name", type_name), path=_join(path, "name"), source=source)
        enabled = convert(
            bool, data.get("enabled", True), path=_join(path, "enabled"), source=source
        )
        combination = convert(
            Literal["max", "overwrite", "max_skip_unknown"] | None,
            data.get("combination"),
            path=_join(path, "combination"),
            source=source,
        )
        rest = {k: v for k, v in data.items() if k not in _PLUGIN_KEYS}
        param_names = [f.name for f in dataclasses.fields(layer_cls.Params) if f.init]
        for key in rest:
            if key not in param_names:
                raise _unknown_key(key, [*_PLUGIN_KEYS, *param_names], path, source)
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
        if not self.robot_radius > 0:
            raise ConfigError(f"robot_radius must be > 0, got {self.robot_radius}")
        if self.footprint_padding < 0:
            raise ConfigError(f"footprint_padding must be >= 0, got {self.footprint_padding}")
        if not self.update_frequency > 0:
            raise ConfigError(f"update_frequency must be > 0, got {self.update_frequency}")
        names = [p.name for p in self.plugins]
        for i, n in enumerate(names):
            if n in names[:i]:
                raise ConfigError(f"plugins[{i}].name: {n!r} is used twice")


@dataclass(frozen=True)
class StackConfig:
    """The whole stack: costmap, global planner, local controller, smoother, behaviour tree."""

    costmap: CostmapConfig = field(default_factory=CostmapConfig)
    planner: AStarParams = field(default_factory=AStarParams)
    controller: DwaParams = field(default_factory=DwaParams)
    smoother: SmootherParams = field(default_factory=SmootherParams)
    behavior: BehaviorParams = field(default_factory=BehaviorParams)
    #: Keep bumper marks between runs (saved next to the map, reloaded on start).
    bumper_persist_across_runs: bool = False

    def __post_init__(self) -> None:
        # One control loop: the smoother steps (and the back-up is sampled) once per cycle.
        if abs(self.smoother.rate_hz - self.controller.controller_frequency) > 1e-9:
            raise ConfigError(
                f"smoother.rate_hz ({self.smoother.rate_hz}) must equal "
                f"controller.controller_frequency ({self.controller.controller_frequency})"
            )


# -- YAML --------------------------------------------------------------------------------------
class _Loader(yaml.SafeLoader):
    """SafeLoader that reads ``1e-3`` as a float (YAML 1.2) and rejects duplicate keys."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(
        r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
        |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
        |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
        |[-+]?\.(?:inf|Inf|INF)
        |\.(?:nan|NaN|NAN))$""",
        re.X,
    ),
    list("-+0123456789."),
)


def _construct_mapping(loader: _Loader, node: yaml.MappingNode) -> dict[Any, Any]:
    loader.flatten_mapping(node)
    out: dict[Any, Any] = {}
    for key_node, value_node in node.value:
        key = loader.construct_object(key_node, deep=True)
        if key in out:
            mark = key_node.start_mark
            raise yaml.constructor.ConstructorError(None, None, f"duplicate key {key!r}", mark)
        out[key] = loader.construct_object(value_node, deep=True)
    return out


_Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


def parse_yaml(text: str, source: str) -> Any:
    """YAML text -> Python data; syntax errors become ConfigError naming file and line."""
    try:
        return yaml.load(text, Loader=_Loader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        problem = getattr(exc, "problem", None) or str(exc)
        if mark is not None:
            raise ConfigError(
                f"{source}:{mark.line + 1}:{mark.column + 1}: invalid YAML: {problem}"
            ) from None
        raise ConfigError(f"{source}: invalid YAML: {problem}") from None


def config_from_dict(data: Any, source: str = "<config>") -> StackConfig:
    """Validate already-parsed YAML data into a :class:`StackConfig`."""
    return from_dict(StackConfig, data, path="", source=source)


def load_config(path: str | Path) -> StackConfig:
    """Read a stack config YAML file; every error is a ConfigError naming the file."""
    source = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{source}: no such config file") from None
    except OSError as exc:
        raise ConfigError(f"{source}: cannot read config: {exc.strerror}") from None
    return config_from_dict(parse_yaml(text, source), source)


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
    "convert",
    "from_dict",
    "load_config",
    "parse_yaml",
]

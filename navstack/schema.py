"""YAML -> typed, validated, frozen dataclasses: the one converter every file format uses.

:func:`from_dict` converts a mapping into any dataclass by its type hints; an unknown key names
its path and the closest valid key, a wrong type says what was expected, and a value a
dataclass refuses (:class:`~navstack.errors.FieldError`) is named by its full path::

    configs/x.yaml: costmap.plugins[1].inflation_radiuss: unknown key
        (did you mean inflation_radius?)
    configs/x.yaml: costmap.resolution: expected float, got 'abc'
    configs/x.yaml: controller.sim_time must be > 0, got -1.0

Stack configs (:mod:`navstack.config`), layer parameters and scenario files all go through it.
"""

from __future__ import annotations

import dataclasses
import difflib
import re
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Literal, TypeVar

import yaml

from navstack.errors import ConfigError, FieldError

T = TypeVar("T")

_TYPE_NAMES = {bool: "bool", int: "int", float: "float", str: "str", type(None): "null"}


def join_path(path: str, key: str) -> str:
    """``path.key``, or ``key`` at the top level."""
    return f"{path}.{key}" if path else key


def locate(source: str, path: str) -> str:
    """``source: path``, or ``source`` at the top level: how every error message starts."""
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


def unknown_key_error(key: Any, valid: list[str], path: str, source: str) -> ConfigError:
    """The error for an unknown key: its path and the closest valid key (or all of them)."""
    close = difflib.get_close_matches(str(key), valid, n=1)
    hint = f"did you mean {close[0]}?" if close else f"valid keys: {', '.join(valid) or 'none'}"
    return ConfigError(f"{locate(source, join_path(path, str(key)))}: unknown key ({hint})")


def _construct(cls: type[T], kwargs: dict[str, Any], path: str, source: str) -> T:
    """Build the dataclass; a :class:`FieldError` from its checks gets the file and key path."""
    try:
        return cls(**kwargs)
    except FieldError as exc:
        raise ConfigError(f"{locate(source, join_path(path, exc.key))} {exc.problem}") from None
    except (ConfigError, ValueError) as exc:
        raise ConfigError(f"{locate(source, path)}: {exc}") from None


def from_dict(cls: type[T], data: Any, *, path: str = "", source: str = "<config>") -> T:
    """Convert ``data`` (a mapping, or None for all defaults) into the dataclass ``cls``.

    Handles nested dataclasses, tuples and lists, Optional and unions, Literal, bool, int, float
    (an int is accepted for a float, a bool is never an int) and str. A dataclass may define a
    classmethod ``from_config(data, *, path, source)`` to parse itself (plugins do), and a
    ClassVar ``moved_keys`` ({old key: where it went}) to answer keys it no longer has.
    """
    custom = cls.__dict__.get("from_config")
    if custom is not None:
        return cls.from_config(data, path=path, source=source)
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise ConfigError(f"{locate(source, path)}: expected a mapping, got {data!r}")
    hints = typing.get_type_hints(cls)
    fields = [f for f in dataclasses.fields(cls) if f.init]
    valid = [f.name for f in fields]
    moved = getattr(cls, "moved_keys", {})
    for key in data:
        if key in moved:
            where = locate(source, join_path(path, str(key)))
            raise ConfigError(f"{where}: no longer a key here ({moved[key]})")
        if key not in valid:
            raise unknown_key_error(key, valid, path, source)
    kwargs: dict[str, Any] = {}
    for f in fields:
        sub = join_path(path, f.name)
        if f.name in data:
            kwargs[f.name] = convert(hints[f.name], data[f.name], path=sub, source=source)
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise ConfigError(
                f"{locate(source, sub)}: missing key (expected {_type_name(hints[f.name])})"
            )
    return _construct(cls, kwargs, path, source)


def convert(tp: Any, value: Any, *, path: str, source: str) -> Any:
    """Check and convert one YAML ``value`` to the type hint ``tp``; ConfigError if it fails."""

    def fail() -> ConfigError:
        return ConfigError(f"{locate(source, path)}: expected {_type_name(tp)}, got {value!r}")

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
        raise ConfigError(f"{locate(source, path)}: expected {_type_name(tp)}, got {value!r}{hint}")
    if origin in (tuple, list):
        if not isinstance(value, (list, tuple)):
            raise fail()
        if origin is tuple and args and not (len(args) == 2 and args[1] is Ellipsis):
            if len(value) != len(args):
                raise ConfigError(
                    f"{locate(source, path)}: expected a list of {len(args)} items, got {value!r}"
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
                vt, v, path=join_path(path, str(k)), source=source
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


def read_yaml_file(path: str | Path, what: str = "config") -> Any:
    """Parsed YAML of a file; a missing or unreadable file is a ConfigError naming it."""
    source = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{source}: no such {what} file") from None
    except OSError as exc:
        raise ConfigError(f"{source}: cannot read {what}: {exc.strerror}") from None
    return parse_yaml(text, source)


__all__ = [
    "convert",
    "from_dict",
    "join_path",
    "locate",
    "parse_yaml",
    "read_yaml_file",
    "unknown_key_error",
]

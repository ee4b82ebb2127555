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
import math
import re
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Literal, TypeVar

import yaml

from navstack.errors import ConfigError, FieldError, NavstackError
from navstack.limits import MAX_YAML_BYTES, MAX_YAML_DEPTH, MAX_YAML_NODES, quote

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
    (an int is accepted for a float, a bool is never an int; NaN and infinity are refused)
    and str. A dataclass may define a
    classmethod ``from_config(data, *, path, source)`` to parse itself (plugins do), and a
    ClassVar ``moved_keys`` ({old key: where it went}) to answer keys it no longer has.
    """
    custom = cls.__dict__.get("from_config")
    if custom is not None:
        return cls.from_config(data, path=path, source=source)
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise ConfigError(f"{locate(source, path)}: expected a mapping, got {quote(data)}")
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
        return ConfigError(f"{locate(source, path)}: expected {_type_name(tp)}, got {quote(value)}")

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
        raise ConfigError(
            f"{locate(source, path)}: expected {_type_name(tp)}, got {quote(value)}{hint}"
        )
    if origin in (tuple, list):
        if not isinstance(value, (list, tuple)):
            raise fail()
        if origin is tuple and args and not (len(args) == 2 and args[1] is Ellipsis):
            if len(value) != len(args):
                raise ConfigError(
                    f"{locate(source, path)}: expected a list of {len(args)} items, "
                    f"got {quote(value)}"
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
            try:
                f = float(value)
            except OverflowError:
                f = math.inf
            if not math.isfinite(f):
                raise ConfigError(
                    f"{locate(source, path)}: expected a finite number, got {quote(value)}"
                )
            return f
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
        mark = key_node.start_mark
        try:
            seen = key in out
        except TypeError:  # a list or mapping as a key
            raise yaml.constructor.ConstructorError(
                None, None, f"a key must be a scalar, got {quote(key)}", mark
            ) from None
        if seen:
            raise yaml.constructor.ConstructorError(None, None, f"duplicate key {quote(key)}", mark)
        out[key] = loader.construct_object(value_node, deep=True)
    return out


_Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


def _compose_node(self: _Loader, parent: Any, index: Any) -> Any:
    """Compose one node, refusing nesting deeper than MAX_YAML_DEPTH (before Python's own
    recursion limit would)."""
    depth = getattr(self, "_navstack_depth", 0) + 1
    if depth > MAX_YAML_DEPTH:
        raise yaml.composer.ComposerError(
            None,
            None,
            f"nested deeper than {MAX_YAML_DEPTH} levels",
            self.peek_event().start_mark,
        )
    self._navstack_depth = depth
    try:
        return yaml.SafeLoader.compose_node(self, parent, index)
    finally:
        self._navstack_depth = depth - 1


_Loader.compose_node = _compose_node  # type: ignore[method-assign]


def _children(node: yaml.Node) -> list[yaml.Node]:
    if isinstance(node, yaml.SequenceNode):
        return list(node.value)
    if isinstance(node, yaml.MappingNode):
        return [n for pair in node.value for n in pair]
    return []


def _check_expansion(root: yaml.Node) -> None:
    """Refuse a document whose aliases expand to more than MAX_YAML_NODES nodes (an alias
    bomb: a few lines that become gigabytes once walked) or that refers to itself."""
    sizes: dict[int, int] = {}
    on_path: set[int] = set()
    stack: list[tuple[yaml.Node, bool]] = [(root, False)]
    while stack:
        node, done = stack.pop()
        key = id(node)
        if done:
            on_path.discard(key)
            size = 1 + sum(sizes[id(c)] for c in _children(node))
            if size > MAX_YAML_NODES:
                raise yaml.composer.ComposerError(
                    None,
                    None,
                    f"aliases expand to more than {MAX_YAML_NODES} values (an alias bomb?)",
                    node.start_mark,
                )
            sizes[key] = size
            continue
        if key in sizes:
            continue
        if key in on_path:
            raise yaml.composer.ComposerError(
                None, None, "an alias refers to the collection it is in", node.start_mark
            )
        on_path.add(key)
        stack.append((node, True))
        stack.extend((c, False) for c in _children(node) if id(c) not in sizes)


class YamlProblem(Exception):
    """What is wrong with a YAML text: ``problem``, at 1-based ``line`` and ``column`` when
    known. Each reader turns it into its own NavstackError."""

    def __init__(self, problem: str, line: int | None = None, column: int | None = None):
        super().__init__(problem)
        self.problem = problem
        self.line = line
        self.column = column


def load_yaml(text: str) -> Any:
    """YAML text -> Python data with navstack's loader, or :class:`YamlProblem`.

    YAML 1.2 floats (``1e-3``), no duplicate keys, no keys that are collections, nesting at
    most MAX_YAML_DEPTH, aliases expanding to at most MAX_YAML_NODES values, at most
    MAX_YAML_BYTES characters; a problem quotes at most a short prefix of a value."""
    if len(text) > MAX_YAML_BYTES:
        raise YamlProblem(f"larger than {MAX_YAML_BYTES} bytes")
    loader = None
    try:
        loader = _Loader(text)
        node = loader.get_single_node()
        if node is None:
            return None
        _check_expansion(node)
        return loader.construct_document(node)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        problem = (getattr(exc, "problem", None) or str(exc).splitlines()[0])[:200]
        if mark is not None:
            raise YamlProblem(problem, mark.line + 1, mark.column + 1) from None
        raise YamlProblem(problem) from None
    except (ValueError, TypeError, OverflowError, RecursionError) as exc:
        # values the constructors cannot build (an int of 5000 digits, a bad date)
        raise YamlProblem(str(exc)[:200]) from None
    finally:
        if loader is not None:
            loader.dispose()


def parse_yaml(text: str, source: str, error: type[NavstackError] = ConfigError) -> Any:
    """YAML text -> Python data (:func:`load_yaml`); a problem becomes ``error``
    (ConfigError) naming the file and line."""
    try:
        return load_yaml(text)
    except YamlProblem as exc:
        where = f"{source}:{exc.line}:{exc.column}" if exc.line is not None else source
        raise error(f"{where}: invalid YAML: {exc.problem}") from None


def read_text_file(path: str | Path, what: str, error: type[NavstackError], limit: int) -> str:
    """The UTF-8 text of a file; missing, a folder, unreadable, larger than ``limit`` bytes or
    not UTF-8 is one ``error`` naming it."""
    source = str(path)
    p = Path(path)
    try:
        if p.is_dir():
            raise error(f"{source}: is a folder, not a {what} file")
        with open(p, "rb") as f:
            data = f.read(limit + 1)
    except FileNotFoundError:
        raise error(f"{source}: no such {what} file") from None
    except OSError as exc:
        raise error(f"{source}: cannot read {what}: {exc.strerror or exc}") from None
    if len(data) > limit:
        raise error(f"{source}: larger than {limit} bytes (not a {what} file of ours)")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise error(f"{source}:{line}: not UTF-8 text (byte {data[exc.start]:#04x})") from None


def read_yaml_file(
    path: str | Path, what: str = "config", error: type[NavstackError] = ConfigError
) -> Any:
    """Parsed YAML of a file; a missing, unreadable, oversized or non-UTF-8 file is an
    ``error`` (ConfigError) naming it."""
    text = read_text_file(path, what, error, MAX_YAML_BYTES)
    return parse_yaml(text, str(path), error)


__all__ = [
    "YamlProblem",
    "convert",
    "from_dict",
    "join_path",
    "load_yaml",
    "locate",
    "parse_yaml",
    "read_text_file",
    "read_yaml_file",
    "unknown_key_error",
]

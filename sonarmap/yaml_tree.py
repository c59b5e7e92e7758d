"""YAML input read safely, every key located, and its values checked: the machinery behind
:mod:`sonarmap.config` and the world files of :mod:`sonarmap.world`.

``read_yaml_tree`` turns a file into plain data and records "file:line" for every key path;
``build_dataclass`` builds a frozen dataclass from such data, checking keys, types and the
numeric bounds in each field's metadata.  Errors (:class:`~sonarmap.errors.ConfigError`) name
the file and line (or the ``--set`` text), the key, what was expected and what is valid, so a
world file's errors read exactly like a config file's.  With :mod:`sonarmap.config` (``--set``
values), the only modules that parse YAML.
"""

from __future__ import annotations

import contextlib
import dataclasses
import difflib
import enum
import math
import operator
import reprlib
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml

from sonarmap.errors import ConfigError

KeyPath = tuple[str, ...]
"""The keys from a file's top level down to one value, e.g. ("grid", "resolution_m")."""
MAX_YAML_DEPTH = 32  # a config nests 3 levels, a world file 5
MAX_YAML_REPEATED = 10_000  # values repeated by aliases (an anchored surface, a shared path)


def read_yaml_tree(path: Path, origin: dict[KeyPath, str],
                   top_level: str = "sections (grid:, sensors:, ...)") -> dict[str, Any]:
    """The mapping in a YAML file, with ``origin`` filled with "file:line" for every key path.

    Raises :class:`ConfigError` naming the file and line for unreadable files,
    invalid YAML and values YAML cannot construct; ``top_level`` says what the
    file's top level must map.
    """
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as err:
        raise ConfigError(str(path), "", f"cannot read the file: {err.strerror}") from err
    except UnicodeDecodeError as err:
        raise ConfigError(str(path), "", "not UTF-8 text") from err
    try:
        _check_yaml_size(text, str(path))
        node = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f"{path}:{mark.line + 1}" if mark is not None else str(path)
        problem = getattr(err, "problem", None) or str(err)
        raise ConfigError(where, "", f"not valid YAML: {problem}") from err
    if node is None:
        return {}
    tree = _node_to_tree(node, (), str(path), origin)
    if not isinstance(tree, dict):
        raise ConfigError(str(path), "", f"expected a mapping of {top_level}")
    return tree


def _check_yaml_size(text: str, source: str) -> None:
    """Refuse YAML nested deeper than :data:`MAX_YAML_DEPTH` or whose aliases repeat too much.

    PyYAML's composer recurses once per level (a few thousand ``[`` exhaust
    Python's stack), and an alias repeats its anchor's whole subtree (six
    anchors of nine aliases each are 9**6 values from 300 bytes: "billion
    laughs").  The parser's events come without recursion, so they are
    checked first: the depth, and the values aliases repeat, each alias counted
    as the size of its anchor's subtree (its own aliases included).
    """
    sizes: dict[str, int] = {}  # anchor -> values under it, aliases expanded
    open_: list[tuple[str | None, int]] = []  # collections being read: anchor, values so far
    repeated = 0
    for event in yaml.parse(text, Loader=yaml.SafeLoader):
        count = 0  # values this event adds to the collection it is in
        if isinstance(event, yaml.CollectionStartEvent):
            open_.append((event.anchor, 1))
            if len(open_) > MAX_YAML_DEPTH:
                raise ConfigError(_at_line(source, event), "",
                                  f"nested more than {MAX_YAML_DEPTH} levels deep")
        elif isinstance(event, yaml.CollectionEndEvent):
            anchor, count = open_.pop()
            if anchor is not None:
                sizes[anchor] = count
        elif isinstance(event, yaml.ScalarEvent):
            count = 1
            if event.anchor is not None:
                sizes[event.anchor] = 1
        elif isinstance(event, yaml.AliasEvent):
            count = sizes.get(event.anchor or "", 1)
            repeated += count
            if repeated > MAX_YAML_REPEATED:
                raise ConfigError(_at_line(source, event), "",
                                  f"its aliases repeat more than {MAX_YAML_REPEATED:,} values; "
                                  f"write them out, or repeat less")
        if count and open_:
            open_[-1] = (open_[-1][0], open_[-1][1] + count)


def _at_line(source: str, event: yaml.Event) -> str:
    mark = event.start_mark
    return f"{source}:{mark.line + 1}" if mark is not None else source


def _node_to_tree(node: yaml.Node, at: KeyPath, source: str, origin: dict[KeyPath, str]) -> Any:
    """Turn a composed YAML node into plain data, remembering the line of each key."""
    if isinstance(node, yaml.MappingNode):
        out: dict[str, Any] = {}
        for key_node, value_node in node.value:
            key = str(key_node.value)
            here = (*at, key)
            origin[here] = f"{source}:{key_node.start_mark.line + 1}"
            if key in out:
                raise ConfigError(origin[here], ".".join(here), "key given twice")
            out[key] = _node_to_tree(value_node, here, source, origin)
        return out
    loader = yaml.SafeLoader("")
    try:
        return loader.construct_object(node, deep=True)
    except (yaml.YAMLError, ValueError) as err:  # e.g. a "!!float abc" or an unsafe tag
        where = f"{source}:{node.start_mark.line + 1}"
        problem = getattr(err, "problem", None) or str(err).splitlines()[0]
        raise ConfigError(where, ".".join(at), f"cannot read the value: {problem}") from err
    finally:
        loader.dispose()


def build_dataclass(cls: type, raw: Any, at: KeyPath, origin: dict[KeyPath, str], parent_source: str) -> Any:
    """Build dataclass ``cls`` from a mapping, checking keys, types and bounds."""
    name = ".".join(at)
    if raw is None and at:  # a section whose keys are all commented out: its defaults
        raw = {}
    if not isinstance(raw, Mapping):
        raise ConfigError(origin.get(at, parent_source), name or "(top level)", "expected a mapping of keys")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    hints = typing.get_type_hints(cls)
    for key in raw:
        if key not in fields:
            raise ConfigError(origin.get((*at, key), parent_source), ".".join((*at, key)),
                              unknown_key_message(key, list(fields)))
    values: dict[str, Any] = {}
    for key, f in fields.items():
        if key not in raw:
            continue
        here = (*at, key)
        source = origin.get(here, parent_source)
        hint = hints[key]
        if dataclasses.is_dataclass(hint):
            values[key] = build_dataclass(typing.cast(type, hint), raw[key], here, origin, source)
        else:
            values[key] = _convert(raw[key], hint, f.metadata, source, ".".join(here))
    return cls(**values)


def unknown_key_message(key: str, valid: list[str]) -> str:
    """Says the key is unknown, suggests the closest valid one and lists them all."""
    close = difflib.get_close_matches(key, valid, n=1)
    hint = f" (did you mean '{close[0]}'?)" if close else ""
    return f"unknown key{hint}; valid keys here: {', '.join(valid)}"


_SHOWN = reprlib.Repr()  # keyword arguments only from Python 3.12
_SHOWN.maxlevel, _SHOWN.maxlist, _SHOWN.maxtuple, _SHOWN.maxdict = 3, 8, 8, 8
_SHOWN.maxstring, _SHOWN.maxlong, _SHOWN.maxother = 80, 40, 80


def shown(value: Any) -> str:
    """``repr(value)`` cut short: an error message shows what was there, not all of it."""
    return _SHOWN.repr(value)


def _convert(value: Any, hint: Any, meta: Mapping[str, Any], source: str, key: str) -> Any:
    if isinstance(hint, type) and issubclass(hint, enum.Enum):
        choices = [m.value for m in hint]
        if isinstance(value, bool):
            raise ConfigError(source, key, f"expected one of {', '.join(choices)}; got {shown(value)} "
                                           f"(YAML reads yes/no/on/off as true/false: quote it)")
        if not isinstance(value, str) or value not in choices:
            raise ConfigError(source, key, f"expected one of {', '.join(choices)}; got {shown(value)}")
        return hint(value)
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(source, key, f"expected true or false; got {shown(value)}")
        return value
    if hint is str:
        return check_name(value, source, key)
    if typing.get_args(hint) == (str, ...):
        if not isinstance(value, list | tuple):
            raise ConfigError(source, key, f"expected a list of names; got {shown(value)}")
        return tuple(check_name(v, source, key) for v in value)
    if typing.get_origin(hint) is tuple:
        arity = len(typing.get_args(hint))
        if not isinstance(value, list | tuple) or len(value) != arity:
            raise ConfigError(source, key, f"expected a list of {arity} numbers; got {shown(value)}")
        return tuple(check_number(v, float, meta, source, key) for v in value)
    return check_number(value, hint, meta, source, key)


def check_name(value: Any, source: str, key: str) -> str:
    """``value`` as a topic or frame name: a string without spaces or control characters."""
    if not isinstance(value, str):
        raise ConfigError(source, key, f"expected a name (a string; quote it); got {shown(value)}")
    if any(c.isspace() or not c.isprintable() for c in value):
        raise ConfigError(source, key, f"a name has no spaces or control characters; got {shown(value)}")
    return value


def check_number(value: Any, kind: type, meta: Mapping[str, Any], source: str, key: str) -> Any:
    """``value`` as ``kind`` (int or float) within the bounds in ``meta`` (gt, ge, lt, le)."""
    if kind is float and isinstance(value, str):
        # YAML 1.1 (PyYAML) reads 1e-3 and 5e2 as strings; they are numbers here
        with contextlib.suppress(ValueError):
            value = float(value)
    if kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(source, key, f"expected an integer; got {shown(value)}")
    elif isinstance(value, bool) or not isinstance(value, int | float) or not _is_float(value):
        raise ConfigError(source, key, f"expected a finite number; got {shown(value)}")
    checks = (("gt", operator.gt, ">"), ("ge", operator.ge, ">="),
              ("lt", operator.lt, "<"), ("le", operator.le, "<="))
    for name, holds, symbol in checks:
        if name in meta and not holds(value, meta[name]):
            raise ConfigError(source, key, f"expected a value {symbol} {meta[name]}; got {shown(value)}")
    return int(value) if kind is int else float(value)


def _is_float(value: int | float) -> bool:
    """Whether ``value`` is a finite float or an integer a float can hold (not 10**400)."""
    try:
        return math.isfinite(value)
    except OverflowError:
        return False

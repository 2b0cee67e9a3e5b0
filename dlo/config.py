"""Typed stage configs: dataclasses whose defaults are the paper's values.

Each field carries a ``doc`` (what it means, its unit) and, where the value comes from the
paper, ``paper`` (the section or figure). Configs load from TOML files (``--config``), take
single overrides (``--set key=value``, dotted keys for nested tables), and are strict: an
unknown key or a value of the wrong type is an error naming the key.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import math
import tomllib
import types
import typing
from pathlib import Path
from typing import Any, TypeVar

from dlo.errors import InputError

C = TypeVar("C")

# The named presets (configs/ in the source tree, installed as dlo.configs): found from the
# package, so that they work from any folder and from an installed wheel.
PRESETS = Path(importlib.util.find_spec("dlo.configs").origin).parent


def field(default: Any, doc: str, paper: str | None = None, *, ge: float | None = None, gt: float | None = None,
          le: float | None = None, lt: float | None = None, ordered: bool = False, signed: bool = False,
          limit: bool = False, choices: tuple[str, ...] | None = None) -> Any:
    """A config field with its documentation (and the paper section its default comes from).

    Its range: ``ge``/``gt``/``le``/``lt`` bound a number or each number of a list; ``ordered``:
    a list that must not decrease. A number whose default is not negative may not be negative
    either, unless ``signed`` (lengths, times, counts, weights: most of them). A ``limit`` (the
    largest input a stage takes on) changes no result: it is left out of the provenance. A string
    with ``choices`` must be one of them."""
    meta: dict[str, Any] = {"doc": doc}
    if choices:
        meta["choices"] = tuple(choices)
    if limit:
        meta["limit"] = True
    if paper:
        meta["paper"] = paper
    numbers = [v for v in (default if isinstance(default, (list, tuple)) else [default])
               if isinstance(v, (int, float)) and not isinstance(v, bool)]
    if ge is None and gt is None and not signed and numbers and min(numbers) >= 0:
        ge = 0
    bounds = {k: v for k, v in (("ge", ge), ("gt", gt), ("le", le), ("lt", lt)) if v is not None}
    if bounds:
        meta["range"] = bounds
    if ordered:
        meta["ordered"] = True
    if isinstance(default, (list, dict)) or dataclasses.is_dataclass(default):
        return dataclasses.field(default_factory=lambda: _copy(default), metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def _copy(v: Any) -> Any:
    if dataclasses.is_dataclass(v):
        return dataclasses.replace(v)
    return type(v)(v)


def to_dict(config: Any) -> dict[str, Any]:
    """The config as recorded in an artifact's provenance: every field but the limits."""
    out = {}
    for f in dataclasses.fields(config):
        if f.metadata.get("limit"):
            continue
        value = getattr(config, f.name)
        out[f.name] = to_dict(value) if dataclasses.is_dataclass(value) else _plain(value)
    return out


def _plain(value: Any) -> Any:
    return dataclasses.asdict(value) if dataclasses.is_dataclass(value) else \
        type(value)(_plain(v) for v in value) if isinstance(value, (list, tuple)) else value


def _check_value(value: Any, tp: Any, key: str) -> Any:
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if value is None:
            return None
        return _check_value(value, args[0], key)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise InputError(f"config key {key!r}: expected a table")
        return _build(tp, value, key + ".")
    if tp is bool:
        if not isinstance(value, bool):
            raise InputError(f"config key {key!r}: expected true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise InputError(f"config key {key!r}: expected an integer, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise InputError(f"config key {key!r}: expected a number, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise InputError(f"config key {key!r}: expected a string, got {value!r}")
        return value
    if origin in (tuple, list):
        if not isinstance(value, (list, tuple)):
            raise InputError(f"config key {key!r}: expected a list, got {value!r}")
        args = typing.get_args(tp)
        if origin is tuple and args and args[-1] is not Ellipsis:
            if len(value) != len(args):
                raise InputError(f"config key {key!r}: expected {len(args)} values, got {len(value)}")
            return tuple(_check_value(v, a, key) for v, a in zip(value, args))
        inner = args[0] if args else Any
        items = [_check_value(v, inner, key) for v in value]
        return tuple(items) if origin is tuple else items
    return value


def _build(cls: type[C], data: dict[str, Any], prefix: str = "", base: C | None = None) -> C:
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    names = set(fields)
    for key in data:
        if key not in names:
            raise InputError(f"unknown config key {prefix + key!r} for {cls.__name__}")
    config = base if base is not None else cls()
    for key, value in data.items():
        current = getattr(config, key)
        if dataclasses.is_dataclass(current) and isinstance(value, dict):
            value = _build(type(current), value, prefix + key + ".", dataclasses.replace(current))
        else:
            value = _check_value(value, hints[key], prefix + key)
            _check_range(value, fields[key].metadata, prefix + key)
        config = dataclasses.replace(config, **{key: value})
    return config


_BOUNDS = {"ge": (lambda v, b: v >= b, ">="), "gt": (lambda v, b: v > b, ">"),
           "le": (lambda v, b: v <= b, "<="), "lt": (lambda v, b: v < b, "<")}


def _check_range(value: Any, meta: Any, key: str, label: str | None = None) -> None:
    """The field's range (``field``'s ge/gt/le/lt/ordered) on a number or each number of a list."""
    label = label or f"config key {key!r}"
    if "choices" in meta and value not in meta["choices"]:
        raise InputError(f"{label}: {value!r} is not one of {', '.join(meta['choices'])}")
    items = list(value) if isinstance(value, (list, tuple)) else [value]
    numbers = [v for v in items if isinstance(v, (int, float)) and not isinstance(v, bool)]
    for v in numbers:
        if isinstance(v, float) and not math.isfinite(v):
            raise InputError(f"{label}: expected a finite number, got {v!r}")
    for name, bound in meta.get("range", {}).items():
        ok, sign = _BOUNDS[name]
        for v in numbers:
            if not ok(v, bound):
                raise InputError(f"{label}: {v!r} is out of range (must be {sign} {bound:g})")
    if meta.get("ordered") and any(b < a for a, b in zip(numbers, numbers[1:])):
        raise InputError(f"{label}: {list(value)!r} must not decrease")


def check_number(value: Any, label: str, **bounds: float) -> Any:
    """A command-line number: finite and within ``bounds`` (ge/gt/le/lt), else an InputError."""
    if value is not None:
        _check_range(value, {"range": bounds}, "", label)
    return value


def describe_range(meta: Any) -> str:
    """A field's range as text for `dlo config show` ("" where it has none)."""
    parts = [f"{_BOUNDS[k][1]} {v:g}" for k, v in meta.get("range", {}).items()]
    if "choices" in meta:
        parts.append("one of " + ", ".join(meta["choices"]))
    if meta.get("ordered"):
        parts.append("not decreasing")
    return ", ".join(parts)


def from_mapping(cls: type[C], data: dict[str, Any]) -> C:
    return _build(cls, data)


def _parse_override(text: str) -> tuple[list[str], Any]:
    if "=" not in text:
        raise InputError(f"override {text!r}: expected key=value")
    key, raw = (s.strip() for s in text.split("=", 1))
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw  # a bare word: a string
    return key.split("."), value


def load_config(cls: type[C], path: str | Path | None = None, overrides: list[str] | tuple[str, ...] = ()) -> C:
    """Defaults <- TOML file <- ``key=value`` overrides, each checked against the dataclass."""
    data: dict[str, Any] = {}
    if path is not None:
        p = Path(path)
        try:
            data = tomllib.loads(p.read_text())
        except FileNotFoundError:
            raise InputError(f"{p}: no such config file") from None
        except IsADirectoryError:
            raise InputError(f"{p}: is a folder, not a config file") from None
        except OSError as e:
            raise InputError(f"{p}: cannot read the config ({e.strerror})") from None
        except UnicodeDecodeError:
            raise InputError(f"{p}: not a text file (a TOML config is expected)") from None
        except tomllib.TOMLDecodeError as e:
            raise InputError(f"{p}: invalid TOML ({e})") from None
    for text in overrides:
        keys, value = _parse_override(text)
        node = data
        for k in keys[:-1]:
            node = node.setdefault(k, {})
            if not isinstance(node, dict):
                raise InputError(f"override {text!r}: {k!r} is not a table")
        node[keys[-1]] = value
    return from_mapping(cls, data)


def to_toml(config: Any, prefix: str = "") -> str:
    """The config as commented TOML (``dlo config show``): every key with its doc and source."""
    lines: list[str] = []
    tables: list[tuple[str, Any]] = []
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        if dataclasses.is_dataclass(value):
            tables.append((f.name, value))
            continue
        doc = f.metadata.get("doc", "")
        paper = f.metadata.get("paper")
        bounds = describe_range(f.metadata)
        lines.append(f"# {doc}" + (f" [paper: {paper}]" if paper else "") + (f" [range: {bounds}]" if bounds else ""))
        lines.append(f"{f.name} = {_toml_value(value)}")
    for name, value in tables:
        lines.append("")
        lines.append(f"[{prefix}{name}]")
        lines.append(to_toml(value, prefix + name + ".").rstrip())
    return "\n".join(lines) + "\n"


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if v is None:
        return '""'
    return repr(v)

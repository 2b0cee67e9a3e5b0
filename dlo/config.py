"""Typed stage configs: dataclasses whose defaults are the paper's values.

Each field carries a ``doc`` (what it means, its unit) and, where the value comes from the
paper, ``paper`` (the section or figure). Configs load from TOML files (``--config``), take
single overrides (``--set key=value``, dotted keys for nested tables), and are strict: an
unknown key or a value of the wrong type is an error naming the key.
"""

from __future__ import annotations

import dataclasses
import tomllib
import types
import typing
from pathlib import Path
from typing import Any, TypeVar

from dlo.errors import InputError

C = TypeVar("C")


def field(default: Any, doc: str, paper: str | None = None) -> Any:
    """A config field with its documentation (and the paper section its default comes from)."""
    meta = {"doc": doc}
    if paper:
        meta["paper"] = paper
    if isinstance(default, (list, dict)) or dataclasses.is_dataclass(default):
        return dataclasses.field(default_factory=lambda: _copy(default), metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def _copy(v: Any) -> Any:
    if dataclasses.is_dataclass(v):
        return dataclasses.replace(v)
    return type(v)(v)


def to_dict(config: Any) -> dict[str, Any]:
    return dataclasses.asdict(config)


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
    names = {f.name for f in dataclasses.fields(cls)}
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
        config = dataclasses.replace(config, **{key: value})
    return config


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
        lines.append(f"# {doc}" + (f" [paper: {paper}]" if paper else ""))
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

"""Strict YAML -> dataclass loading shared by every layer (robots, envs, vbcom).

It lives in `robots/`, the bottom of the dependency chain, so that every layer can use it without
importing upwards. A wrong key fails loudly: the error names the key, the dataclass, the file and
the valid keys, so a typo in a YAML file never silently falls back to a default.
"""
from __future__ import annotations

import copy
import dataclasses
import difflib
import math
import re
import types
import typing
from pathlib import Path
from typing import Any, TypeVar

import yaml

T = TypeVar("T")


class ConfigError(ValueError):
    """A configuration file or override that does not match its typed schema."""


def load_yaml(path: str | Path) -> dict:
    """Read one YAML mapping; an empty file is an empty mapping."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"configuration file not found: {path}")
    with open(path) as f:
        try:
            data = yaml.safe_load(f)
        except yaml.YAMLError as err:
            raise ConfigError(f"{path}: {yaml_error_text(err)}") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: top level must be a mapping, got {type(data).__name__}")
    return data


def yaml_error_text(err: yaml.YAMLError) -> str:
    """'line L, column C: problem' of a YAML syntax error (1-based, as editors count), on one line."""
    mark = getattr(err, "problem_mark", None)
    problem = getattr(err, "problem", None) or str(err).splitlines()[0]
    context = getattr(err, "context", None)
    where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
    return f"YAML syntax error at {where}{problem}" + (f" ({context})" if context else "")


def deep_merge(base: dict, override: dict) -> dict:
    """Recursively merge `override` into a copy of `base` (mappings merge, everything else replaces)."""
    out = copy.deepcopy(base)
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def _suggest(key: str, valid: list[str]) -> str:
    close = difflib.get_close_matches(key, valid, n=1)
    return f" (did you mean '{close[0]}'?)" if close else ""


def _strip_optional(tp: Any) -> tuple[Any, bool]:
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if len(args) == 1 and len(typing.get_args(tp)) == 2:
            return args[0], True
    return tp, False


def _convert(tp: Any, value: Any, where: str) -> Any:
    """Convert a YAML value to the annotated type, recursing into dataclasses and containers."""
    tp, optional = _strip_optional(tp)
    if value is None:
        if optional or tp is Any:
            return None
        raise ConfigError(f"{where}: value must not be null")
    if tp is Any:
        return value
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ConfigError(f"{where}: expected a mapping for {tp.__name__}, got {type(value).__name__}")
        return _build(tp, value, where)
    origin = typing.get_origin(tp)
    if origin in (list, tuple):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where}: expected a list, got {type(value).__name__}")
        args = typing.get_args(tp)
        if origin is tuple and args and args[-1] is not Ellipsis:
            if len(args) != len(value):
                raise ConfigError(f"{where}: expected {len(args)} items, got {len(value)}")
            return tuple(_convert(a, v, f"{where}[{i}]") for i, (a, v) in enumerate(zip(args, value)))
        item_tp = args[0] if args else Any
        items = [_convert(item_tp, v, f"{where}[{i}]") for i, v in enumerate(value)]
        return tuple(items) if origin is tuple else items
    if origin is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"{where}: expected a mapping, got {type(value).__name__}")
        ktp, vtp = typing.get_args(tp) or (Any, Any)
        return {_convert(ktp, k, where): _convert(vtp, v, f"{where}.{k}") for k, v in value.items()}
    if origin is typing.Literal:
        choices = typing.get_args(tp)
        if value not in choices:
            raise ConfigError(f"{where}: {value!r} is not one of {list(choices)}")
        return value
    if tp is float:
        if isinstance(value, str):  # YAML 1.1 reads 1e-3 (no dot) as a string; a number was meant
            try:
                value = float(value)
            except ValueError:
                raise ConfigError(f"{where}: expected a number, got {value!r}") from None
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}: expected a number, got {value!r}")
        if not math.isfinite(value):  # no setting of this library means anything with nan or inf
            raise ConfigError(f"{where}: {value} is not a finite number; give a finite value")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: expected an integer, got {value!r}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true/false, got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {value!r}")
        return value
    return value


def _build(cls: type[T], data: dict, where: str) -> T:
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    hints = typing.get_type_hints(cls)
    valid = sorted(fields)
    for key in data:
        if key not in fields:
            raise ConfigError(
                f"{where}: unknown key '{key}' for {cls.__name__}{_suggest(str(key), valid)}; valid keys: {valid}"
            )
    kwargs = {}
    for name, f in fields.items():
        if name in data:
            kwargs[name] = _convert(hints[name], data[name], f"{where}.{name}")
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise ConfigError(f"{where}: missing required key '{name}' for {cls.__name__}")
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as err:  # __post_init__ validation
        raise ConfigError(f"{where}: {err}") from err


def from_dict(cls: type[T], data: dict, source: str = "<config>") -> T:
    """Build dataclass `cls` from a plain mapping; `source` (usually a file path) prefixes every error."""
    return _build(cls, data, str(source))


def from_yaml(cls: type[T], path: str | Path) -> T:
    """Load one YAML file strictly into dataclass `cls`."""
    return from_dict(cls, load_yaml(path), str(path))


def to_dict(obj: Any) -> Any:
    """Plain-data copy of a (nested) dataclass, suitable for YAML, JSON and checkpoints."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, (list, tuple)):
        return [to_dict(v) for v in obj]
    if isinstance(obj, dict):
        return {k: to_dict(v) for k, v in obj.items()}
    if isinstance(obj, Path):
        return str(obj)
    return obj


def differing_keys(a: dict, b: dict, prefix: str = "") -> list[str]:
    """Dotted keys whose values differ between two nested mappings (present in only one counts), sorted."""
    out = []
    for key in sorted(set(a) | set(b), key=str):
        name = f"{prefix}{key}"
        if key not in a or key not in b:
            out.append(name)
        elif isinstance(a[key], dict) and isinstance(b[key], dict):
            out.extend(differing_keys(a[key], b[key], f"{name}."))
        elif a[key] != b[key]:
            out.append(name)
    return out


_EXPONENT_NUMBER = re.compile(r"^[-+]?(\d+\.?\d*|\.\d+)[eE][-+]?\d+$")


def parse_override(text: str) -> tuple[list[str], Any]:
    """Parse one `--set a.b.c=value` override; the value is read as YAML (numbers, lists, booleans)."""
    if "=" not in text:
        raise ConfigError(f"override '{text}' must look like key.path=value")
    key, raw = text.split("=", 1)
    path = [p for p in key.strip().split(".") if p]
    if not path:
        raise ConfigError(f"override '{text}' has an empty key")
    if _EXPONENT_NUMBER.match(raw.strip()):  # YAML 1.1 reads 1e-3 as a string; a number was meant
        return path, float(raw)
    try:
        return path, yaml.safe_load(raw)
    except yaml.YAMLError as err:
        raise ConfigError(f"--set {text}: the value is not valid YAML ({yaml_error_text(err)})") from None


def apply_override(data: dict, path: list[str], value: Any, source: str = "--set") -> dict:
    """Set `value` at `path` in a copy of `data`; every key on the path must already exist."""
    out = copy.deepcopy(data)
    node = out
    for i, key in enumerate(path):
        if not isinstance(node, dict) or key not in node:
            here = ".".join(path[: i + 1])
            valid = sorted(node) if isinstance(node, dict) else []
            raise ConfigError(f"{source}: unknown key '{here}'{_suggest(key, valid)}; valid keys here: {valid}")
        if i == len(path) - 1:
            node[key] = value
        else:
            node = node[key]
    return out

"""TOML configuration into frozen dataclasses; every error names its key.

A session's configuration is a tree of frozen dataclasses. `build(cls, table)` fills one from a
TOML table, refusing unknown keys and values of the wrong type with a `ConfigError` that names
the dotted key (`mcu1.a3`), so a typo never silently falls back to a default. `--set
section.key=value` overrides are parsed as TOML values and merged before building.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import types
import typing
from pathlib import Path
from typing import Any

#: The ground station's own tables in a session TOML (`groundstation/config.py`): the vehicle's
#: loader leaves them to the station, which validates them (and ignores the vehicle's).
GROUND_STATION_SECTIONS = ("vision", "uplink")


class ConfigError(ValueError):
    """A bad configuration: unknown key, wrong type or out-of-range value (names the key)."""

    def __init__(self, key: str, message: str, what: str = "config key") -> None:
        super().__init__(f"{what} '{key}': {message}")
        self.key = key


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", str(tp))


def _coerce(value: Any, tp: Any, key: str, base: Any = None) -> Any:
    """Check/convert one TOML value against a dataclass field type."""
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if value is None:
            return None
        errors = []
        for a in args:
            try:
                return _coerce(value, a, key)
            except ConfigError as e:
                errors.append(str(e))
        raise ConfigError(key, f"expected {' or '.join(_type_name(a) for a in args)}, "
                               f"got {type(value).__name__} {value!r}")
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ConfigError(key, f"expected a table, got {type(value).__name__}")
        return build(tp, value, key, base)
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, list | tuple):
            raise ConfigError(key, f"expected an array, got {type(value).__name__} {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(v, args[0], f"{key}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(key, f"expected an array of {len(args)} values, got {len(value)}")
        pairs = enumerate(zip(value, args, strict=True))
        return tuple(_coerce(v, a, f"{key}[{i}]") for i, (v, a) in pairs)
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(key, f"expected true/false, got {type(value).__name__} {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(key, f"expected an integer, got {type(value).__name__} {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(key, f"expected a number, got {type(value).__name__} {value!r}")
        if not math.isfinite(value):  # TOML has nan and inf: no setting means either
            raise ConfigError(key, f"expected a finite number, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(key, f"expected a string, got {type(value).__name__} {value!r}")
        return value
    if typing.get_origin(tp) is typing.Literal:
        if value not in typing.get_args(tp):
            raise ConfigError(key, f"expected one of {list(typing.get_args(tp))}, got {value!r}")
        return value
    return value


def _default_of(f: dataclasses.Field) -> Any:
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return None


def build(cls: type, table: dict[str, Any], prefix: str = "", base: Any = None) -> Any:
    """Instantiate dataclass `cls` from a TOML table; unknown keys and bad values raise.

    A table given for a nested dataclass field overrides only the keys it names: the others
    keep that field's own default (`base`), not the nested class's generic defaults.
    """
    if not isinstance(table, dict):
        raise ConfigError(prefix or cls.__name__, f"expected a table, got {type(table).__name__}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    kwargs = {}
    if base is not None:
        kwargs = {name: getattr(base, name) for name in fields}
    for k, v in table.items():
        key = f"{prefix}.{k}" if prefix else k
        if k not in fields:
            raise ConfigError(key, f"unknown key (known: {', '.join(sorted(fields))})")
        sub_base = kwargs.get(k) if base is not None else _default_of(fields[k])
        kwargs[k] = _coerce(v, hints[k], key, sub_base if dataclasses.is_dataclass(sub_base)
                            else None)
    try:
        return cls(**kwargs)
    except ConfigError:
        raise
    except (ValueError, TypeError) as e:
        # Validators say "<field> must ...": name the dotted key of that field.
        words = str(e).split()
        name = words[0] if words and words[0] in fields else ""
        key = ".".join(p for p in (prefix, name) if p) or cls.__name__
        raise ConfigError(key, str(e)) from None


def parse_override(text: str) -> tuple[list[str], Any]:
    """`section.key=value` → (['section', 'key'], value); value parsed as TOML, else string."""
    if "=" not in text:
        raise ConfigError(text, "an override must look like section.key=value")
    path, raw = text.split("=", 1)
    path = path.strip()
    if not path:
        raise ConfigError(text, "empty key in override")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return path.split("."), value


def apply_overrides(table: dict[str, Any], overrides: list[str]) -> dict[str, Any]:
    """Merge `--set` overrides into a (copied) nested TOML table."""
    import copy

    out = copy.deepcopy(table)
    for text in overrides:
        parts, value = parse_override(text)
        node = out
        for p in parts[:-1]:
            nxt = node.setdefault(p, {})
            if not isinstance(nxt, dict):
                raise ConfigError(".".join(parts), f"'{p}' is not a table")
            node = nxt
        node[parts[-1]] = value
    return out


def load_toml(path: str | Path) -> dict[str, Any]:
    """Read a TOML file; syntax errors become a ConfigError naming the file."""
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise ConfigError(str(path), "file not found", "config file") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(str(path), f"not valid TOML: {e}", "config file") from None
    except UnicodeDecodeError as e:
        raise ConfigError(str(path), f"not valid TOML (not UTF-8: {e})",
                          "config file") from None
    except OSError as e:  # a directory, no permission, an I/O error
        raise ConfigError(str(path), f"cannot read it: {e.strerror or e}",
                          "config file") from None

"""The parameter grid of a sweep: `--grid KEY=V1,V2,…` options and their cartesian product.

Each value is kept as the text the user wrote, because that text *is* the `--set KEY=TEXT`
override a session gets (parsed as TOML, a bare word as a string — `protocol.config`), so a
sweep row re-runs with `sitl run --set KEY=TEXT` exactly. Commas inside brackets or quotes do
not split (`scenario.setpoint_m=[0,1.4,0.6],[0,1.4,1.0]`).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Any

from protocol.config import ConfigError, parse_override


@dataclass(frozen=True)
class GridAxis:
    """One swept key and its values (raw override text and parsed value)."""

    key: str
    texts: tuple[str, ...]
    values: tuple[Any, ...]


def split_values(text: str) -> list[str]:
    """Split `V1,V2,…` on top-level commas (not inside [], {} or quotes)."""
    parts: list[str] = []
    depth = 0
    quote = ""
    cur: list[str] = []
    for ch in text:
        if quote:
            if ch == quote:
                quote = ""
        elif ch in "\"'":
            quote = ch
        elif ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        elif ch == "," and depth == 0:
            parts.append("".join(cur).strip())
            cur = []
            continue
        cur.append(ch)
    parts.append("".join(cur).strip())
    return parts


def parse_axis(option: str) -> GridAxis:
    """`KEY=V1,V2,…` → GridAxis; an empty key or value raises ConfigError naming it."""
    if "=" not in option:
        raise ConfigError(option, "a grid must look like section.key=V1,V2,…")
    key, raw = (s.strip() for s in option.split("=", 1))
    if not key:
        raise ConfigError(option, "empty key in grid")
    texts = split_values(raw)
    if any(not t for t in texts):
        raise ConfigError(key, f"empty value in grid {raw!r}")
    values = tuple(parse_override(f"{key}={t}")[1] for t in texts)
    return GridAxis(key, tuple(texts), values)


def parse_grid(options: list[str]) -> list[GridAxis]:
    """All `--grid` options; a key given twice raises ConfigError."""
    axes = [parse_axis(o) for o in options]
    seen: set[str] = set()
    for a in axes:
        if a.key in seen:
            raise ConfigError(a.key, "given twice in --grid")
        seen.add(a.key)
    return axes


def grid_points(axes: list[GridAxis]) -> list[tuple[tuple[str, str, Any], ...]]:
    """The cartesian product, first axis outermost: each point is ((key, text, value), …)."""
    per_axis = [[(a.key, t, v) for t, v in zip(a.texts, a.values, strict=True)] for a in axes]
    return [tuple(p) for p in itertools.product(*per_axis)]

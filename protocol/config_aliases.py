"""Convenience config keys that stand for a real key in other units.

An alias is accepted wherever `--set section.key=value` is (`sitl run`, `sitl sweep --grid`,
`sitl margin --param`) and is rewritten into its target key before the configuration is built,
so a session directory, a sweep row and a re-run all mean the same flight:

- `modem.latency_ms` → `modem.propagation_us` = round(value × 1000): sweeps speak
  milliseconds. It is the modem's one-way propagation delay, in both directions, on top of its
  serialisation time (a 44-byte VISION_POSITION_ESTIMATE at 57 600 baud 8N1 adds 7.6 ms); the
  default config has 5 ms.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from protocol.config import ConfigError, parse_override


@dataclass(frozen=True)
class Alias:
    """One convenience key: its target key and the conversion of a value."""

    target: str
    convert: Callable[[Any], Any]
    doc: str


def _ms_to_us(key: str) -> Callable[[Any], int]:
    def convert(value: Any) -> int:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(key, f"expected a number of milliseconds, got {value!r}")
        if not math.isfinite(value) or value < 0:
            raise ConfigError(key, f"must be a finite number ≥ 0, got {value!r}")
        return int(round(value * 1000))
    return convert


ALIASES: dict[str, Alias] = {
    "modem.latency_ms": Alias("modem.propagation_us", _ms_to_us("modem.latency_ms"),
                              "modem one-way propagation delay in ms (both directions)"),
}


def expand_aliases(overrides: list[str]) -> list[str]:
    """`--set` strings with every alias rewritten into its target key (others unchanged)."""
    out = []
    for text in overrides:
        if "=" in text:
            key = text.split("=", 1)[0].strip()
            alias = ALIASES.get(key)
            if alias is not None:
                _, value = parse_override(text)
                out.append(f"{alias.target}={alias.convert(value)!r}")
                continue
        out.append(text)
    return out

"""The hook where a per-computer process takes its real-time policy (issue 18, item 3).

One call per process, before its session clock starts: `apply_realtime_policy(role, cfg)`.
The policy itself (SCHED_FIFO, CPU pinning, GC control, with a logged fallback) is
`protocol.realtime_policy` — helper C2's module, built at the same time on another branch;
until it is merged this hook says so in the log and the process runs as a normal one.
"""

from __future__ import annotations

import sys
from typing import Any


def apply_realtime_policy(role: str, cfg: Any) -> dict[str, Any] | None:
    """Apply the configured policy to this process as `role` ("plant", "mcu1", "mcu2");
    what was applied (or None: no policy module in this checkout)."""
    try:
        from protocol import realtime_policy as rp  # type: ignore[attr-defined]
    except ImportError:
        print(f"{role}: no real-time policy in this checkout (protocol.realtime_policy): "
              "running as a normal process", file=sys.stderr, flush=True)
        return None
    params = getattr(cfg, "realtime", None) or rp.RealtimeParams()
    applied = rp.apply_realtime_policy(role, params)
    for warning in getattr(applied, "warnings", ()):
        print(f"{role}: real-time policy: {warning}", file=sys.stderr, flush=True)
    as_dict = getattr(applied, "as_dict", None)
    return as_dict() if callable(as_dict) else {"role": role, "applied": str(applied)}

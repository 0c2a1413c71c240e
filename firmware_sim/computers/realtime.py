"""The hook where a per-computer process takes its real-time policy (issue 18, item 3).

One call per process, just before its session clock starts:
`policy = apply_realtime_policy(role, cfg, sched, clock)`; `policy.process_block()` is what
timing.json's `per_computer.*.process` records. The policy itself (SCHED_FIFO, CPU pinning,
GC control, the spin that suits the scheduler got, with a logged fallback) is
`protocol.realtime_policy.TimedProcess` — helper C2's module, built at the same time on
another branch; until it is merged this hook says so in the log and the process runs as a
normal one (the GC freeze the vehicle process does is done here then).
"""

from __future__ import annotations

import gc
import sys
from typing import Any


class NoPolicy:
    """This checkout has no `protocol.realtime_policy`: a normal process."""

    def __init__(self, role: str) -> None:
        self.role = role

    def process_block(self) -> dict[str, Any]:
        return {"role": self.role, "scheduler": "normal", "policy": "none in this checkout"}


def apply_realtime_policy(role: str, cfg: Any, sched: Any, clock: Any) -> Any:
    """Apply the configured policy (`[realtime]`) to this process as `role` ("plant",
    "mcu1", "mcu2") and hook it into its scheduler and wall clock."""
    try:
        from protocol.realtime_policy import TimedProcess  # type: ignore[import-not-found]
    except ImportError:
        print(f"{role}: no real-time policy in this checkout (protocol.realtime_policy): "
              "running as a normal process", file=sys.stderr, flush=True)
        gc.collect()
        gc.freeze()
        return NoPolicy(role)
    policy = TimedProcess(role, cfg.realtime, log_name=role)
    policy.start(sched, clock)
    return policy

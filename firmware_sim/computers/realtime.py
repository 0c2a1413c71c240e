"""The hook where a per-computer process takes its real-time policy (issue 18, item 3).

One call per process, just before its session clock starts:
`policy = apply_realtime_policy(role, cfg, sched, clock)`; `policy.process_block()` is what
timing.json's `per_computer.*.process` records. The policy itself (SCHED_FIFO, CPU pinning,
GC control, the spin that suits the scheduler got, with a logged fallback) is
`protocol.realtime_policy.TimedProcess`.
"""

from __future__ import annotations

from typing import Any

from protocol.realtime_policy import TimedProcess


def apply_realtime_policy(role: str, cfg: Any, sched: Any, clock: Any) -> TimedProcess:
    """Apply the configured policy (`[realtime]`) to this process as `role` ("plant",
    "mcu1", "mcu2") and hook it into its scheduler and wall clock."""
    policy = TimedProcess(role, cfg.realtime, log_name=role)
    policy.start(sched, clock)
    return policy

"""Finding this test process's own session children in /proc (to pause or stop them)."""

from __future__ import annotations

import os
from pathlib import Path


def child_proc(name: str, out: Path) -> Path | None:
    """/proc entry of our child process running module `name` for session `out`, if any."""
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmd = (entry / "cmdline").read_bytes().split(b"\0")
            ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            continue
        if ppid == os.getpid() and name.encode() in cmd and str(out).encode() in cmd:
            return entry
    return None

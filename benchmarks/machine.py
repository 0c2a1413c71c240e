"""What machine a benchmark ran on (printed with every figure)."""

from __future__ import annotations

import os
import platform


def describe() -> str:
    """CPU model, core count, Python and OS, on one line."""
    cpu = platform.processor() or "unknown CPU"
    try:
        with open("/proc/cpuinfo", encoding="ascii", errors="replace") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    load = ""
    if hasattr(os, "getloadavg"):
        load = f" load {os.getloadavg()[0]:.2f}"
    return (f"{cpu}, {os.cpu_count()} cores,{load} Python {platform.python_version()}, "
            f"{platform.system()} {platform.release()}")

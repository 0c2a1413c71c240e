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


def pin_to_one_cpu(cpu: int | None = None) -> int | None:
    """Pin this process to one CPU (Linux; default the last) so a figure is "on one core".

    Call it before OpenCV or numpy start their thread pools, so they run single-threaded as
    well. Returns the CPU, or None where the OS cannot pin.
    """
    if not hasattr(os, "sched_setaffinity"):
        return None
    cpus = sorted(os.sched_getaffinity(0))
    chosen = cpus[-1] if cpu is None else cpu
    os.sched_setaffinity(0, {chosen})
    return chosen

"""The idle pollers (`protocol.idle_poll`): one SCHED_IDLE spinner per CPU, gone with the
session — stopped, or killed with the process that started them — and started only by the
process that owns a FIFO realtime session's world."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from protocol.idle_poll import IdlePollers
from protocol.realtime_policy import RealtimeParams, TimedProcess

ROOT = Path(__file__).resolve().parents[2]
CPUS = sorted(os.sched_getaffinity(0))


def _gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    # a zombie of ours is gone too (it only waits to be reaped)
    try:
        return Path(f"/proc/{pid}/stat").read_text().split()[2] == "Z"
    except OSError:
        return True


def _wait_gone(pids: list[int], within_s: float = 10.0) -> list[int]:
    deadline = time.monotonic() + within_s
    left = pids
    while left and time.monotonic() < deadline:
        left = [p for p in left if not _gone(p)]
        if left:
            time.sleep(0.05)
    return left


def test_one_sched_idle_poller_pinned_to_each_cpu_until_stopped():
    pollers = IdlePollers(CPUS)
    pids = pollers.pids
    try:
        assert pollers.cpus == CPUS and not pollers.warnings and len(pids) == len(CPUS)
        for cpu, pid in zip(pollers.cpus, pids, strict=True):
            assert os.sched_getscheduler(pid) == os.SCHED_IDLE
            assert os.sched_getaffinity(pid) == {cpu}
    finally:
        pollers.stop()
    assert not _wait_gone(pids, within_s=0.5)  # stop() killed and reaped them
    pollers.stop()  # idempotent


def test_a_cpu_the_process_may_not_use_is_a_warning_not_a_failure():
    pollers = IdlePollers([4096])
    try:
        assert pollers.cpus == [] and len(pollers.warnings) == 1
        assert "CPU 4096" in pollers.warnings[0]
    finally:
        pollers.stop()


def test_pollers_die_with_a_killed_parent():
    code = ("import sys, time; from protocol.idle_poll import IdlePollers; "
            f"p = IdlePollers({CPUS!r}); print(*p.pids, flush=True); time.sleep(60)")
    parent = subprocess.Popen([sys.executable, "-c", code], cwd=ROOT, stdout=subprocess.PIPE,
                              text=True, env={**os.environ, "PYTHONPATH": str(ROOT)})
    try:
        assert parent.stdout is not None
        pids = [int(x) for x in parent.stdout.readline().split()]
        assert len(pids) == len(CPUS)
        parent.send_signal(signal.SIGKILL)
        parent.wait()
        assert not _wait_gone(pids), "an idle poller outlived the process that started it"
    finally:
        parent.kill()
        parent.wait()


class _Clock:
    spin_us = 0


class _FakePollers:
    def __init__(self, cpus: list[int]) -> None:
        self.cpus = list(cpus)
        self.warnings: list[str] = []
        self.stopped = False

    def stop(self) -> None:
        self.stopped = True


def _start(role: str, params: RealtimeParams) -> TimedProcess:
    tp = TimedProcess(role, params)
    tp.start(object(), _Clock(), setscheduler=lambda *a: None, setaffinity=lambda *a: None,
             cpus_available=lambda: 2, idle_pollers=_FakePollers)
    return tp


@pytest.mark.parametrize("role,expected", [("vehicle", True), ("plant", True),
                                           ("mcu1", False), ("mcu2", False)])
def test_the_world_owner_starts_them_once_per_session(role, expected):
    tp = _start(role, RealtimeParams(gc="default", cpus=(0, 1)))
    assert (tp.pollers is not None) is expected
    block = tp.process_block()
    assert block is not None and block["idle_poll"] == ([0, 1] if expected else [])
    tp.stop()
    assert tp.pollers is None or tp.pollers.stopped


def test_no_pollers_when_turned_off_or_without_fifo():
    assert _start("vehicle", RealtimeParams(gc="default", idle_poll=False)).pollers is None
    assert _start("vehicle", RealtimeParams(gc="default", scheduler="normal")).pollers is None

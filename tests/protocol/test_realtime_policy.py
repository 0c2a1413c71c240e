"""The real-time policy of a process by role (`protocol/realtime_policy.py`): what each role
asks the kernel for, the warning (and a session that goes on) when the host refuses, and the
`[realtime]` keys' errors (named, exit status 2).

The kernel calls are replaced by recording or refusing stand-ins where the test process must
not change (it is pytest's); one test applies the real policy in a child process and asks
the kernel what it got.
"""

from __future__ import annotations

import errno
import gc
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from protocol.config import ConfigError
from protocol.realtime_policy import (
    SAFE_POINT_SLACK_US,
    GcMonitor,
    RealtimeParams,
    apply_realtime_policy,
    collect_at_safe_point,
)
from tools.config import load_config

ROOT = Path(__file__).resolve().parents[2]


def refuse(*_args):
    raise PermissionError(errno.EPERM, "Operation not permitted")


class Recorder:
    def __init__(self) -> None:
        self.calls: list[tuple] = []

    def __call__(self, *args):
        self.calls.append(args)


@pytest.fixture(autouse=True)
def _restore_gc():
    """The policy's GC part acts on this process: undo it after each test."""
    yield
    gc.unfreeze()
    gc.enable()


def test_timed_roles_ask_for_fifo_with_reset_on_fork_at_their_priority():
    for role, prio in (("vehicle", 50), ("mcu1", 50), ("mcu2", 49), ("plant", 50)):
        rec = Recorder()
        got = apply_realtime_policy(role, RealtimeParams(gc="default"), setscheduler=rec,
                                    cpus_available=lambda: 2)
        (pid, policy, param), = rec.calls
        assert pid == 0 and param.sched_priority == prio
        assert policy == os.SCHED_FIFO | os.SCHED_RESET_ON_FORK  # children start normal
        assert got.scheduler == "fifo" and got.priority == prio and not got.warnings
        assert got.spin_us == 200  # the short spin of a FIFO process


def test_a_refused_sched_setscheduler_is_a_warning_and_a_normal_process():
    got = apply_realtime_policy("mcu1", RealtimeParams(gc="default"), setscheduler=refuse,
                                cpus_available=lambda: 2)
    assert got.scheduler == "normal" and got.priority == 0
    assert len(got.warnings) == 1 and "SCHED_FIFO priority 50 refused" in got.warnings[0]
    assert "Operation not permitted" in got.warnings[0]
    assert got.spin_us == 1000  # a normal process keeps the long spin


def test_one_cpu_stays_normal_with_a_warning():
    rec = Recorder()
    got = apply_realtime_policy("vehicle", RealtimeParams(gc="default"), setscheduler=rec,
                                cpus_available=lambda: 1)
    assert rec.calls == [] and got.scheduler == "normal" and got.spin_us == 1000
    assert len(got.warnings) == 1 and "may run on 1 CPU only" in got.warnings[0]
    # a one-CPU host, pinned or not: not FIFO (pinned to one of two CPUs it is: above)
    got = apply_realtime_policy("vehicle", RealtimeParams(cpus=(0,), gc="default"),
                                setscheduler=rec, setaffinity=Recorder(),
                                cpus_available=lambda: 1)
    assert got.cpus == [0] and got.scheduler == "normal" and rec.calls == []


def test_pinning_and_its_refusal():
    rec = Recorder()
    got = apply_realtime_policy("vehicle", RealtimeParams(cpus=(1,), gc="default"),
                                setscheduler=Recorder(), setaffinity=rec,
                                cpus_available=lambda: 2)
    assert rec.calls == [(0, {1})] and got.cpus == [1] and not got.warnings
    got = apply_realtime_policy("vehicle", RealtimeParams(cpus=(7,), gc="default"),
                                setscheduler=Recorder(), cpus_available=lambda: 2,
                                setaffinity=lambda *a: (_ for _ in ()).throw(
                                    OSError(errno.EINVAL, "Invalid argument")))
    assert got.cpus == [] and got.scheduler == "fifo"
    assert len(got.warnings) == 1 and "pinning to CPUs [7] refused" in got.warnings[0]


def test_background_roles_are_niced_never_fifo():
    calls = []

    def nice(inc: int) -> int:
        calls.append(inc)
        return 0 if inc == 0 else inc

    sched = Recorder()
    got = apply_realtime_policy("render", RealtimeParams(render_nice=7), nice=nice,
                                setscheduler=sched)
    assert calls == [0, 7] and got.nice == 7 and got.scheduler == "normal"
    assert sched.calls == [] and gc.isenabled()  # neither FIFO nor the timed GC policy
    got = apply_realtime_policy("ground_station", RealtimeParams(), nice=lambda inc: 0)
    assert got.nice == 0 and not got.warnings
    got = apply_realtime_policy("render", RealtimeParams(), nice=refuse)
    assert "render: nice 5 refused" in got.warnings[0]


def test_unknown_role_is_refused():
    with pytest.raises(ValueError, match="role must be one of"):
        apply_realtime_policy("mcu3", RealtimeParams())


def test_gc_modes():
    apply_realtime_policy("mcu1", RealtimeParams(gc="freeze"), setscheduler=Recorder())
    assert gc.isenabled() and gc.get_freeze_count() > 0
    gc.unfreeze()
    apply_realtime_policy("mcu1", RealtimeParams(gc="manual"), setscheduler=Recorder())
    assert not gc.isenabled()
    # manual: a due generation-0 pass runs only with room before the next deadline
    junk = [[i] for i in range(gc.get_threshold()[0] + 10)]
    assert gc.get_count()[0] >= gc.get_threshold()[0]
    assert not collect_at_safe_point(SAFE_POINT_SLACK_US - 1)
    assert collect_at_safe_point(SAFE_POINT_SLACK_US)
    assert gc.get_count()[0] < gc.get_threshold()[0]
    del junk


def test_gc_monitor_records_each_pass():
    mon = GcMonitor()
    try:
        gc.collect(0)
        gc.collect(2)
    finally:
        mon.close()
    gens = [g for _, _, g in mon.passes]
    assert gens[-2:] == [0, 2] and all(e >= s for s, e, _ in mon.passes)
    assert mon.summary()["passes"] == len(mon.passes)


def test_the_real_kernel_gives_fifo_or_a_warning_and_children_start_normal():
    """In a child: the policy applied for real; FIFO where the host allows (root here),
    else exactly the warning; a process it forks starts SCHED_OTHER either way."""
    code = textwrap.dedent("""
        import os
        from protocol.realtime_policy import RealtimeParams, apply_realtime_policy
        got = apply_realtime_policy("mcu1", RealtimeParams(priority=10))
        pid = os.fork()
        if pid == 0:
            os._exit(0 if os.sched_getscheduler(0) == os.SCHED_OTHER else 3)
        _, status = os.waitpid(pid, 0)
        policy = os.sched_getscheduler(0) & ~os.SCHED_RESET_ON_FORK
        print(got.scheduler, policy == os.SCHED_FIFO,
              os.waitstatus_to_exitcode(status), len(got.warnings))
    """)
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                       text=True, timeout=30)
    assert r.returncode == 0, r.stderr
    scheduler, is_fifo, child_rc, n_warnings = r.stdout.split()
    assert child_rc == "0"  # SCHED_RESET_ON_FORK: the child is a normal process
    if scheduler == "fifo":
        assert is_fifo == "True" and n_warnings == "0"
    else:
        assert is_fifo == "False" and n_warnings == "1"


@pytest.mark.parametrize(("override", "key"), [
    ("realtime.scheduler=\"rr\"", "realtime.scheduler"),
    ("realtime.priority=1", "realtime.priority"),
    ("realtime.priority=100", "realtime.priority"),
    ("realtime.cpus=[0, 0]", "realtime.cpus"),
    ("realtime.cpus=[-1]", "realtime.cpus"),
    ("realtime.render_nice=20", "realtime.render_nice"),
    ("realtime.ground_station_nice=-1", "realtime.ground_station_nice"),
    ("realtime.spin_us=20000", "realtime.spin_us"),
    ("realtime.gc=\"off\"", "realtime.gc"),
    ("realtime.priority=\"high\"", "realtime.priority"),
    ("realtime.affinity=[0]", "realtime.affinity"),
])
def test_bad_realtime_config_names_the_key(override, key):
    with pytest.raises(ConfigError) as e:
        load_config(overrides=[override])
    assert e.value.key == key


def test_sitl_run_and_the_station_exit_2_on_a_bad_realtime_value(tmp_path):
    r = subprocess.run([sys.executable, "-m", "tools.sitl_cli", "run", "--mode", "realtime",
                        "--out", str(tmp_path / "x"), "--set", "realtime.priority=0"],
                       cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "realtime.priority" in r.stderr
    assert not (tmp_path / "x" / "vehicle.log").exists()  # nothing started
    r = subprocess.run([sys.executable, "-m", "groundstation.cli", "run", "--video",
                        "127.0.0.1:9", "--modem", "udpout:127.0.0.1:9", "--no-status",
                        "--set", "realtime.gc=\"off\""],
                       cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "realtime.gc" in r.stderr


def test_timed_process_start_to_report(capsys):
    """What a timed process does with `[realtime]` (the vehicle process; C1's per-computer
    processes): refusal logged, the spin set, the safe point hooked, every one-shot event and
    GC pass reported for the release timelines."""
    from protocol.clock import WallClock
    from protocol.realtime_policy import TimedProcess
    from protocol.scheduler import Scheduler

    clock = WallClock(spin_us=777)
    sched = Scheduler(clock)
    tp = TimedProcess("mcu2", RealtimeParams(gc="manual"), log_name="mcu2")
    assert tp.process_block() is None  # before start (e.g. lockstep)
    got = tp.start(sched, clock, setscheduler=refuse, cpus_available=lambda: 2)
    err = capsys.readouterr().err
    assert "mcu2: WARNING: mcu2: SCHED_FIFO priority 49 refused" in err
    assert "mcu2: realtime policy normal" in err
    assert clock.spin_us == 1000 == got.spin_us and sched.safe_point is collect_at_safe_point
    ran = []
    t0 = clock.now_us()
    for k in range(1, 4):
        sched.at(t0 + 2000 * k, ran.append, k)
    sched.run_until(t0 + 8000)
    gc.collect(0)
    block = tp.process_block()
    assert block["role"] == "mcu2" and block["scheduler"] == "normal"
    assert block["context_switches"]["voluntary"] >= 1  # it slept in the kernel
    samples = tp.samples(clock.epoch_monotonic_us)
    assert ran == [1, 2, 3] and samples["events_us"].shape == (3, 3)
    planned, start, end = samples["events_us"].T
    assert (planned == t0 + 2000 * (1 + np.arange(3))).all() and (start >= planned).all()
    assert (end >= start).all()
    assert samples["gc_passes_us"].shape[0] >= 1 and samples["gc_passes_us"].shape[1] == 3
    with pytest.raises(ValueError, match="role must be one of"):
        TimedProcess("render", RealtimeParams())

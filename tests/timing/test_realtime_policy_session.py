"""A short realtime session applies the `[realtime]` policy to its processes, or says why not.

The vehicle process (MCU1 and MCU2) asks for SCHED_FIFO — granted where the host allows
(root or CAP_SYS_NICE), else a logged warning — and here also for a CPU the host does not
have, which the kernel refuses: the session must fly on regardless, log the refusal, and
record in timing.json's `per_computer` what each computer's process got. Bounds hold on a
loaded 2-core machine (the figures are benchmarks/bench_timing.py's).
"""

from __future__ import annotations

import json
import os

import pytest

from tools.two_process import run_two_process

SESSION_S = 4
NO_SUCH_CPU = 4096


def fifo_allowed() -> bool:
    """Can this host give a child SCHED_FIFO? (asked of a throw-away child)"""
    pid = os.fork()
    if pid == 0:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
            os._exit(0)
        except OSError:
            os._exit(1)
    return os.waitstatus_to_exitcode(os.waitpid(pid, 0)[1]) == 0


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    out = tmp_path_factory.mktemp("rtpolicy")
    summary = run_two_process("realtime", out, None, [
        "session.seed=7", f"session.duration_s={SESSION_S}",
        f"realtime.cpus=[{NO_SUCH_CPU}]"], gcs="")
    return summary, json.loads((out / "timing.json").read_text()), out


def test_the_session_flies_through_a_refused_policy(session):
    summary, timing, out = session
    assert summary["sim_time_s"] == pytest.approx(SESSION_S, abs=0.05)
    log = (out / "vehicle.log").read_text()
    assert f"WARNING: vehicle: pinning to CPUs [{NO_SUCH_CPU}] refused" in log
    att = timing["tasks"]["attitude_loop"]
    assert att["releases"] >= 0.95 * SESSION_S * 50 and att["missed"] == 0


def test_timing_json_says_what_each_computer_got(session):
    _, timing, _ = session
    assert timing["topology"] == "vehicle_process"
    per = timing["per_computer"]
    assert {"mcu1", "mcu2", "imu", "simulator"} <= set(per)
    proc = per["mcu1"]["process"]
    assert proc["role"] == "vehicle" and proc is not None
    assert per["mcu2"]["process"]["pid"] == proc["pid"]  # one process hosts both MCUs
    assert any(f"CPUs [{NO_SUCH_CPU}]" in w for w in proc["warnings"])
    assert proc["cpus"] == [] and proc["gc"] == "freeze"
    if fifo_allowed():
        assert proc["scheduler"] == "fifo" and proc["priority"] == 50
        assert proc["spin_us"] == 200
    else:
        assert proc["scheduler"] == "normal" and proc["spin_us"] == 1000
        assert any("SCHED_FIFO" in w for w in proc["warnings"])
    assert proc["gc_passes"]["passes"] >= 0 and proc["context_switches"]["voluntary"] > 0
    att = per["mcu1"]["tasks"]["attitude_loop"]
    assert att["releases"] == timing["tasks"]["attitude_loop"]["releases"]
    assert abs(att["rate_error_ppm"]) < 1000  # its own clock: the configured drift is 0


def test_the_camera_process_runs_below_the_mcus(session):
    """The render is a normal process at render_nice whatever the vehicle got (the FIFO
    policy is not inherited: SCHED_RESET_ON_FORK)."""
    summary, _, out = session
    cam = summary["camera_process"]
    assert cam["policy"]["role"] == "render" and cam["policy"]["kernel_policy"] == "other"
    assert cam["policy"]["kernel_nice"] >= 5 and not cam["policy"]["warnings"]
    assert cam["frames_sent"] >= 0.9 * SESSION_S * 1e6 / 55_000

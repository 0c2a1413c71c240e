"""MAVProxy (from PyPI) connects to a realtime session's GCS port and sees the vehicle.

MAVProxy depends on the non-headless ``opencv-python``, which must stay out of the project's
own environment (it ships ``opencv-python-headless``; the two cannot share a venv). So the test
builds MAVProxy its own virtual environment, cached at ``.venv-mavproxy/`` in the repository
(gitignored) and reused while it holds a working install. When the environment cannot be built
— no network, pip fails, or the install exceeds its time box — the test is skipped with the
reason. Set ``SITL_SKIP_MAVPROXY=1`` to skip it outright.

Proof that MAVProxy saw the vehicle comes from MAVProxy itself: its console lines ("Detected
vehicle 1:1", "online system 1", "Received N parameters") and the telemetry log it writes
(HEARTBEAT MAV_TYPE_OCTOROTOR from system 1 component 1, ATTITUDE, LOCAL_POSITION_NED).
"""

from __future__ import annotations

import os
import re
import shutil
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from pymavlink import mavutil

from tools.two_process import free_port, run_two_process

ROOT = Path(__file__).resolve().parents[2]
VENV = ROOT / ".venv-mavproxy"
READY = VENV / ".installed"  # written only after a complete, importable install
INSTALL_TIMEOUT_S = 600.0
SESSION_S = 25
CONNECT_TIMEOUT_S = 90.0  # session start-up (two processes, calibration) + first heartbeat

pytestmark = pytest.mark.peer


def _bin(name: str) -> Path:
    return VENV / ("Scripts" if os.name == "nt" else "bin") / name


def _venv_python() -> Path:
    return _bin("python.exe" if os.name == "nt" else "python")


def _last_line(text: str) -> str:
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    errors = [ln for ln in lines if ln.startswith("ERROR")]
    return (errors or lines or ["(no output)"])[-1]


def _installed() -> bool:
    if not READY.exists() or not _venv_python().exists():
        return False
    try:
        r = subprocess.run([str(_venv_python()), "-c", "import MAVProxy"],
                           capture_output=True, timeout=60)
    except (OSError, subprocess.TimeoutExpired):
        return False
    return r.returncode == 0


@pytest.fixture(scope="module")
def mavproxy() -> list[str]:
    """The command that runs MAVProxy from its own venv (built on first use)."""
    if os.environ.get("SITL_SKIP_MAVPROXY", "") not in ("", "0"):
        pytest.skip("SITL_SKIP_MAVPROXY is set")
    if not _installed():
        shutil.rmtree(VENV, ignore_errors=True)
        r = subprocess.run([sys.executable, "-m", "venv", str(VENV)],
                           capture_output=True, text=True, timeout=120)
        if r.returncode != 0:
            pytest.skip(f"cannot create a venv for MAVProxy: {_last_line(r.stderr + r.stdout)}")
        env = dict(os.environ, PIP_NO_INPUT="1", PIP_DISABLE_PIP_VERSION_CHECK="1")
        env.pop("PYTHONPATH", None)
        try:
            r = subprocess.run([str(_venv_python()), "-m", "pip", "install", "MAVProxy"],
                               capture_output=True, text=True, timeout=INSTALL_TIMEOUT_S,
                               env=env)
        except subprocess.TimeoutExpired:
            pytest.skip(f"pip install MAVProxy did not finish in {INSTALL_TIMEOUT_S:.0f} s")
        if r.returncode != 0:
            pytest.skip(f"pip install MAVProxy failed: {_last_line(r.stderr + r.stdout)}")
        if not _bin("mavproxy.py").exists():
            pytest.skip("pip installed MAVProxy but no mavproxy.py script appeared")
        READY.write_text("MAVProxy\n")
        if not _installed():
            READY.unlink(missing_ok=True)
            pytest.skip("MAVProxy installed but does not import in its venv")
    return [str(_venv_python()), str(_bin("mavproxy.py"))]


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10)


def test_mavproxy_connects_and_shows_the_octorotor(mavproxy, tmp_path):
    port = free_port(socket.SOCK_DGRAM)
    home = tmp_path / "home"
    state = tmp_path / "mavproxy"
    home.mkdir()
    console = tmp_path / "mavproxy.out"
    env = dict(os.environ, HOME=str(home), PYTHONUNBUFFERED="1")
    env.pop("PYTHONPATH", None)
    env.pop("DISPLAY", None)  # no console, no map: nothing may open a window
    # MAVProxy listens first (udpin), then the session's ground station sends to it (udpout).
    # param_ftp off: the vehicle speaks the plain parameter protocol, not MAVFTP.
    with open(console, "w", encoding="utf-8") as out:
        proc = subprocess.Popen(
            [*mavproxy, f"--master=udpin:127.0.0.1:{port}", "--non-interactive",
             f"--state-basedir={state}", "--cmd=set param_ftp 0"],
            cwd=home, env=env, stdin=subprocess.DEVNULL, stdout=out,
            stderr=subprocess.STDOUT)
    result: dict = {}

    def session() -> None:
        try:
            result["summary"] = run_two_process(
                "realtime", tmp_path / "session", None, [f"session.duration_s={SESSION_S}"],
                timeout_s=SESSION_S + 120, gcs=f"udpout:127.0.0.1:{port}")
        except Exception as e:  # reported by the main thread
            result["error"] = e

    runner = threading.Thread(target=session, daemon=True)
    try:
        time.sleep(1.0)  # let MAVProxy bind its port before the ground station sends
        runner.start()
        deadline = time.monotonic() + CONNECT_TIMEOUT_S
        text = ""
        while time.monotonic() < deadline:
            text = console.read_text(encoding="utf-8", errors="replace")
            if "online system 1" in text and re.search(r"Received \d+ parameters", text):
                break
            if proc.poll() is not None or not runner.is_alive():
                break
            time.sleep(0.25)
        time.sleep(2.0)  # a couple of seconds more telemetry into MAVProxy's tlog
        alive = proc.poll() is None
    finally:
        _stop(proc)
        runner.join(timeout=SESSION_S + 150)
    text = console.read_text(encoding="utf-8", errors="replace")
    print(text)
    assert "error" not in result, f"session failed: {result.get('error')}"
    assert not runner.is_alive(), "the realtime session did not end"
    assert result["summary"]["mode"] == "realtime"
    assert alive, f"MAVProxy exited early (status {proc.returncode}):\n{text}"

    # MAVProxy's console: the vehicle was detected and came online; the parameter request
    # went up through the ground station and MCU1's table came back.
    assert "Detected vehicle 1:1" in text, text
    assert "online system 1" in text, text
    m = re.search(r"Received (\d+) parameters", text)
    assert m and int(m.group(1)) > 0, text
    parm = state / "mav.parm"
    assert parm.exists() and "ATT_A1" in parm.read_text(), "MAVProxy saved no ATT_A1"

    # MAVProxy's own telemetry log.
    logged = re.search(r"Telemetry log: (\S+)", text)
    tlog = Path(logged.group(1)) if logged else state / "mav.tlog"
    assert tlog.exists(), f"no MAVProxy tlog at {tlog}"
    log = mavutil.mavlink_connection(str(tlog))
    counts: dict[str, int] = {}
    heartbeat_types = set()
    while (msg := log.recv_match()) is not None:
        if msg.get_type() == "BAD_DATA" or msg.get_srcSystem() != 1:
            continue
        counts[msg.get_type()] = counts.get(msg.get_type(), 0) + 1
        if msg.get_type() == "HEARTBEAT" and msg.get_srcComponent() == 1:
            heartbeat_types.add(msg.type)
    print(f"MAVProxy tlog {tlog}: {dict(sorted(counts.items()))}")
    assert heartbeat_types == {mavutil.mavlink.MAV_TYPE_OCTOROTOR}, heartbeat_types
    assert counts.get("ATTITUDE", 0) >= 10, counts
    assert counts.get("LOCAL_POSITION_NED", 0) >= 5, counts
    assert counts.get("PARAM_VALUE", 0) > 0, counts

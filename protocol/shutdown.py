"""Ending a session's processes cleanly, however they are asked to stop.

Every entry point (`sitl`, `firmware-sim`, `groundstation run`, `link-emulator`) turns
SIGINT and SIGTERM into a *request* to stop (`StopRequest`): the loop that is running ends at
its next step, logs are flushed, the summary is written with ``"ended": "interrupted"`` and
the time reached, one line goes to the terminal, and the process exits with the shell's
status for that signal, 128 + signal number (130 for SIGINT, 143 for SIGTERM). A second
SIGINT while stopping exits at once (SystemExit: `finally` blocks still run, no traceback);
a repeated SIGTERM changes nothing.

A child of a supervisor (`sitl run --mode lockstep|realtime` sets `SUPERVISOR_ENV` to its own
pid) also stops when the supervisor dies, even by SIGKILL: `die_with_parent` asks the kernel
for a SIGTERM on the parent's death (Linux `prctl(PR_SET_PDEATHSIG)`, through ctypes), or
where that is unavailable watches the parent pid from a thread — so a killed `sitl` leaves no
orphan flying on, holding its ports and sending to 14550.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import signal
import sys
import threading
import time
from collections.abc import Callable
from types import FrameType

SUPERVISOR_ENV = "OCTO_SITL_SUPERVISOR_PID"
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
PR_SET_PDEATHSIG = 1
PARENT_POLL_S = 0.25


def exit_status(signum: int) -> int:
    """The shell's exit status for a process ended by `signum` (130 SIGINT, 143 SIGTERM)."""
    return 128 + int(signum)


def signal_name(signum: int) -> str:
    return signal.Signals(signum).name


class StopRequest:
    """SIGINT/SIGTERM as a request to stop: `requested`, which signal, callbacks to run.

    `install()` takes over both signals (main thread only; elsewhere it does nothing and
    returns False). Callbacks run inside the signal handler, so they must only set flags
    (e.g. `Scheduler.stop`). `reason` says why, for the summary: the signal's name, and
    "supervisor died" when it came from `die_with_parent`.
    """

    def __init__(self) -> None:
        self.signum: int | None = None
        self.at_monotonic: float | None = None
        self._reason = ""
        self._orphaned = False
        self._callbacks: list[Callable[[], None]] = []
        self._previous: dict[int, object] = {}

    @property
    def reason(self) -> str:
        """Why the stop came. Asked again whenever read: PR_SET_PDEATHSIG fires when the
        supervisor's *thread* ends, which can be before the kernel has re-parented us (the
        supervisor's other threads still dying), so "supervisor died" may only show a moment
        after the signal — by the time a summary is written it does."""
        if not self._reason:
            return ""
        self._orphaned = self._orphaned or _parent_gone()
        return self._reason + (" (its supervisor died)" if self._orphaned else "")

    @property
    def requested(self) -> bool:
        return self.signum is not None

    @property
    def exit_status(self) -> int:
        """130/143 after a signal, else 0."""
        return 0 if self.signum is None else exit_status(self.signum)

    def on_stop(self, callback: Callable[[], None]) -> None:
        """Run `callback()` when the stop is requested (at once if it already was)."""
        self._callbacks.append(callback)
        if self.requested:
            callback()

    def request(self, signum: int, reason: str = "") -> None:
        """Ask to stop as if `signum` had arrived (first request wins)."""
        if self.requested:
            return
        self.signum = int(signum)
        self.at_monotonic = time.monotonic()
        self._reason = reason or signal_name(signum)
        self._orphaned = _parent_gone()
        for cb in tuple(self._callbacks):
            cb()

    def _handler(self, signum: int, frame: FrameType | None) -> None:
        if self.requested:
            if signum == signal.SIGINT:  # Ctrl-C again: the user will not wait
                raise SystemExit(exit_status(signum))
            return  # a repeated SIGTERM (supervisors repeat it): already stopping
        self.request(signum)

    def install(self) -> bool:
        """Handle SIGINT and SIGTERM from now on; False where signals cannot be handled."""
        if threading.current_thread() is not threading.main_thread():
            return False
        for sig in STOP_SIGNALS:
            self._previous[sig] = signal.signal(sig, self._handler)
        return True

    def restore(self) -> None:
        """Give the signals back their previous handlers."""
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)  # type: ignore[arg-type]
        self._previous.clear()

    def summary_block(self, planned_s: float | None = None) -> dict:
        """summary.json's account of how the session ended."""
        out: dict = {"ended": "interrupted" if self.requested else "completed"}
        if self.requested:
            out["interrupted_by"] = self.reason
        if planned_s is not None:
            out["planned_duration_s"] = planned_s
        return out


def _parent_gone() -> bool:
    expected = os.environ.get(SUPERVISOR_ENV)
    return bool(expected) and str(os.getppid()) != expected


def die_with_parent(parent_pid: int | None = None) -> None:
    """SIGTERM this process when its parent dies (also by SIGKILL).

    `parent_pid` None: only when started by a supervisor (`SUPERVISOR_ENV` names it), which
    must still be our parent. Linux: PR_SET_PDEATHSIG, then a check that the parent did not
    die before it was set; elsewhere a daemon thread polls the parent pid.
    """
    if parent_pid is None:
        env = os.environ.get(SUPERVISOR_ENV, "")
        if not env.isdigit():
            return
        parent_pid = int(env)
    armed = False
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
            armed = libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0) == 0
        except (OSError, AttributeError):
            armed = False
    if os.getppid() != parent_pid:  # gone already (or never ours): stop as if told
        os.kill(os.getpid(), signal.SIGTERM)
        return
    if not armed:
        def watch() -> None:
            while os.getppid() == parent_pid:
                time.sleep(PARENT_POLL_S)
            os.kill(os.getpid(), signal.SIGTERM)

        threading.Thread(target=watch, name="parent-watch", daemon=True).start()


def supervised_env(env: dict[str, str] | None = None) -> dict[str, str]:
    """The environment for a supervised child: it stops when this process dies."""
    return {**(os.environ if env is None else env), SUPERVISOR_ENV: str(os.getpid())}

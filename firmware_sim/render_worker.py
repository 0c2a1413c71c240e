"""The camera rig as its own process, for `realtime` sessions.

In the aircraft the cameras are separate hardware: exposing and reading out a frame takes
none of the microcontrollers' time. In the emulator a frame (every camera's image) costs
several ms of rendering,
and if that ran on the vehicle's scheduler thread every MCU task due meanwhile would start
that much late — the very timing a realtime session is there to measure. So in `realtime`
the vehicle's camera task only snapshots the pose at the exposure instant and computes the
frame's modelled arrival over the USB video link (both exactly as in line); this process
renders the frame and writes it on the video socket when its arrival time comes.

Rendering is the same code with the same random stream (`child_rng(seed, "camera")`, one
frame per exposure in exposure order), so a realtime session sees the frames an in-line
render would give. A frame that is not rendered by its arrival time is sent as soon as it is
ready and counted late (`late`, `max_late_us` in the summary's `camera_process`).

`lockstep` and `inprocess` keep rendering in line: there the clock waits for the work
anyway, and the flight must not depend on the host.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import socket
import time
from collections.abc import Callable
from functools import partial
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # the camera process imports only what it renders with (start-up time)
    from firmware_sim.vehicle.camera_rig import CameraSpec
    from firmware_sim.vehicle.image_model import RenderOptions
    from protocol.realtime_policy import RealtimeParams

#: Spin (µs) before a frame's arrival time after the coarse sleep.
SPIN_US = 300
#: How long a frame may wait for room in the station's socket before the station is taken
#: as gone. The video socket reaches this process with the vehicle's file description, which
#: the vehicle's timeout made non-blocking: without a timeout of its own here, a full socket
#: buffer (a station slow to read on a loaded host) made `sendall` fail part-way through a
#: frame instead of waiting.
SEND_TIMEOUT_S = 10.0


def _accept(listener: socket.socket) -> socket.socket | None:
    """A ground station waiting on the video port (non-blocking), or None."""
    try:
        s, _ = listener.accept()
    except (BlockingIOError, InterruptedError):
        return None
    s.settimeout(SEND_TIMEOUT_S)
    s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    return s


def _wait_until(due_ns: int) -> int:
    """Sleep, then spin, until the host's monotonic clock reaches `due_ns`; the lag (µs)."""
    gap_ns = due_ns - time.monotonic_ns()
    if gap_ns > SPIN_US * 1000:
        time.sleep((gap_ns - SPIN_US * 1000) / 1e9)
    while time.monotonic_ns() < due_ns:
        pass
    return (time.monotonic_ns() - due_ns) // 1000


class _Delivery:
    """Where the frames go: the station's video socket — or, with `listener` (the vehicle's
    video port), whichever station is connected now: frames are dropped while none is,
    and a station that connects again is served (`reconnects`)."""

    def __init__(self, video: socket.socket, listener: socket.socket | None) -> None:
        self.original = video
        self.current: socket.socket | None = video
        self.listener = listener
        if listener is not None:
            listener.setblocking(False)
        self.sent = self.dropped = self.reconnects = 0

    def send(self, frame: Callable[[], bytes]) -> None:
        """Send one frame (`frame()` encodes it; not called when there is no station)."""
        if self.current is None and self.listener is not None:
            self.current = _accept(self.listener)
            self.reconnects += self.current is not None
        if self.current is None:
            self.dropped += 1
            return
        try:
            self.current.sendall(frame())
        except OSError:
            if self.listener is None:
                raise
            if self.current is not self.original:
                self.current.close()
            self.current = None  # the station went away: wait for the next one
            self.dropped += 1
            return
        self.sent += 1

    def close(self) -> None:
        """End a reconnected station's stream (the vehicle process ends the original)."""
        from protocol.video_link import encode_end

        if self.current is not None and self.current is not self.original:
            try:
                self.current.sendall(encode_end())
            except OSError:
                pass
            self.current.close()


def _start_camera_process(realtime: RealtimeParams | None) -> dict[str, Any]:
    """The camera process's own set-up: Ctrl-C is the vehicle's to handle (it stops the
    cameras with a None request), the process dies with its parent (no orphan holding the
    video port) and yields the CPU to the MCU programs when the host is short of cores (the
    "render" role of `[realtime]`: a normal process at `render_nice`; a render is due only
    ~15 ms after its exposure). Returns the policy it got (the summary's
    `camera_process.policy`)."""
    import signal
    import sys

    from protocol.realtime_policy import RealtimeParams, apply_realtime_policy
    from protocol.shutdown import die_with_parent

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    die_with_parent(os.getppid())
    got = apply_realtime_policy("render", realtime or RealtimeParams())
    for w in got.warnings:
        print(f"camera: WARNING: {w}", file=sys.stderr, flush=True)
    policy = got.as_dict()
    # What the kernel says (the vehicle's FIFO is not inherited: SCHED_RESET_ON_FORK).
    policy["kernel_policy"] = "fifo" if os.sched_getscheduler(0) & ~getattr(
        os, "SCHED_RESET_ON_FORK", 0) == os.SCHED_FIFO else "other"
    policy["kernel_nice"] = os.nice(0)
    return policy


def _render_ms(render_ns: list[int]) -> dict[str, float]:
    r = np.array(render_ns, dtype=float) / 1e6 if render_ns else np.zeros(1)
    return {"median": float(np.median(r)), "p99": float(np.percentile(r, 99)),
            "max": float(r.max())}


def _worker_main(conn: Any, video: socket.socket, cameras: tuple[CameraSpec, ...],
                 options: RenderOptions | None, seed: int,
                 listener: socket.socket | None = None, renderer: Any = None,
                 realtime: RealtimeParams | None = None) -> None:
    """The camera process: render each requested exposure, send it at its arrival.

    With `listener` (the vehicle's video port), a ground station that goes away does not end
    the camera: frames are dropped (`dropped`) until a new station connects, which is then
    served (`reconnects`) and sent the END record when the session is over."""
    policy = _start_camera_process(realtime)
    from firmware_sim.rng import child_rng
    from firmware_sim.vehicle.camera_rig import build_rig
    from protocol.video_link import encode_frame

    # `renderer`: a vehicle's own camera (its `render(R, p, rng)` and `camera_ids`, e.g. the
    # landing's pad camera, `firmware_sim.parts.pad_camera.PadFrameRenderer`) instead of a rig.
    rig = renderer if renderer is not None else build_rig(cameras, options)
    rng = child_rng(seed, "camera")
    video.settimeout(SEND_TIMEOUT_S)  # sendall waits for room (see SEND_TIMEOUT_S)
    delivery = _Delivery(video, listener)
    seq = late = max_late_us = 0
    render_ns: list[int] = []
    conn.send("ready")
    try:
        while (req := conn.recv()) is not None:
            epoch_monotonic_us, exposure_us, R, pos, blank, arrivals = req
            c0 = time.perf_counter_ns()
            images = rig.render(np.array(R, dtype=float).reshape(3, 3),
                                np.array(pos, dtype=float), rng)
            if blank:
                images = tuple(np.zeros_like(im) for im in images)
            render_ns.append(time.perf_counter_ns() - c0)
            for t_us in arrivals:
                lag_us = _wait_until((epoch_monotonic_us + t_us) * 1000)
                late += lag_us > 1000
                max_late_us = max(max_late_us, int(lag_us))
                seq += 1
                delivery.send(partial(encode_frame, seq, exposure_us, t_us, images,
                                      rig.camera_ids))
    except (EOFError, OSError, KeyboardInterrupt):
        pass
    finally:
        delivery.close()
        try:
            conn.send({"frames_sent": delivery.sent, "late": late, "max_late_us": max_late_us,
                       "dropped": delivery.dropped, "reconnects": delivery.reconnects,
                       "render_ms": _render_ms(render_ns), "policy": policy})
        except (OSError, BrokenPipeError):
            pass


class RenderProcess:
    """The vehicle's handle on the camera process (`exposure_sink` of `VehicleSim`)."""

    def __init__(self, video: socket.socket, cameras: tuple[CameraSpec, ...],
                 options: RenderOptions | None, seed: int,
                 clock: Any, start_timeout_s: float = 60.0,
                 listener: socket.socket | None = None, renderer: Any = None,
                 realtime: RealtimeParams | None = None) -> None:
        """`cameras`, `options`: the rig's `CameraSpec`s and degradations (the camera
        process builds the same rig); `clock`: the vehicle's WallClock (its session epoch on
        the host's monotonic clock turns arrival times into instants the camera process can
        wait for);
        `listener`: the video port, to serve a restarted ground station; `renderer`: a
        picklable camera of the vehicle's own to render with instead of the rig (`cameras`,
        `options` then unused); `realtime`: the session's `[realtime]` (the camera
        process's niceness)."""
        self._clock = clock
        ctx = mp.get_context("spawn")  # a clean interpreter: no inherited threads or locks
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=_worker_main, name="camera",
                                 args=(child, video, cameras, options, seed, listener,
                                       renderer, realtime),
                                 daemon=True)
        self._proc.start()
        child.close()
        if not self._conn.poll(start_timeout_s) or self._conn.recv() != "ready":
            self._proc.kill()
            raise RuntimeError("the camera process did not start")
        self.requests = 0
        self.stats: dict[str, Any] = {}

    def __call__(self, exposure_us: int, R_world_body: Any, p_world_body: tuple,
                 blank: bool, arrivals_us: list[int]) -> None:
        """Queue one exposure (pose at the exposure instant, its modelled arrivals)."""
        R = tuple(float(v) for v in np.asarray(R_world_body, dtype=float).ravel())
        pos = tuple(float(v) for v in p_world_body)
        self._conn.send((self._clock.epoch_monotonic_us, int(exposure_us), R, pos,
                         bool(blank), [int(t) for t in arrivals_us]))
        self.requests += 1

    def close(self, timeout_s: float = 10.0) -> dict[str, Any]:
        """Let the camera process send what it has queued, stop it; its statistics."""
        try:
            self._conn.send(None)
            if self._conn.poll(timeout_s):
                self.stats = self._conn.recv()
        except (OSError, EOFError):
            pass
        self._proc.join(timeout_s)
        if self._proc.is_alive():
            self._proc.kill()
            self._proc.join(1.0)
        self._conn.close()
        self.stats["requests"] = self.requests
        return self.stats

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
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # the camera process imports only what it renders with (start-up time)
    from firmware_sim.vehicle.camera_rig import CameraSpec
    from firmware_sim.vehicle.image_model import RenderOptions

#: Spin (µs) before a frame's arrival time after the coarse sleep.
SPIN_US = 300
#: Niceness added to the camera process: on a host short of cores the vehicle's MCU tasks,
#: not the render, get the CPU first (a render is due only ~15 ms after its exposure).
NICE = 5


def _accept(listener: socket.socket) -> socket.socket | None:
    """A ground station waiting on the video port (non-blocking), or None."""
    try:
        s, _ = listener.accept()
    except (BlockingIOError, InterruptedError):
        return None
    s.setblocking(True)
    s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    return s


def _worker_main(conn: Any, video: socket.socket, cameras: tuple[CameraSpec, ...],
                 options: RenderOptions | None, seed: int,
                 listener: socket.socket | None = None, renderer: Any = None) -> None:
    """The camera process: render each requested exposure, send it at its arrival.

    With `listener` (the vehicle's video port), a ground station that goes away does not end
    the camera: frames are dropped (`dropped`) until a new station connects, which is then
    served (`reconnects`) and sent the END record when the session is over."""
    import signal

    from protocol.shutdown import die_with_parent

    # The vehicle process stops the cameras (a None request); a Ctrl-C at its terminal is
    # its to handle, and if it dies, so does this process (no orphan holding the video port).
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    die_with_parent(os.getppid())
    from firmware_sim.rng import child_rng
    from firmware_sim.vehicle.camera_rig import build_rig
    from protocol.video_link import encode_end, encode_frame

    try:  # the cameras yield the CPU to the MCU programs when the host is short of cores
        os.nice(NICE)
    except OSError:
        pass
    # The socket arrives here as a copy of the vehicle's, whose file description is
    # non-blocking (the vehicle's timeout) while this copy believes it blocks: a station that
    # falls behind would make a send fail mid-frame. Writing frames whole, waiting for the
    # station, is this process's job.
    video.setblocking(True)
    # `renderer`: a vehicle's own camera (its `render(R, p, rng)` and `camera_ids`, e.g. the
    # landing's pad camera, `firmware_sim.parts.pad_camera.PadFrameRenderer`) instead of a rig.
    rig = renderer if renderer is not None else build_rig(cameras, options)
    rng = child_rng(seed, "camera")
    seq = sent = late = dropped = reconnects = 0
    original = video
    current: socket.socket | None = video
    if listener is not None:
        listener.setblocking(False)
    max_late_us = 0
    render_ns: list[int] = []
    conn.send("ready")
    try:
        while True:
            req = conn.recv()
            if req is None:
                break
            epoch_monotonic_us, exposure_us, R, pos, blank, arrivals = req
            c0 = time.perf_counter_ns()
            images = rig.render(np.array(R, dtype=float).reshape(3, 3),
                                np.array(pos, dtype=float), rng)
            if blank:
                images = tuple(np.zeros_like(im) for im in images)
            render_ns.append(time.perf_counter_ns() - c0)
            for t_us in arrivals:
                due_ns = (epoch_monotonic_us + t_us) * 1000
                gap_ns = due_ns - time.monotonic_ns()
                if gap_ns > SPIN_US * 1000:
                    time.sleep((gap_ns - SPIN_US * 1000) / 1e9)
                while time.monotonic_ns() < due_ns:
                    pass
                lag_us = (time.monotonic_ns() - due_ns) // 1000
                if lag_us > 1000:
                    late += 1
                max_late_us = max(max_late_us, int(lag_us))
                seq += 1
                if current is None and listener is not None:
                    current = _accept(listener)
                    reconnects += current is not None
                if current is None:
                    dropped += 1
                    continue
                try:
                    current.sendall(encode_frame(seq, exposure_us, t_us, images,
                                                 rig.camera_ids))
                except OSError:
                    if listener is None:
                        raise
                    if current is not original:
                        current.close()
                    current = None  # the station went away: wait for the next one
                    dropped += 1
                    continue
                sent += 1
    except (EOFError, OSError, KeyboardInterrupt):
        pass
    finally:
        if current is not None and current is not original:
            try:  # a reconnected station; the vehicle process ends the original itself
                current.sendall(encode_end())
            except OSError:
                pass
            current.close()
        r = np.array(render_ns, dtype=float) / 1e6 if render_ns else np.zeros(1)
        try:
            conn.send({"frames_sent": sent, "late": late, "max_late_us": max_late_us,
                       "dropped": dropped, "reconnects": reconnects,
                       "render_ms": {"median": float(np.median(r)),
                                     "p99": float(np.percentile(r, 99)),
                                     "max": float(r.max())}})
        except (OSError, BrokenPipeError):
            pass


class RenderProcess:
    """The vehicle's handle on the camera process (`exposure_sink` of `VehicleSim`)."""

    def __init__(self, video: socket.socket, cameras: tuple[CameraSpec, ...],
                 options: RenderOptions | None, seed: int,
                 clock: Any, start_timeout_s: float = 60.0,
                 listener: socket.socket | None = None, renderer: Any = None) -> None:
        """`cameras`, `options`: the rig's `CameraSpec`s and degradations (the camera
        process builds the same rig); `clock`: the vehicle's WallClock (its session epoch on
        the host's monotonic clock turns arrival times into instants the camera process can
        wait for);
        `listener`: the video port, to serve a restarted ground station; `renderer`: a
        picklable camera of the vehicle's own to render with instead of the rig (`cameras`,
        `options` then unused)."""
        self._clock = clock
        ctx = mp.get_context("spawn")  # a clean interpreter: no inherited threads or locks
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=_worker_main, name="camera",
                                 args=(child, video, cameras, options, seed, listener,
                                       renderer),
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

"""The camera process delivers every frame, whole, to a station that is slow to read."""

from __future__ import annotations

import socket
import time

import numpy as np

from firmware_sim.render_worker import RenderProcess
from firmware_sim.vehicle.camera_rig import PAPER_STEREO
from firmware_sim.vehicle.image_model import RenderOptions
from protocol.video_link import VideoFrame, read_record


class _Clock:
    def __init__(self) -> None:
        self.epoch_monotonic_us = time.monotonic_ns() // 1000


def test_a_full_socket_buffer_makes_the_camera_wait_not_drop() -> None:
    """The vehicle's video socket has a timeout, so its file description — shared with the
    camera process — is non-blocking; the camera process must still wait for room when the
    station stops reading for a while (a loaded host), not fail part-way through a frame."""
    vehicle_end, station_end = socket.socketpair()
    vehicle_end.settimeout(5.0)  # as firmware_sim.process does with the accepted connection
    frames = 6  # 460 kB each: far more than the socket buffers hold
    rp = RenderProcess(vehicle_end, PAPER_STEREO, RenderOptions(image_noise=2.0), seed=3,
                       clock=_Clock())
    try:
        R, p = np.eye(3), (0.0, 1.4, 0.6)
        for k in range(frames):
            rp(k * 55_000, R, p, False, [k * 1000])
        time.sleep(1.5)  # the station reads nothing meanwhile: the buffers fill
        station_end.settimeout(30.0)
        got = [read_record(station_end) for _ in range(frames)]
    finally:
        stats = rp.close()
        station_end.close()
        vehicle_end.close()
    assert all(isinstance(f, VideoFrame) for f in got)
    assert [f.seq for f in got] == list(range(1, frames + 1))  # type: ignore[union-attr]
    assert all(im.shape == (240, 320, 3) for f in got for im in f.images)  # type: ignore[union-attr]
    assert stats["frames_sent"] == frames and stats.get("dropped", 0) == 0, stats

"""The realtime camera process on a slow ground station (a regression: the station fell
behind on a loaded host, the camera process's send failed mid-frame, it dropped the station
and the stream was left cut inside a FRAME — the station then read the vehicle's END as image
bytes and died on "video link closed by the peer")."""

from __future__ import annotations

import socket
import time

import numpy as np

from firmware_sim.render_worker import RenderProcess
from firmware_sim.vehicle.camera_rig import PAPER_STEREO
from firmware_sim.vehicle.image_model import RenderOptions
from protocol.clock import WallClock
from protocol.video_link import VideoFrame, VideoStreamDecoder, encode_end

FRAMES = 8


def test_frames_reach_a_station_that_reads_late_whole_and_in_order() -> None:
    vehicle_side, station_side = socket.socketpair()
    vehicle_side.settimeout(60.0)  # as the vehicle's accepted video connection has it
    clock = WallClock()
    cam = RenderProcess(vehicle_side, PAPER_STEREO, RenderOptions(), seed=3, clock=clock)
    R = np.eye(3)
    try:
        for k in range(FRAMES):  # every frame due now: ~0.9 MB in flight, more than a
            now = clock.now_us()  # socket buffer holds while the station is not reading
            cam(k * 55_000, R, (0.0, 1.4, 0.6), False, [now + 1000])
        time.sleep(1.0)  # the station is busy: the camera process must wait, not give up
        dec = VideoStreamDecoder()
        frames: list[VideoFrame] = []
        station_side.settimeout(10.0)
        deadline = time.monotonic() + 30.0
        while len(frames) < FRAMES and time.monotonic() < deadline:
            frames += [r for r in dec.feed(station_side.recv(1 << 16))
                       if isinstance(r, VideoFrame)]
    finally:
        stats = cam.close()
    assert [f.exposure_us for f in frames] == [k * 55_000 for k in range(FRAMES)]
    assert all(f.camera_ids == (0, 1) and f.images[0].shape[:2] == (240, 320) for f in frames)
    assert not dec.ledger.rejected  # no bad or cut record
    assert stats["frames_sent"] == FRAMES and stats["dropped"] == 0
    # and the vehicle's END still arrives after them, readable
    vehicle_side.sendall(encode_end())
    assert dec.feed(station_side.recv(1 << 16)) == [None]

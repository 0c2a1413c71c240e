"""The station's side of the simulator's video stream when it ends badly: a stream cut inside a
FRAME (the vehicle died mid-send) ends the feed with its reason, not with an internal error."""

from __future__ import annotations

import socket

import numpy as np

from groundstation.frame_feed import FeedFrame, SimVideoFeed
from protocol.video_link import VideoStreamDecoder, encode_end, encode_frame


def _feed() -> tuple[SimVideoFeed, socket.socket]:
    station_side, vehicle_side = socket.socketpair()
    return SimVideoFeed(station_side, VideoStreamDecoder(), lambda: None), vehicle_side


def test_frames_then_end() -> None:
    feed, vehicle = _feed()
    img = np.full((4, 6), 7, np.uint8)
    vehicle.sendall(encode_frame(1, 0, 100, (img,), (0,)) + encode_end())
    (frame,) = feed.poll()
    assert isinstance(frame, FeedFrame) and frame.camera_ids == (0,)
    assert np.array_equal(frame.images[0], img)
    assert feed.poll() == [None] and feed.error is None


def test_a_stream_cut_inside_a_frame_ends_the_feed_with_its_reason() -> None:
    feed, vehicle = _feed()
    img = np.zeros((30, 40, 3), np.uint8)
    rec = encode_frame(1, 0, 100, (img, img), (0, 1))
    vehicle.sendall(rec[: len(rec) // 2])
    vehicle.close()
    got: list = []
    while None not in got:
        got += feed.poll()
    assert got == [None]
    assert feed.error is not None and "before the vehicle's END" in feed.error
    feed.close()

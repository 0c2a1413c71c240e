"""The ground PC's side of seed 003's landing: frames in, LANDING_TARGET out on the modem.

Each frame from the video link is processed by the pad vision (`groundstation.landing_vision`);
the result leaves `processing_us` after the frame's arrival (the vision's cost, a fixed figure
so runs repeat bit for bit — measured in `benchmarks/bench_pad_vision.py`), packed by pymavlink
(`MavlinkEndpoint`, sysid 255: a GCS): VISION_SPEED_ESTIMATE first (its stamp, the two frames'
mid-time, is older), then LANDING_TARGET (the exposure). The bytes go on the modem link
(`protocol.link.Link`) and reach `deliver(t_us, bytes)` — the vehicle's radio — at their
arrival.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from groundstation.landing_vision import PadVision
from protocol.link import Link
from protocol.mavlink_endpoint import MavlinkEndpoint
from protocol.mavlink_mapping import pad_fix_to_msg, pad_velocity_to_msg
from protocol.scheduler import PRIO_DELIVERY, Scheduler
from protocol.transports.memory import InMemoryPair


class LandingGroundStation:
    """Pad vision on arriving frames; its fixes sent to the vehicle over the modem."""

    def __init__(self, vision: PadVision, modem: Link, sched: Scheduler,
                 deliver: Callable[[int, bytes], None], processing_us: int) -> None:
        if processing_us < 0:
            raise ValueError(f"processing_us must be ≥ 0, got {processing_us}")
        self.vision = vision
        self.modem = modem
        self.sched = sched
        self.deliver = deliver
        self.processing_us = int(processing_us)
        self._out, self._peer = InMemoryPair("gcs_uplink")
        self.endpoint = MavlinkEndpoint(self._out, sysid=255, compid=190)
        self.sent: list[tuple[int, int, tuple]] = []  # (send µs, exposure µs, position)

    def on_frame(self, exposure_us: int, arrival_us: int, image: np.ndarray) -> None:
        fix, vel = self.vision.process(exposure_us, image)
        if fix is None:
            return
        t_send = arrival_us + self.processing_us
        frames = []
        if vel is not None:
            frames.append(self.endpoint.send(pad_velocity_to_msg(vel)))
        frames.append(self.endpoint.send(pad_fix_to_msg(fix)))
        self._peer.read()  # the frames are taken from the endpoint's return values
        data = b"".join(frames)
        self.sent.append((t_send, exposure_us, fix.position_m))
        for t in self.modem.send(t_send, len(data)):
            self.sched.at(t, self.deliver, t, data, priority=PRIO_DELIVERY)

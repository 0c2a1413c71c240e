"""The landing vehicle's downward camera part: renders the pad, the frame crosses the video link.

At each exposure (`period_us`, `phase_us`) the camera (`firmware_sim.vehicle.pad_scene.PadCamera`:
exact-area rendering, seeded sensor noise) draws the pad from the plant's true pose; the frame
(width × height bytes) is sent on the video link (`protocol.link.Link`: serialisation and
delay), and `frame_sink(exposure_us, arrival_us, image)` — the ground station's vision — is
called at its arrival.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from firmware_sim.vehicle.pad_scene import PadCamera
from firmware_sim.vehicle.quadrotor import Quadrotor
from protocol.frames import euler_zyx_to_R
from protocol.link import Link
from protocol.scheduler import PRIO_CAMERA, PRIO_DELIVERY, Scheduler, TaskSpec

FrameSink = Callable[[int, int, np.ndarray], None]


class PadCameraPart:
    """One downward camera on the quadrotor, its schedule and its video link."""

    def __init__(self, camera: PadCamera, plant: Quadrotor, period_us: int, phase_us: int,
                 video_link: Link, sched: Scheduler, frame_sink: FrameSink) -> None:
        if period_us <= 0:
            raise ValueError(f"camera period_us must be > 0, got {period_us}")
        self.camera = camera
        self.plant = plant
        self.period_us = int(period_us)
        self.phase_us = int(phase_us)
        self.video_link = video_link
        self.sched = sched
        self.frame_sink = frame_sink
        self.frame_bytes = camera.camera.width * camera.camera.height
        self.exposures = 0
        self.on_exposure: Callable[[int], None] | None = None  # an observer (the truth)

    def task_table(self) -> list[TaskSpec]:
        return [TaskSpec("pad_camera", self.expose, self.period_us, phase_us=self.phase_us,
                         priority=PRIO_CAMERA, computer="camera")]

    def expose(self, t_us: int) -> None:
        q = self.plant
        if self.on_exposure is not None:
            self.on_exposure(t_us)
        R = euler_zyx_to_R(q.x[8], q.x[7], q.x[6])
        image = self.camera.render(R, np.array(q.x[0:3])).image
        self.exposures += 1
        for t in self.video_link.send(t_us, self.frame_bytes):
            self.sched.at(t, self.frame_sink, t_us, t, image, priority=PRIO_DELIVERY)

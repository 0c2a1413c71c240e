"""The camera-rig part: every camera exposes together, its frame crosses the USB video link.

At each exposure (`[camera]` period and phase) the rig renders what its cameras see from the
plant's pose (`firmware_sim.vehicle.camera_rig`), and the frame — every camera's image, with
their ids — reaches the session's `frame_sink` at the arrival the video link model computes.
With an `exposure_sink` (a realtime vehicle process whose cameras render in a process of
their own, `firmware_sim.render_worker`) only the pose and the arrivals are handed over here,
so rendering never holds up the MCU tasks. A camera blackout (`[faults] camera_blackout_s`)
covers the lenses: the frames still travel, black.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from firmware_sim.config import CameraParams
from firmware_sim.faults import FaultParams, in_windows, windows_us
from firmware_sim.vehicle.camera_rig import CameraRig
from firmware_sim.vehicle.dynamics import Aircraft
from protocol.link import Link
from protocol.scheduler import PRIO_CAMERA, PRIO_DELIVERY, Scheduler, TaskSpec

#: Host time (µs) an exposure may take on a wall clock: there the render runs in the camera
#: process, and the task only snapshots the pose.
BUDGET_US = 2000
FrameSink = Callable[[int, int, tuple[np.ndarray, ...], tuple[int, ...]], None]


class Cameras:
    """The rig on the airframe, its schedule, its video link."""

    def __init__(self, params: CameraParams, rig: CameraRig, rng: np.random.Generator,
                 plant: Aircraft, video_link: Link, sched: Scheduler, faults: FaultParams,
                 frame_sink: FrameSink | None = None,
                 on_exposure: Callable[[int, Aircraft], None] | None = None,
                 on_arrival: Callable[[int, int], None] | None = None) -> None:
        """`on_exposure(t_us, plant)`, `on_arrival(exposure_us, t_us)`: observers (the
        probe's truth at the exposure and the frame's arrival at the ground PC)."""
        self.params = params
        self.rig = rig
        self.rng = rng
        self.plant = plant
        self.video_link = video_link
        self.sched = sched
        self.frame_sink = frame_sink
        self.on_exposure = on_exposure
        self.on_arrival = on_arrival
        self.frame_bytes = rig.frame_bytes(params.bytes_per_pixel)
        self._blackout = windows_us(faults.camera_blackout_s)
        # exposure_sink(exposure_us, R_world_body, p_world_body, blank, arrivals_us): set by
        # a realtime vehicle process that renders in a separate process (render_worker);
        # None renders here, in line.
        self.exposure_sink: Callable[..., Any] | None = None

    def task_table(self) -> list[TaskSpec]:
        return [TaskSpec("camera", self.expose, self.params.period_us,
                         phase_us=self.params.phase_us, budget_us=BUDGET_US,
                         priority=PRIO_CAMERA, computer="cameras")]

    def expose(self, t_us: int) -> None:
        """One exposure: render the frame the cameras see now (or, with an
        `exposure_sink`, hand the pose to whatever renders and delivers it elsewhere)."""
        p = self.plant
        blank = bool(self._blackout and in_windows(t_us, self._blackout))
        if self.on_exposure is not None:
            self.on_exposure(t_us, p)
        arrivals = self.video_link.send(t_us, self.frame_bytes)
        images: tuple[np.ndarray, ...] | None = None
        if self.exposure_sink is not None:
            # bookkeeping only below: the images travel on their own
            self.exposure_sink(t_us, p.rotation(), tuple(p.pos), blank, arrivals)
        else:
            images = self.rig.render(np.array(p.rotation()), np.array(p.pos), self.rng)
            if blank:  # injected: lens covered
                images = tuple(np.zeros_like(im) for im in images)
        for t in arrivals:
            self.sched.at(t, self._arrives, t_us, images, priority=PRIO_DELIVERY)

    def _arrives(self, exposure_us: int, images: tuple[np.ndarray, ...] | None) -> None:
        now = self.sched.clock.now_us()
        if self.on_arrival is not None:
            self.on_arrival(exposure_us, now)
        if self.frame_sink is not None and images is not None:
            self.frame_sink(exposure_us, now, images, self.rig.camera_ids)

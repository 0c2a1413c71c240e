"""Seed 001's vehicle: Ozawa & Chaumette's quadrotor with one downward camera over four
coplanar landmarks, flown by the image-moment law (56) with the virtual spring.

A composition of parts (`firmware_sim.parts`), each declaring its tasks as data:

- `WrenchQuadrotor`, the plant (seed 001's airframe on the shared quadrotor): `physics`
  every 250 µs (batch), PRIO_PHYSICS;
- `GravityImu`, ʳy and ʳω: `imu` every 1 ms, PRIO_SENSOR;
- `LandmarkCamera`, the projected landmarks (+ noise): `camera` every 33 ms (10 ms in case 4),
  PRIO_SENSOR + 5;
- `IbvsComputer`, the on-board program: `ibvs_frame` (triggered by each frame, just after the
  camera) and `ibvs_law` every 1 ms, PRIO_CONTROL, on its own `ClockView`;
- `IbvsProbe`, the observer: `probe` every 1 ms, PRIO_LOG.

At one instant the plant has stepped to it, the IMU samples, the camera exposes and triggers
the frame task, the law forms (τ1, τ2) and the probe records — the order of the paper's
simulation (§6). Everything random is seeded from the case's seed (the IMU's and the camera's
streams apart), so a run repeats bit for bit. Built from an `IbvsCase`
(`firmware_sim.ozawa_config`, `configs/ozawa/caseN.toml`) on any `Scheduler`; on `SimClock`,
`tools.ibvs_harness.run_case` flies it.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from firmware_sim.control.ibvs_controller import SpringIbvsController
from firmware_sim.control.ibvs_spring import desired_view
from firmware_sim.estimation.gravity_direction import GravityDirectionFilter
from firmware_sim.ozawa_config import IbvsCase
from firmware_sim.parts import bind, task_table
from firmware_sim.parts.gravity_imu import GravityImu
from firmware_sim.parts.ibvs_computer import IbvsComputer
from firmware_sim.parts.ibvs_probe import IbvsLog, IbvsProbe
from firmware_sim.parts.landmark_camera import LandmarkCamera
from firmware_sim.parts.wrench_plant import WrenchQuadrotor
from firmware_sim.vehicle.imu import Imu
from firmware_sim.vehicle.landmarks import normalised_points
from firmware_sim.vehicle.quadrotor import Quadrotor
from firmware_sim.vehicle.quadrotor_params import ozawa_chaumette
from firmware_sim.vehicle.quadrotor_sensors import quadrotor_imu_params
from protocol.frames import paper_to_ned
from protocol.scheduler import Scheduler, Task, TaskSpec


def _yaw_R(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def goal_image(case: IbvsCase) -> np.ndarray:
    """The landmarks' pixels (noise-free) seen from the goal pose, level: the desired view s*,
    from the case's image source."""
    v = case.vision
    cam = LandmarkCamera(None, v.camera.camera(), v.landmarks_m,
                         v.period_us, clip_to_image=v.clip_to_image,
                         rendered=v.source == "rendered", landmark_radius_m=v.landmark_radius_m)
    view = cam.view(_yaw_R(case.goal.yaw_rad), np.asarray(case.goal.position_m))
    if not cam.seen(view):
        raise ValueError("the landmarks are not all in the image at the goal pose")
    return view.uv


class OzawaQuadrotor:
    """The parts of one seed-001 vehicle, built from `case`, ending the flight when it leaves
    the law's or the plant's domain (`outcome` says why): `on_end(reason)` is told, or, without
    one (the harness), `sched` is stopped."""

    kind = "ozawa"

    def __init__(self, case: IbvsCase, sched: Scheduler,
                 on_end: Callable[[str], None] | None = None) -> None:
        self.case = case
        self.sched = sched
        self.on_end = on_end
        self.outcome = "completed"
        rng = np.random.default_rng(case.seed)
        r_imu, r_cam = rng.spawn(2)
        ps = case.plant
        params = ozawa_chaumette(ps.d1, ps.d2, k1_n=ps.k1_n, c1=ps.c1, c2=ps.c2)
        body = Quadrotor(params, case.physics_dt_us)
        body.reset(0, paper_to_ned(case.start.position_m), (0.0, 0.0, -case.start.yaw_rad))
        self.plant = WrenchQuadrotor(body, ideal=ps.actuators == "ideal", on_error=self.stop)
        imu = Imu(quadrotor_imu_params(rate_hz=1e6 / case.control_period_us), r_imu) \
            if case.imu.model == "noisy" else None
        self.imu = GravityImu(self.plant, case.control_period_us, imu,
                              GravityDirectionFilter(case.imu.filter_tau_s))
        cam = case.vision.camera.camera()
        v = case.vision
        self.camera = LandmarkCamera(self.plant, cam, v.landmarks_m, v.period_us, v.noise_px,
                                     v.clip_to_image, r_cam, rendered=v.source == "rendered",
                                     landmark_radius_m=v.landmark_radius_m,
                                     image_noise=v.image_noise)
        desired = desired_view(normalised_points(cam, goal_image(case)), case.goal.position_m[2])
        self.controller = SpringIbvsController(desired, case.gains, case.law)
        self.computer = IbvsComputer(self.controller, cam, self.imu, self.plant.apply,
                                     case.control_period_us, case.vision.period_us,
                                     on_error=self.stop)
        self.probe = IbvsProbe(self.plant, self.computer, case.control_period_us, case.goal)
        self.camera.observers.append(self.probe.on_frame)
        self.parts = [self.plant, self.imu, self.camera, self.computer, self.probe]

    def task_table(self) -> list[TaskSpec]:
        return task_table(self.parts)

    def bind(self, tasks: dict[str, Task]) -> None:
        """The entered tasks: the camera's frames go to the program's triggered frame task."""
        bind(self.parts, tasks)
        frame_task = tasks["ibvs_frame"]
        self.camera.deliver = lambda t_us, uv: self.sched.trigger(frame_task, t_us, uv)

    @property
    def ended(self) -> bool:
        """Has the flight ended before its time (`outcome` the reason)?"""
        return self.outcome != "completed"

    def stop(self, reason: str) -> None:
        """End the flight (the first reason is kept; `on_end` is told once)."""
        if not self.ended:
            self.outcome = reason
            if self.on_end is not None:
                self.on_end(reason)
        if self.on_end is None:
            self.sched.stop()

    def log(self) -> IbvsLog:
        return self.probe.log(self.outcome, len(self.case.vision.landmarks_m))

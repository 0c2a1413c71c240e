"""Seed 002's sensors and the ground robot as parts, each sampled at its own rate.

The IMU (gyro + accelerometer, y = kΩ + β + η), the ultrasonic altimeter (54) and the downward
camera (55)–(57) each sample the plant at their own period (`task_table`) and hand their
sample, stamped with its capture instant, to the on-board computer: the IMU and altimeter at
once (they are wired to the autopilot board), the camera's measurement when the on-board
image processing has finished with the frame (`vision_processing_us` after the exposure).
The ground robot is a pure function of time (`firmware_sim.vehicle.ground_robot`); it tells
the vehicle its intended motion (V_t, u₁, u₂ — the feed-forward of §7.6), never its position.
"""

from __future__ import annotations

from collections.abc import Callable

from firmware_sim.vehicle.ground_robot import RobotState, Unicycle
from firmware_sim.vehicle.imu import Imu
from firmware_sim.vehicle.quadrotor import Quadrotor
from firmware_sim.vehicle.quadrotor_sensors import (
    AltimeterReading,
    DownCamera,
    UltrasonicAltimeter,
    VisionMeasurement,
)
from protocol.frames import euler_zyx_to_R
from protocol.records import ImuSample
from protocol.scheduler import PRIO_DELIVERY, PRIO_SENSOR, Scheduler, TaskSpec

#: Host time (µs) a sensor release may take on a wall clock before it counts as an overrun.
BUDGET_US = 1000


class GroundRobot:
    """The target's carrier: its state at any session instant."""

    def __init__(self, robot: Unicycle) -> None:
        self.robot = robot

    def state(self, t_us: int) -> RobotState:
        return self.robot.state(max(0, t_us) * 1e-6)


class ImuPart:
    """The gyros and accelerometers, sampled by the on-board processor at the IMU rate."""

    def __init__(self, imu: Imu, plant: Quadrotor,
                 deliver: Callable[[ImuSample], None]) -> None:
        self.imu = imu
        self.plant = plant
        self.deliver = deliver

    def task_table(self) -> list[TaskSpec]:
        p = self.imu.p
        return [TaskSpec("imu", self.sample, p.period_us, phase_us=p.phase_us,
                         budget_us=BUDGET_US, priority=PRIO_SENSOR, computer="imu")]

    def sample(self, t_us: int) -> None:
        tr = self.plant.truth()
        phi, theta, psi = tr.euler_rad
        R = euler_zyx_to_R(psi, theta, phi)
        self.deliver(self.imu.sample(t_us, list(tr.body_rates_rad_s),
                                     list(self.plant.specific_force),
                                     tuple(map(tuple, R))))  # type: ignore[arg-type]


class AltimeterPart:
    """The ultrasonic range finder: y₁ = h + η₁ (54), nothing outside its range."""

    def __init__(self, altimeter: UltrasonicAltimeter, plant: Quadrotor,
                 deliver: Callable[[AltimeterReading], None]) -> None:
        self.altimeter = altimeter
        self.plant = plant
        self.deliver = deliver
        self.out_of_range = 0

    def task_table(self) -> list[TaskSpec]:
        return [TaskSpec("altimeter", self.sample, self.altimeter.p.period_us,
                         budget_us=BUDGET_US, priority=PRIO_SENSOR, computer="altimeter")]

    def sample(self, t_us: int) -> None:
        reading = self.altimeter.sample(t_us, -self.plant.x[2])
        if reading is None:
            self.out_of_range += 1
            return
        self.deliver(reading)


class DownCameraPart:
    """The downward camera and its on-board image processing: the patch's centroid, size and
    heading in the image (`DownCamera`), ready `processing_us` after the exposure."""

    def __init__(self, camera: DownCamera, plant: Quadrotor, robot: GroundRobot,
                 sched: Scheduler, processing_us: int,
                 deliver: Callable[[int, VisionMeasurement], None],
                 on_exposure: Callable[[int], None] | None = None) -> None:
        """`deliver(ready_us, measurement)` (its `t_us` is the exposure); `on_exposure(t_us)`
        an observer (the probe)."""
        self.camera = camera
        self.plant = plant
        self.robot = robot
        self.sched = sched
        self.processing_us = processing_us
        self.deliver = deliver
        self.on_exposure = on_exposure
        self.frames = 0
        self.not_in_view = 0

    def task_table(self) -> list[TaskSpec]:
        return [TaskSpec("camera", self.expose, self.camera.p.period_us, budget_us=BUDGET_US,
                         priority=PRIO_SENSOR, computer="down_camera")]

    def expose(self, t_us: int) -> None:
        tr = self.plant.truth()
        rs = self.robot.state(t_us)
        self.frames += 1
        if self.on_exposure is not None:
            self.on_exposure(t_us)
        vm = self.camera.sample(t_us, tr.position_ned_m, tr.euler_rad, rs.position_ne_m,
                                rs.heading_rad)
        if vm is None:
            self.not_in_view += 1
            return
        ready = t_us + self.processing_us
        if self.processing_us == 0:
            self.deliver(ready, vm)
        else:
            self.sched.at(ready, self.deliver, ready, vm, priority=PRIO_DELIVERY)

"""What seed 001's vehicle sends down the modem, and the law's gains as MAVLink parameters.

The quadrotor's downlink tick (`firmware_sim.quadrotor.telemetry.QuadrotorTelemetry`: the same
streams, rates, budget and SYS_STATUS health rule), reading this vehicle instead of an EKF —
the seed's vehicle has no state estimator, its law runs on image features and the IMU:

- ATTITUDE: roll and pitch from the on-board gravity direction ʳy (43), the yaw from the plant
  (NED, the paper's θ3 negated; the image's α holds it only relative to the goal's), the gyro's
  ʳω as body rates (FRD);
- LOCAL_POSITION_NED: the plant's position and velocity in NED about the landmarks' centre
  (simulator truth: nothing on board estimates them);
- SERVO_OUTPUT_RAW: the mixer's δ; HEARTBEAT: MAV_TYPE_QUADROTOR, armed and active while the
  flight lasts, disarmed and `critical` once it has ended (`OzawaVehicle.end_flight`);
- SYS_STATUS: the camera healthy while the landmarks were seen within 0.5 s.

`gain_params`: the spring K (IBVS_K1..3), the damping γ (IBVS_GAMMA) and K_v (IBVS_KV1, 2) of
Table 1/2 as parameters a GCS may read and set; a set replaces the controller's gains.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from firmware_sim.mavlink_params import ParamSpec, ParamTable
from firmware_sim.ozawa import OzawaQuadrotor
from firmware_sim.quadrotor.telemetry import VISION_FRESH_US, QuadrotorTelemetry
from protocol.telemetry_records import Heartbeat

_GAIN_MAX = 1e3


def gain_params(flight: OzawaQuadrotor) -> ParamTable:
    """K, γ and K_v of the law (56) as parameters, at the case's values."""
    ctrl = flight.controller
    g = ctrl.gains
    table = ParamTable()
    where: dict[str, tuple[str, int | None]] = {}  # parameter → (gains field, index)
    for i, k in enumerate(g.K):
        table.add(ParamSpec(f"IBVS_K{i + 1}", 0.0, _GAIN_MAX, units="N·m/rad",
                            description=f"virtual spring K, axis {i + 1} (Table 1)"), k)
        where[f"IBVS_K{i + 1}"] = ("K", i)
    table.add(ParamSpec("IBVS_GAMMA", 0.0, _GAIN_MAX, units="kg·m²/(rad·s)",
                        description="rotational damping γ (Table 2)"), g.gamma)
    where["IBVS_GAMMA"] = ("gamma", None)
    for i, k in enumerate(g.K_v):
        table.add(ParamSpec(f"IBVS_KV{i + 1}", 0.0, _GAIN_MAX,
                            description=f"K_v, row {i + 1} (Table 1)"), k)
        where[f"IBVS_KV{i + 1}"] = ("K_v", i)

    def changed(name: str, value: float) -> None:
        field, i = where[name]
        new: object = float(value)
        if i is not None:
            v = list(getattr(ctrl.gains, field))
            v[i] = float(value)
            new = tuple(v)
        ctrl.gains = dataclasses.replace(ctrl.gains, **{field: new})

    table.subscribe(changed)
    return table


class OzawaTelemetry(QuadrotorTelemetry):
    """The quadrotor's tick on seed 001's vehicle (module docstring)."""

    def __init__(self, radio: object, flight: OzawaQuadrotor, clock: object) -> None:
        super().__init__(radio, flight.computer, clock, flight.plant.plant)  # type: ignore[arg-type]
        self.flight = flight

    def attitude(self) -> tuple[tuple[float, float, float], object] | None:
        sample = self.flight.imu.latest
        if sample is None:
            return None
        # ʳy = (sin θ2, −cos θ2 sin θ1, −cos θ2 cos θ1) in the paper body frame (x fwd, y left,
        # z up); FRD flips y and z: the same roll, the pitch and yaw negated.
        y = sample.y
        roll = math.atan2(-float(y[1]), -float(y[2]))
        pitch = -math.asin(max(-1.0, min(1.0, float(y[0]))))
        yaw = float(self.flight.plant.plant.truth().euler_rad[2])
        w = sample.omega
        return (roll, pitch, yaw), (float(w[0]), -float(w[1]), -float(w[2]))

    def local_position(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        tr = self.flight.plant.plant.truth()
        return tuple(map(float, tr.position_ned_m)), tuple(map(float, tr.velocity_ned_m_s))  # type: ignore[return-value]

    def heartbeat(self) -> Heartbeat:
        if self.flight.ended:
            return Heartbeat("quadrotor", armed=False, state="critical", flight_mode="guided")
        return Heartbeat("quadrotor", armed=True, state="active", flight_mode="guided")

    def vision_fresh(self, t_us: int) -> bool:
        c = self.flight.computer
        return c.frames_used > 0 and c.lost_us < VISION_FRESH_US and not self.flight.ended

    def height_m(self) -> float | None:
        return float(np.asarray(self.flight.plant.p_WB())[2])

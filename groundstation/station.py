"""The ground PC of seed 000 as a MAVLink node: stereo frames in, the target's position up.

It turns each stereo pair into a measurement (`VisionProcessor`) and sends it with the frame's
exposure time: by default the target's gravity centre relative to the aircraft as
LANDING_TARGET (body frame; MCU2 applies the attitude), or with `vision.pose = "6dof"` /
`"attitude_prior"` the fitted position as VISION_POSITION_ESTIMATE; and, every 18th frame
(~1 Hz), its own HEARTBEAT as a GCS.
Its uplink is driven by frames only, so in lockstep sessions what it sends depends on nothing
but the frames — the flight cannot depend on how fast the host runs. Telemetry coming down
(ATTITUDE, LOCAL_POSITION_NED, SERVO_OUTPUT_RAW, HEARTBEAT) feeds its status (for the live
view) and, with `vision.pose = "attitude_prior"`, the pose fit. It knows the aircraft only through
frames and MAVLink: it never reads the simulator's truth.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from groundstation.config import VisionParams
from groundstation.frame_record import FrameRecorder
from groundstation.ingress import StationIngress
from groundstation.vision_processor import VisionProcessor, VisionResult
from protocol import mavlink_mapping as mm
from protocol import signing as mavsign
from protocol.frames import euler_zyx_to_R
from protocol.mavlink_endpoint import MavlinkEndpoint
from protocol.plausibility import PlausibilityLimits
from protocol.records import TargetSighting
from protocol.stats import FoldingFloats
from protocol.stereo_calibration import StereoCalibration
from protocol.target import TargetGeometry
from protocol.telemetry_records import Heartbeat
from protocol.transports import InMemoryPair

GCS_SYSID = 255
GCS_COMPID = 190  # MAV_COMP_ID_MISSIONPLANNER
HEARTBEAT_EVERY_FRAMES = 18
RESULTS_KEPT = 1000  # recent VisionResults a station keeps (status, debugging)


@dataclass
class StationStatus:
    """What the ground station knows of the vehicle, from telemetry (for the status view)."""

    attitude: tuple[float, float, float] | None = None  # (ψ, θ, φ)
    position: tuple[float, float, float] | None = None  # the vehicle's own estimate
    servo_pwm: tuple[int, ...] = ()
    armed: bool = False
    vehicle_heartbeats: int = 0
    downlink_messages: dict[str, int] = field(default_factory=dict)
    last_fix: tuple[float, float, float] | None = None


class GroundStation:
    """Vision + MAVLink on the ground side of the modem."""

    def __init__(self, calib: StereoCalibration, target: TargetGeometry,
                 params: VisionParams, clock_us: Callable[[], int] | None = None,
                 limits: PlausibilityLimits | None = None,
                 signing_key: bytes | None = None) -> None:
        """`clock_us` (realtime only): the ground PC's own clock; with it the station
        measures its offset to the vehicle by TIMESYNC (a request with every HEARTBEAT).
        Lockstep and in-process stations have no clock of their own: everything they send
        depends on frames only. `limits`: what telemetry it believes
        (`protocol.plausibility`); `signing_key` (32 bytes): sign every uplink frame and
        verify the GCS's (`groundstation.ingress`)."""
        self.params = params
        self.target = target
        self.vision = VisionProcessor(calib, target, params.inlier_threshold(),
                                      attitude_prior_std_rad=math.radians(
                                          params.attitude_prior_std_deg),
                                      pose=params.pose)
        self.mav = mavlink2.MAVLink(None, GCS_SYSID, GCS_COMPID)
        # Signing timestamps: fixed start without a clock (bit-identical lockstep logs),
        # the wall clock in realtime (frames of an earlier session are then stale).
        sign_ts = mavsign.LOCKSTEP_TIMESTAMP if clock_us is None else \
            mavsign.wallclock_timestamp()
        if signing_key is not None:
            mavsign.enable(self.mav, signing_key, timestamp=sign_ts)
        self.ingress = StationIngress(GCS_SYSID, GCS_COMPID, limits, signing_key, sign_ts)
        rx, _ = InMemoryPair("gs-downlink")
        self.downlink = MavlinkEndpoint(rx, GCS_SYSID, GCS_COMPID)
        self.status = StationStatus()
        self.frames = 0
        # Bounded memory in long sessions: the last RESULTS_KEPT results, and every frame's
        # host processing time (folded into 0.1 % bins beyond 2 × 4 096 frames).
        self.results: deque[VisionResult] = deque(maxlen=RESULTS_KEPT)
        self.cpu_ms = FoldingFloats()
        self.clock_us = clock_us
        self.timesync: list[tuple[int, int]] = []  # (offset µs vehicle − ground, rtt µs)
        # `sitl run --record-frames`: every pair received, with its fix (frame_record.py).
        self.recorder: FrameRecorder | None = None

    def on_frame(self, exposure_us: int, left: np.ndarray, right: np.ndarray) -> list[bytes]:
        """Process one stereo pair; return the uplink datagrams it causes (in send order)."""
        self.frames += 1
        prior = None
        if self.params.pose == "attitude_prior" and self.status.attitude is not None:
            prior = euler_zyx_to_R(*self.status.attitude)
        res = self.vision.process(exposure_us, left, right, prior)
        self.results.append(res)
        self.cpu_ms.append(res.cpu_ms)
        if self.recorder is not None:
            # What a replay needs to measure and weigh as the station did.
            self.recorder.meta["attitude_prior_std_deg"] = self.params.attitude_prior_std_deg
            self.recorder.meta["pose"] = self.params.pose
            if self.params.pose == "centroid":
                sg = res.sighting
                vec, yaw = (sg.position_body_m if sg else None), None
            else:
                m = res.measurement
                vec, yaw = (m.position_m if m else None), (m.yaw_rad if m else None)
            self.recorder.record(exposure_us, left, right, vec, yaw, res.reason,
                                 self.status.attitude if prior is not None else None)
        out: list[bytes] = []
        if self.params.pose == "centroid":
            if res.sighting is not None:
                self.status.last_fix = self._display_position(res.sighting)
                out.append(bytes(mm.target_sighting_to_msg(res.sighting).pack(self.mav)))
        elif res.measurement is not None:
            self.status.last_fix = res.measurement.position_m
            out.append(bytes(mm.vision_position_to_msg(res.measurement).pack(self.mav)))
        if self.frames % HEARTBEAT_EVERY_FRAMES == 1:
            out.append(bytes(mm.heartbeat_to_msg(Heartbeat("gcs", state="active"))
                             .pack(self.mav)))
            if self.clock_us is not None:
                req = mm.timesync_request(self.clock_us())
                out.append(bytes(mm.timesync_to_msg(req).pack(self.mav)))
        return out

    def _display_position(self, s: TargetSighting) -> tuple[float, float, float] | None:
        """For the status view only: the sighting as a position with the last ATTITUDE
        telemetry (the vehicle flies on its own, exposure-time attitude)."""
        if self.status.attitude is None:
            return None
        R = euler_zyx_to_R(*self.status.attitude)
        p = np.asarray(self.target.centre_m) - R @ np.asarray(s.position_body_m)
        return (float(p[0]), float(p[1]), float(p[2]))

    def on_downlink(self, frame: bytes) -> None:
        """Telemetry datagram from the vehicle."""
        st = self.status
        for msg in self.ingress.downlink_messages(self.downlink, frame):
            kind = msg.get_type()
            st.downlink_messages[kind] = st.downlink_messages.get(kind, 0) + 1
            if kind == "ATTITUDE":
                st.attitude = mm.msg_to_attitude(msg).euler_rad
            elif kind == "LOCAL_POSITION_NED":
                st.position = mm.msg_to_local_position(msg).position_m
            elif kind == "SERVO_OUTPUT_RAW":
                st.servo_pwm = mm.msg_to_motor_outputs(msg).pwm_us
            elif kind == "TIMESYNC" and self.clock_us is not None:
                rec = mm.msg_to_timesync(msg)
                if rec.tc1_us != 0:
                    self.timesync.append(mm.timesync_offset(rec, self.clock_us()))
            elif kind == "HEARTBEAT" and msg.get_srcComponent() == 1:
                hb = mm.msg_to_heartbeat(msg)
                st.armed = hb.armed
                st.vehicle_heartbeats += 1

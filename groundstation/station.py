"""The ground PC of seed 000 as a MAVLink node: stereo frames in, VISION_POSITION_ESTIMATE up.

It turns each stereo pair into a fix (`VisionProcessor`), sends it as VISION_POSITION_ESTIMATE
(usec = the frame's exposure time) and, every 18th frame (~1 Hz), its own HEARTBEAT as a GCS.
Everything it sends up — its own frames and what it admits from the GCS port — goes through
its modem sender (`uplink`, `groundstation.uplink_scheduler`), which decides when each frame
starts on the wire. Its uplink is driven by frames (and, in lockstep, by the vehicle's TICKs
at the sender's release times) only, so in lockstep sessions what it sends depends on nothing
but simulated time — the flight cannot depend on how fast the host runs. Telemetry coming down
(ATTITUDE, LOCAL_POSITION_NED, SERVO_OUTPUT_RAW, HEARTBEAT) feeds its status (for the live
view) and, with `vision.use_attitude_prior`, the pose fit. It knows the aircraft only through
frames and MAVLink: it never reads the simulator's truth.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from groundstation.config import UplinkParams, VisionParams
from groundstation.frame_record import FrameRecorder
from groundstation.ingress import StationIngress
from groundstation.uplink_scheduler import UplinkScheduler
from groundstation.vision_processor import VisionProcessor, VisionResult
from protocol import mavlink_mapping as mm
from protocol import signing as mavsign
from protocol.frames import euler_zyx_to_R
from protocol.link import LinkConfig, default_modem
from protocol.mavlink_endpoint import MavlinkEndpoint
from protocol.plausibility import PlausibilityLimits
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
                 signing_key: bytes | None = None, modem: LinkConfig | None = None,
                 uplink: UplinkParams | None = None) -> None:
        """`clock_us` (realtime only): the ground PC's own clock; with it the station
        measures its offset to the vehicle by TIMESYNC (a request with every HEARTBEAT).
        Lockstep and in-process stations have no clock of their own: everything they send
        depends on frames only. `limits`: what telemetry it believes
        (`protocol.plausibility`); `signing_key` (32 bytes): sign every uplink frame and
        verify the GCS's (`groundstation.ingress`). `modem`: the modem's wire (`[modem]`;
        None: the default modem), `uplink`: the sender's classes' limits (`[uplink]`)."""
        self.params = params
        self.vision = VisionProcessor(calib, target, params.inlier_threshold(),
                                      attitude_prior_std_rad=math.radians(
                                          params.attitude_prior_std_deg))
        self.mav = mavlink2.MAVLink(None, GCS_SYSID, GCS_COMPID)
        # Signing timestamps: fixed start without a clock (bit-identical lockstep logs),
        # the wall clock in realtime (frames of an earlier session are then stale).
        sign_ts = mavsign.LOCKSTEP_TIMESTAMP if clock_us is None else \
            mavsign.wallclock_timestamp()
        if signing_key is not None:
            mavsign.enable(self.mav, signing_key, timestamp=sign_ts)
        self.ingress = StationIngress(GCS_SYSID, GCS_COMPID, limits, signing_key, sign_ts)
        self.modem = modem or default_modem()
        self.uplink = UplinkScheduler(self.modem, uplink)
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

    def on_frame(self, exposure_us: int, left: np.ndarray, right: np.ndarray
                 ) -> list[tuple[bytes, str]]:
        """Process one stereo pair; return the uplink frames it causes (in send order), each
        with its message name — for `queue_own`."""
        self.frames += 1
        prior = None
        if self.params.use_attitude_prior and self.status.attitude is not None:
            prior = euler_zyx_to_R(*self.status.attitude)
        res = self.vision.process(exposure_us, left, right, prior)
        self.results.append(res)
        self.cpu_ms.append(res.cpu_ms)
        if self.recorder is not None:
            m = res.measurement
            # What a replay needs to weigh the recorded priors as the station did.
            self.recorder.meta["attitude_prior_std_deg"] = self.params.attitude_prior_std_deg
            self.recorder.record(exposure_us, left, right, m.position_m if m else None,
                                 m.yaw_rad if m else None, res.reason,
                                 self.status.attitude if prior is not None else None)
        msgs = []
        if res.measurement is not None:
            self.status.last_fix = res.measurement.position_m
            msgs.append(mm.vision_position_to_msg(res.measurement))
        if self.frames % HEARTBEAT_EVERY_FRAMES == 1:
            msgs.append(mm.heartbeat_to_msg(Heartbeat("gcs", state="active")))
            if self.clock_us is not None:
                msgs.append(mm.timesync_to_msg(mm.timesync_request(self.clock_us())))
        return [(bytes(m.pack(self.mav)), m.get_type()) for m in msgs]

    def queue_own(self, t_us: int, frames: list[tuple[bytes, str]]) -> None:
        """Hand the station's own frames (from `on_frame`) to its modem sender at `t_us`."""
        for frame, kind in frames:
            self.uplink.offer_own(t_us, frame, kind)

    def gcs_input(self, t_us: int, datagram: bytes, session_us: int | None) -> int:
        """One datagram from the GCS port at `t_us` (the sender's clock): admitted frames go
        to the modem sender, the rest is counted at the ``gcs`` ingress. `session_us` is
        the session time now (None: not known yet), for the checks of time stamps. Returns
        the number of frames admitted."""
        prop = self.modem.propagation_us
        admitted = self.ingress.gcs_frames(datagram, session_us,
                                           lambda f: self.uplink.airtime_us(f) + prop)
        for frame, latest_start, key in admitted:
            expires = None
            if latest_start is not None and session_us is not None:
                expires = t_us + (latest_start - session_us)
            self.uplink.offer_gcs(t_us, frame, key, expires)
        return len(admitted)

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

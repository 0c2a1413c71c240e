"""The ground PC of seed 000 as a MAVLink node: camera frames in, the target's position up.

It turns each stereo pair into a measurement (`VisionProcessor`) and sends it with the frame's
exposure time: by default the target's gravity centre relative to the aircraft as
LANDING_TARGET (body frame; MCU2 applies the attitude), or with `vision.pose = "6dof"` /
`"attitude_prior"` the fitted position as VISION_POSITION_ESTIMATE; and, every 18th frame
(~1 Hz), its own HEARTBEAT as a GCS.
Everything it sends up — its own frames and what it admits from the GCS port — goes through
its modem sender (`uplink`, `groundstation.uplink_scheduler`), which decides when each frame
starts on the wire. Its uplink is driven by frames (and, in lockstep, by the vehicle's TICKs
at the sender's release times) only, so in lockstep sessions what it sends depends on nothing
but simulated time — the flight cannot depend on how fast the host runs. Telemetry coming down
(ATTITUDE, LOCAL_POSITION_NED, SERVO_OUTPUT_RAW, HEARTBEAT) feeds its status (for the live
view) and, with `vision.pose = "attitude_prior"`, the pose fit. It knows the aircraft only through
frames and MAVLink: it never reads the simulator's truth. Without a stereo calibration (a
rig of one camera looking down, say) it still receives, counts and records every frame —
its fixes then come from elsewhere (the ideal sensor).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field, replace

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
from protocol.records import PositionMeasurement, TargetSighting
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
    # The vehicle's session time (µs) as last seen: its telemetry stamps, a simulator frame's
    # exposure. The live view's clock — not the station's uptime, which counts start-up.
    session_us: int | None = None
    flight_mode: str = ""
    state: str = ""
    landed_state: str = ""
    sensors_unhealthy: tuple[str, ...] = ()  # SYS_STATUS: present and enabled, not healthy
    # Exposure stamps of the latest pairs (the view's FPS: the camera's rate, not start-up's).
    recent_exposures_us: deque = field(default_factory=lambda: deque(maxlen=19))

    def fps(self) -> float | None:
        """Frames per second over the latest pairs' exposure stamps."""
        e = self.recent_exposures_us
        if len(e) < 2 or e[-1] <= e[0]:
            return None
        return (len(e) - 1) * 1e6 / (e[-1] - e[0])


class GroundStation:
    """Vision + MAVLink on the ground side of the modem."""

    def __init__(self, calib: StereoCalibration | None, target: TargetGeometry,
                 params: VisionParams, clock_us: Callable[[], int] | None = None,
                 limits: PlausibilityLimits | None = None,
                 signing_key: bytes | None = None, ground_clock_frames: bool = False,
                 modem: LinkConfig | None = None, uplink: UplinkParams | None = None) -> None:
        """`clock_us` (realtime only): the ground PC's own clock; with it the station
        measures its offset to the vehicle by TIMESYNC (a request with every HEARTBEAT).
        Lockstep and in-process stations have no clock of their own: everything they send
        depends on frames only. `limits`: what telemetry it believes
        (`protocol.plausibility`); `signing_key` (32 bytes): sign every uplink frame and
        verify the GCS's (`groundstation.ingress`). `ground_clock_frames` (cameras or files
        on this PC, stamped on `clock_us`): each fix is re-stamped on the vehicle's clock with
        the offset TIMESYNC measured — until the first answer no fix goes up
        (`fixes_unsynced`) and a TIMESYNC request rides on every third pair. `modem`: the
        modem's wire (`[modem]`; None: the default modem), `uplink`: the sender's classes'
        limits (`[uplink]`)."""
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
        if ground_clock_frames and clock_us is None:
            raise ValueError("frames on the ground PC's clock need the station's clock_us")
        self.ground_clock_frames = ground_clock_frames
        self.fixes_unsynced = 0

    def vehicle_time_us(self, ground_us: int) -> int | None:
        """A ground-clock instant on the vehicle's (MCU2's) clock: the TIMESYNC offset of the
        exchange with the shortest round trip among the latest 8 (None before any)."""
        if not self.timesync:
            return None
        offset, _ = min(self.timesync[-8:], key=lambda s: s[1])
        return int(ground_us + offset)

    def on_frame(self, exposure_us: int, images: tuple[np.ndarray, ...],
                 camera_ids: tuple[int, ...] | None = None) -> list[tuple[bytes, str]]:
        """Process one frame of the rig (every camera's image, their ids: 0..n−1 by
        default); return the uplink frames it causes (in send order), each with its message
        name — for `queue_own`."""
        self.frames += 1
        ids = tuple(range(len(images))) if camera_ids is None else tuple(camera_ids)
        prior = None
        if self.params.pose == "attitude_prior" and self.status.attitude is not None:
            prior = euler_zyx_to_R(*self.status.attitude)
        res = self.vision.process_frame(exposure_us, tuple(images), prior)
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
            self.recorder.record(exposure_us, tuple(images), ids, vec, yaw, res.reason,
                                 self.status.attitude if prior is not None else None)
        msgs = []
        st = self.status
        vehicle_us = exposure_us
        if self.ground_clock_frames:
            vehicle_us = self.vehicle_time_us(exposure_us)
        if vehicle_us is not None:
            st.session_us = max(st.session_us or 0, vehicle_us)
        st.recent_exposures_us.append(exposure_us)
        # What goes up: the target centre (the default) or the 6-DoF fit's position.
        rec: TargetSighting | PositionMeasurement | None
        if self.params.pose == "centroid":
            rec = res.sighting
            if rec is not None:
                st.last_fix = self._display_position(rec)
        else:
            rec = res.measurement
            if rec is not None:
                st.last_fix = rec.position_m
        if rec is not None:
            if vehicle_us is None:
                self.fixes_unsynced += 1  # no clock offset yet: the stamp would be wrong
            else:
                if vehicle_us != exposure_us:
                    rec = replace(rec, exposure_us=vehicle_us)
                msgs.append(mm.record_to_msg(rec))
        if self.frames % HEARTBEAT_EVERY_FRAMES == 1:
            msgs.append(mm.heartbeat_to_msg(Heartbeat("gcs", state="active")))
        if self.clock_us is not None and (
                self.frames % HEARTBEAT_EVERY_FRAMES == 1
                or (self.ground_clock_frames and not self.timesync and self.frames % 3 == 1)):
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
                att = mm.msg_to_attitude(msg)
                st.attitude = att.euler_rad
                st.session_us = max(st.session_us or 0, att.t_us)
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
                st.flight_mode = hb.flight_mode or f"custom {hb.custom_mode}"
                st.state = hb.state
                st.vehicle_heartbeats += 1
            elif kind == "SYS_STATUS":
                ss = mm.msg_to_system_status(msg)
                bad = ss.sensors_present & ss.sensors_enabled & ~ss.sensors_health
                st.sensors_unhealthy = mm.sensor_names(bad)
            elif kind == "EXTENDED_SYS_STATE":
                st.landed_state = mm.msg_to_extended_sys_state(msg).landed_state

"""Who is who on the modem, and which traffic class each message belongs to — in one place.

Both ends of the modem queue their frames by class (`protocol.modem_sender`): the ground
station's uplink (`groundstation.uplink_scheduler`) and the vehicle radio's downlink
(`firmware_sim.downlink_scheduler`). What makes a message a *position fix* is said here only:
`POSITION_FIX_TYPES`. A new fix message (e.g. LANDING_TARGET for a target seen in the camera
frame) is added to this set and to `protocol.plausibility.UPLINK_TYPES`, nothing else.
"""

from __future__ import annotations

from typing import Any

# The vehicle's MAVLink addresses: system 1; MCU1 (attitude/altitude, the autopilot) is
# component 1, MCU2 (lateral loop, owner of the radio) component 2.
VEHICLE_SYSID = 1
MCU1_COMPID = 1
MCU2_COMPID = 2
VEHICLE_COMPIDS = (MCU1_COMPID, MCU2_COMPID)

# -- uplink (ground → MCU2) ------------------------------------------------------------------
#: The messages that carry the ground station's position fix to MCU2.
POSITION_FIX_TYPES = frozenset({"VISION_POSITION_ESTIMATE", "LANDING_TARGET"})

#: Uplink classes, highest priority first (`groundstation.uplink_scheduler`):
#: the station's own fixes (newest wins), its own other traffic (HEARTBEAT, TIMESYNC), and
#: everything forwarded from the GCS port (one FIFO within the GCS's share of the modem,
#: where a frame that only repeats or replaces a queued one supersedes it: `gcs_key`).
UPLINK_CLASSES = ("position_fix", "station", "gcs")


def uplink_class(msg_type: str, from_gcs: bool) -> str:
    """The uplink class of one frame: by its origin first (a GCS's VISION_POSITION_ESTIMATE
    is GCS traffic, never the station's fix), then by its message."""
    if from_gcs:
        return "gcs"
    return "position_fix" if msg_type in POSITION_FIX_TYPES else "station"


def gcs_key(msg: Any) -> tuple | None:
    """What a GCS frame *means*, for newest-wins in the GCS queue: a newer frame with the same
    key makes a queued older one pointless, so the older one is dropped (``superseded``)
    rather than sent late. None: the frame stands for itself (it is never superseded).

    HEARTBEAT: one per sender. PARAM_SET: the newest value of one parameter (the vehicle ends
    with the same value). PARAM_REQUEST_LIST / _READ: a repeated request. COMMAND_LONG: an
    exact retry (same command, target and parameters; only `confirmation` differs).
    SET_POSITION_TARGET_LOCAL_NED and a GCS's own position fix: the latest of a stream.
    """
    kind = msg.get_type()
    src = (msg.get_srcSystem(), msg.get_srcComponent())
    if kind == "HEARTBEAT":
        return (kind, src)
    if kind == "PARAM_SET":
        return (kind, msg.target_system, msg.target_component, str(msg.param_id))
    if kind == "PARAM_REQUEST_LIST":
        return (kind, src, msg.target_system, msg.target_component)
    if kind == "PARAM_REQUEST_READ":
        return (kind, src, msg.target_system, msg.target_component, str(msg.param_id),
                msg.param_index)
    if kind == "COMMAND_LONG":
        params = tuple(float(getattr(msg, f"param{i}")) for i in range(1, 8))
        return (kind, src, msg.target_system, msg.target_component, msg.command,
                tuple("nan" if p != p else p for p in params))  # NaN == NaN here
    if kind == "SET_POSITION_TARGET_LOCAL_NED":
        return (kind, src, msg.target_system, msg.target_component)
    if kind in POSITION_FIX_TYPES:
        return (kind, src)
    return None


# -- downlink (MCU1/MCU2 → ground) ------------------------------------------------------------
#: Link upkeep and events: small, rare, time-critical (TIMESYNC measures the round trip).
DOWNLINK_LINK_TYPES = frozenset({"HEARTBEAT", "TIMESYNC", "STATUSTEXT"})
#: Periodic telemetry streams (newest wins per message and component).
DOWNLINK_TELEMETRY_TYPES = frozenset({"ATTITUDE", "LOCAL_POSITION_NED", "SERVO_OUTPUT_RAW",
                                      "SYS_STATUS", "HIGHRES_IMU"})
#: Downlink classes, highest priority first (`firmware_sim.downlink_scheduler`); "replies"
#: are answers to the GCS (COMMAND_ACK, PARAM_VALUE, …).
DOWNLINK_CLASSES = ("link", "telemetry", "replies")


def downlink_class(msg_type: str) -> str:
    """The downlink class of one message."""
    if msg_type in DOWNLINK_LINK_TYPES:
        return "link"
    if msg_type in DOWNLINK_TELEMETRY_TYPES:
        return "telemetry"
    return "replies"

"""Who is who on the modem, and which traffic class each message belongs to — in one place.

Both ends of the modem queue their frames by class (`protocol.modem_sender`): the ground
station's uplink (`groundstation.uplink_scheduler`) and the vehicle radio's downlink
(`firmware_sim.downlink_scheduler`). What makes a message a *position fix* is said here only:
`POSITION_FIX_TYPES`. A new fix message (e.g. LANDING_TARGET for a target seen in the camera
frame) is added to this set and to `protocol.plausibility.UPLINK_TYPES`, nothing else.
"""

from __future__ import annotations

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
#: everything forwarded from the GCS port (one FIFO within the GCS's share of the modem).
UPLINK_CLASSES = ("position_fix", "station", "gcs")


def uplink_class(msg_type: str, from_gcs: bool) -> str:
    """The uplink class of one frame: by its origin first (a GCS's VISION_POSITION_ESTIMATE
    is GCS traffic, never the station's fix), then by its message."""
    if from_gcs:
        return "gcs"
    return "position_fix" if msg_type in POSITION_FIX_TYPES else "station"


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

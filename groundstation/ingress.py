"""The ground station's three ingresses: modem downlink, GCS port, video link.

* ``modem_down`` — telemetry from the vehicle: frames that do not decode are counted by the
  datagram's first failure; decoded messages pass `protocol.plausibility.check_downlink`
  before they reach the status view or the pose fit's attitude prior.
* ``gcs`` — what a GCS (QGroundControl, MAVProxy) sends on the router port: **admission
  before the modem**. Each datagram is framed and CRC-checked here, and every decoded message
  goes through the very checks the vehicle's radio will run (`protocol.plausibility
  .check_uplink`: supported type, source, target, finiteness, the `[plausibility]` limits, the
  fix timestamp window judged at the earliest arrival the modem allows). What the vehicle
  would refuse is refused and counted here and never costs airtime; the rest is forwarded
  **unchanged**, one datagram per frame, through the station's modem sender
  (`groundstation.uplink_scheduler`). With signing on, the GCS must sign its frames with the
  same key (MAVProxy: `signing key PASSPHRASE`): the station verifies them and drops unsigned
  or badly signed ones, and the vehicle checks them again — the station never re-signs a
  GCS's traffic, so it cannot be used as a relay that launders unauthenticated commands.
* ``video`` — the stereo frames (`protocol.video_link.VideoStreamDecoder`).
"""

from __future__ import annotations

from collections.abc import Callable

from pymavlink.dialects.v20 import common as mavlink2

from protocol import signing as mavsign
from protocol.mavlink_endpoint import MavlinkEndpoint
from protocol.modem_traffic import VEHICLE_COMPIDS, VEHICLE_SYSID, gcs_key
from protocol.plausibility import (
    PlausibilityLimits,
    check_downlink,
    check_uplink,
    fresh_until_us,
)
from protocol.rejections import IngressLedger, Rejected, accepted_by_ingress, merged
from protocol.transports import InMemoryPair


class StationIngress:
    """Ledgers and checks of the ground station's ingresses (see the module docstring)."""

    def __init__(self, sysid: int, compid: int, limits: PlausibilityLimits | None = None,
                 signing_key: bytes | None = None, signing_timestamp: int = 0) -> None:
        self.limits = limits or PlausibilityLimits()
        self.modem_down = IngressLedger("modem_down")
        self.gcs = IngressLedger("gcs")
        self.video = IngressLedger("video")
        rx, _ = InMemoryPair("gs-gcs")
        self.gcs_endpoint = MavlinkEndpoint(rx, sysid, compid)
        self.signing = signing_key is not None
        if signing_key is not None:
            mavsign.enable(self.gcs_endpoint.mav, signing_key, timestamp=signing_timestamp,
                           sign_outgoing=False)

    def downlink_messages(self, endpoint: MavlinkEndpoint,
                          datagram: bytes) -> list[mavlink2.MAVLink_message]:
        """The plausible telemetry messages of one downlink datagram (the rest counted)."""
        msgs = endpoint.feed(datagram, end_of_datagram=True)
        if not msgs:
            self.modem_down.reject(endpoint.last_datagram_cause or "junk")
            return []
        good = []
        for m in msgs:
            try:
                check_downlink(m, self.limits)
            except Rejected as rej:
                self.modem_down.reject(rej.cause)
                continue
            self.modem_down.accept()
            good.append(m)
        return good

    def gcs_frames(self, datagram: bytes, session_us: int | None,
                   delay_us: Callable[[bytes], int]
                   ) -> list[tuple[bytes, int | None, tuple | None]]:
        """The frames of one GCS datagram the vehicle would take, each as received, with the
        latest session time it may *start* on the modem (None: any time) and its
        newest-wins key in the modem sender (`protocol.modem_traffic.gcs_key`).

        `session_us`: the session time now (None: not known yet); `delay_us(frame)`: the
        modem's fastest send → arrival for that frame (serialisation + propagation) — the
        vehicle judges time stamps on arrival, so they are judged here at the earliest one.
        """
        msgs = self.gcs_endpoint.feed(datagram, end_of_datagram=True)
        if not msgs:
            self.gcs.reject(self.gcs_endpoint.last_datagram_cause or "junk")
            return []
        out = []
        for m in msgs:
            frame = bytes(m.get_msgbuf())
            delay = delay_us(frame)
            arrival = None if session_us is None else session_us + delay
            try:
                check_uplink(m, arrival, self.limits, VEHICLE_SYSID, VEHICLE_COMPIDS)
            except Rejected as rej:
                self.gcs.reject(rej.cause)
                continue
            self.gcs.accept()
            fresh = fresh_until_us(m, self.limits)
            out.append((frame, None if fresh is None else fresh - delay, gcs_key(m)))
        return out

    def report(self) -> dict:
        """``rejected`` and ``ingress`` blocks for groundstation.json / summary.json."""
        ledgers = [self.modem_down, self.gcs, self.video]
        acc = accepted_by_ingress(ledgers)
        return {"rejected": merged(ledgers),
                "ingress": {lg.ingress: {"inputs": lg.inputs, "accepted": acc[lg.ingress],
                                         "rejected": lg.rejected_total} for lg in ledgers},
                "signing": self.signing}

"""The ground station's three ingresses: modem downlink, GCS port, video link.

* ``modem_down`` — telemetry from the vehicle: frames that do not decode are counted by the
  datagram's first failure; decoded messages pass `protocol.plausibility.check_downlink`
  before they reach the status view or the pose fit's attitude prior.
* ``gcs`` — what a GCS (QGroundControl, MAVProxy) sends on the router port. Each datagram
  is framed and CRC-checked here; only whole, valid MAVLink frames are forwarded up the modem,
  **unchanged**, one datagram per frame (garbage never costs modem bandwidth). With signing
  on, the GCS must sign its frames with the same key (MAVProxy: `signing key PASSPHRASE`):
  the station verifies them and drops unsigned or badly signed ones, and the vehicle checks
  them again — the station never re-signs a GCS's traffic, so it cannot be used as a relay
  that launders unauthenticated commands. Plausibility of what a GCS sends is the
  vehicle's to judge (one place).
* ``video`` — the stereo frames (`protocol.video_link.VideoStreamDecoder`).
"""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink2

from protocol import signing as mavsign
from protocol.mavlink_endpoint import MavlinkEndpoint
from protocol.plausibility import PlausibilityLimits, check_downlink, check_source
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

    def gcs_frames(self, datagram: bytes) -> list[bytes]:
        """The frames of one GCS datagram to forward up the modem (each as received)."""
        msgs = self.gcs_endpoint.feed(datagram, end_of_datagram=True)
        if not msgs:
            self.gcs.reject(self.gcs_endpoint.last_datagram_cause or "junk")
            return []
        out = []
        for m in msgs:
            try:
                check_source(m, self.limits)
            except Rejected as rej:
                self.gcs.reject(rej.cause)
                continue
            self.gcs.accept()
            out.append(bytes(m.get_msgbuf()))
        return out

    def report(self) -> dict:
        """``rejected`` and ``ingress`` blocks for groundstation.json / summary.json."""
        ledgers = [self.modem_down, self.gcs, self.video]
        acc = accepted_by_ingress(ledgers)
        return {"rejected": merged(ledgers),
                "ingress": {lg.ingress: {"inputs": lg.inputs, "accepted": acc[lg.ingress],
                                         "rejected": lg.rejected_total} for lg in ledgers},
                "signing": self.signing}

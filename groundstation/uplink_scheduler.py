"""The ground station's modem sender: what goes up the narrow radio link next.

The modem (57 600 baud by default: 5 760 bytes/s) is the scarce resource between the ground
PC and MCU2. This sender is the ground radio's transmit queue (`protocol.modem_sender`) with
three classes (`protocol.modem_traffic.UPLINK_CLASSES`), served in this order:

1. ``position_fix`` — the station's own fixes (`POSITION_FIX_TYPES`). Newest wins: a fix that
   a newer one supersedes before it reaches the wire is dropped and counted, never sent late.
   While a lower class waits, the fixes yield: they may use at most 1 − `gcs_share` of the
   modem's bytes/s then. At 57 600 baud that never binds (18.2 fixes a second of 72 bytes are
   23 % of the wire); at 9 600 the fixes alone would take 136 % of it, and without the yield
   nothing else — not the station's HEARTBEAT, not the GCS's parameter requests — would ever
   start.
2. ``station`` — the station's own HEARTBEAT and TIMESYNC (about 1 % of the link).
3. ``gcs`` — every frame forwarded from the GCS port, in the order the GCS sent it (a signed
   stream must stay in order: the vehicle refuses an older signature as a replay), through a
   token bucket of `[uplink] gcs_share` of the modem's bytes/s, in a bounded queue
   (`gcs_queue_frames`; a frame that waited `gcs_max_wait_ms` is dropped). A frame that only
   repeats or replaces a queued one (`protocol.modem_traffic.gcs_key`: a command's retry, a
   parameter's newer value, a sender's newer HEARTBEAT) supersedes it, so a GCS that
   repeats itself cannot fill the queue with copies.

A frame on the wire is never preempted, so a fix waits at most one frame's serialisation
behind lower-class traffic: a COMMAND_LONG (45 bytes) is 7.8 ms at 57 600 baud and 47 ms at
9 600; the largest frame a GCS gets admitted, a signed VISION_POSITION_ESTIMATE with its full
covariance (142 bytes), 24.7 ms and 148 ms (docs/modem.md). The sender
knows the wire's baud and releases each frame when the wire would be free, so the vehicle's
modem model (`protocol.link.Link`, same serialisation formula) finds it idle: the queueing
happens here, where the classes are known, and nowhere else.

Hosts: `tools/session.py` (in-process) and `groundstation/run_loop.py` (lockstep: the
vehicle, owner of simulated time, asks at each `next_release_us()` with a TICK record;
realtime: the station's own clock). Times are whatever clock the host gives, in µs.
"""

from __future__ import annotations

from typing import Any

from groundstation.config import UplinkParams
from protocol.link import LinkConfig
from protocol.modem_sender import ModemSender, TrafficClass
from protocol.modem_traffic import uplink_class
from protocol.token_bucket import TokenBucket

FIX_YIELD_BURST_BYTES = 256  # two fixes' worth: a short backlog of fixes passes at once


def gcs_rate_Bps(modem: LinkConfig, params: UplinkParams) -> int | None:
    """The GCS's share of the modem in whole bytes/s (None: the wire's speed is not
    modelled, so nothing is metered)."""
    if modem.baud <= 0:
        return None
    return max(1, int(params.gcs_share * modem.baud / modem.bits_per_byte))


class UplinkScheduler:
    """The station's modem sender (see the module docstring)."""

    def __init__(self, modem: LinkConfig, params: UplinkParams | None = None) -> None:
        self.modem = modem
        self.params = p = params or UplinkParams()
        rate = gcs_rate_Bps(modem, p)
        buckets = {"gcs": TokenBucket(rate, p.gcs_burst_bytes)} if rate is not None else {}
        if rate is not None:  # the fixes' share of a wire others wait for
            fix_rate = max(1, int(modem.baud / modem.bits_per_byte) - rate)
            buckets["fix_yield"] = TokenBucket(fix_rate, FIX_YIELD_BURST_BYTES)
        self.sender = ModemSender(modem, (
            TrafficClass("position_fix", 1, newest_wins=True,
                         yield_bucket="fix_yield" if buckets else None),
            TrafficClass("station", p.station_queue_frames),
            TrafficClass("gcs", p.gcs_queue_frames, newest_wins=True,
                         bucket="gcs" if buckets else None),
        ), buckets)

    def offer_own(self, t_us: int, frame: bytes, msg_type: str) -> None:
        """One of the station's own frames (a fix, its HEARTBEAT, a TIMESYNC request)."""
        self.sender.offer(t_us, frame, uplink_class(msg_type, from_gcs=False), key=msg_type)

    def offer_gcs(self, t_us: int, frame: bytes, key: Any = None,
                  expires_us: int | None = None) -> None:
        """A frame admitted from the GCS port; `key`: `protocol.modem_traffic.gcs_key` (None:
        never superseded); `expires_us`: the latest start at which the vehicle would still
        take it (a time-stamped message) — at most `gcs_max_wait_ms` from now."""
        latest = t_us + int(round(self.params.gcs_max_wait_ms * 1000))
        if expires_us is not None:
            latest = min(latest, expires_us)
        self.sender.offer(t_us, frame, uplink_class("", from_gcs=True), key=key,
                          expires_us=latest)

    def advance(self, t_us: int) -> None:
        self.sender.advance(t_us)

    def take(self) -> list[tuple[int, bytes]]:
        """(start µs, frame) released since the last call, in wire order."""
        return [(t, f) for t, f, _ in self.sender.take()]

    def next_release_us(self) -> int | None:
        return self.sender.next_release_us()

    def airtime_us(self, frame: bytes) -> int:
        """How long `frame` occupies the wire."""
        return self.modem.serialisation_us(len(frame))

    def report(self) -> dict[str, Any]:
        """`protocol.modem_sender.ModemSender.report` plus the GCS share."""
        r = self.sender.report()
        r["gcs_share"] = self.params.gcs_share
        return r

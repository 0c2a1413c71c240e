"""MCU2's radio: the vehicle's end of the modem, in both directions.

Uplink: a datagram sent at `send_us` enters the modem model (`receive`) — from the paired
ground radio (`modem_up`: the station paces its sends to the wire) or from another transmitter
on the channel (`modem_up_unpaired`: its own airtime, buffer and ledger). At its delivery it
is logged to `modem.tlog` (stamped with its arrival, session µs), decoded (MAVLink 2, signed
when a key is given), and every message is judged once by the plausibility checks
(`protocol.plausibility`; counted in `uplink_ledger` / `unpaired_ledger`) before it is handed
to the handler registered for its type (`on`) — a table, not a chain of ifs: MCU2's fixes,
the parameter service, the command handler and the radio's own HEARTBEAT and TIMESYNC. A
handler that still raises on a message that passed the checks is counted
(`internal_errors`), never fatal: hostile input must not stop the vehicle.

Downlink: `send(t_us, compid, msg)` packs a message as MCU1's or MCU2's component and offers
it to the transmit queue (`firmware_sim.downlink_scheduler`), which starts each frame when the
wire is free; a frame leaving is logged to `modem.tlog` and goes through `modem_down` to the
session's `downlink_sink`. The link monitor sees every accepted message ("modem lost" /
"restored" events).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

from firmware_sim.config import DownlinkParams
from firmware_sim.downlink_scheduler import DownlinkScheduler
from firmware_sim.events import EventSink
from firmware_sim.health import LinkHealth
from firmware_sim.mcu2.link_monitor import LinkMonitor
from firmware_sim.telemetry_plan import TelemetryPlan, telemetry_plan
from protocol import signing as mavsign
from protocol.clock import SimClock
from protocol.link import Channel, Link, LinkConfig
from protocol.mavlink_endpoint import MavlinkEndpoint
from protocol.modem_sender import WakeTimer
from protocol.modem_traffic import MCU1_COMPID, MCU2_COMPID, VEHICLE_SYSID
from protocol.plausibility import PlausibilityLimits, check_uplink
from protocol.rejections import IngressLedger, Rejected
from protocol.scheduler import PRIO_DELIVERY, Scheduler
from protocol.tlog import TlogWriter
from protocol.transports import InMemoryPair

MakeLink = Callable[..., Link]


@dataclass(frozen=True)
class Uplink:
    """One accepted uplink message's context for its handler."""

    now_us: int  # arrival (session µs)
    send_us: int  # when the transmitter started it
    sender: str  # "sysid:compid"


UplinkHandler = Callable[[Any, Uplink], None]


class Radio:
    """The vehicle's modem end on MCU2 (see the module docstring)."""

    def __init__(self, modem: LinkConfig, downlink: DownlinkParams,
                 limits: PlausibilityLimits, sched: Scheduler, make_link: MakeLink,
                 link_monitor: LinkMonitor, on_event: EventSink,
                 tlog_path: Path | None = None, signing_key: bytes | None = None,
                 downlink_sink: Callable[[int, bytes], None] | None = None) -> None:
        """`make_link(name, config, channel=None)`: a link model of the session (seeded,
        listed in the summary). `signing_key` (32 bytes, `protocol.signing`): refuse uplink
        frames that are unsigned, wrongly signed or replayed."""
        self.modem = modem
        self.limits = limits
        self.sched = sched
        self.clock = sched.clock
        self._make_link = make_link
        self.link_monitor = link_monitor
        self._event = on_event
        self.downlink_sink = downlink_sink
        # One MAVLink packer per component (each keeps its own sequence numbers).
        self.mav = {c: mavlink2.MAVLink(None, VEHICLE_SYSID, c) for c in (MCU1_COMPID,
                                                                          MCU2_COMPID)}
        self.modem_up = make_link("modem_up", modem)
        self.modem_down = make_link("modem_down", modem)
        # Another transmitter heard on the channel: its own airtime and transmit buffer
        # (made when the first one is heard).
        self.modem_up_unpaired: Link | None = None
        self.downlink_queue = DownlinkScheduler(modem, downlink)
        self._downlink_wake = WakeTimer(sched, self._downlink_tick)
        self.telemetry_plan: TelemetryPlan = telemetry_plan(modem.baud, modem.bits_per_byte,
                                                            downlink.telemetry_share)
        self.tlog = TlogWriter(tlog_path) if tlog_path is not None else None
        rx_side, self._rx_feed = InMemoryPair("radio")
        self.endpoint = MavlinkEndpoint(rx_side, VEHICLE_SYSID, MCU2_COMPID)
        self.signing = signing_key is not None
        if signing_key is not None:
            # SimClock sessions start at a fixed timestamp (bit-identical logs); realtime at
            # the wall clock, so frames recorded in an earlier session are stale.
            ts = mavsign.LOCKSTEP_TIMESTAMP if isinstance(self.clock, SimClock) else \
                mavsign.wallclock_timestamp()
            mavsign.enable(self.endpoint.mav, signing_key, timestamp=ts, sign_outgoing=False)
        self.uplink_counts: dict[str, int] = {}
        # Every uplink input judged once: accepted, or rejected by cause (summary rejected{}).
        self.uplink_ledger = IngressLedger("modem_up")
        self.unpaired_ledger = IngressLedger("modem_up_unpaired")
        self.internal_errors = 0
        self.gcs_heartbeats = 0
        self.sender = ""  # "sysid:compid" of the uplink message being handled (events)
        self._handlers: dict[str, UplinkHandler] = {"HEARTBEAT": self._heartbeat}

    # -- the handler table -----------------------------------------------------------------
    def on(self, kinds: str | tuple[str, ...], handler: UplinkHandler) -> None:
        """Hand accepted uplink messages of these MAVLink types to `handler(msg, uplink)`."""
        for kind in (kinds,) if isinstance(kinds, str) else kinds:
            self._handlers[kind] = handler

    def _heartbeat(self, msg: Any, up: Uplink) -> None:
        self.gcs_heartbeats += 1

    # -- uplink ----------------------------------------------------------------------------
    def receive(self, send_us: int, frame: bytes, paired: bool = True) -> None:
        """A datagram sent at `send_us` enters the modem model — from the paired ground
        radio, or, `paired=False`, from another transmitter (own airtime, buffer, ledger)."""
        link = self.modem_up
        if not paired:
            if self.modem_up_unpaired is None:
                self.modem_up_unpaired = self._make_link("modem_up_unpaired", self.modem,
                                                         Channel())
            link = self.modem_up_unpaired
        for t in link.send(send_us, len(frame)):
            self.sched.at(t, self._arrives_guarded, frame, send_us, paired,
                          priority=PRIO_DELIVERY)

    def _arrives_guarded(self, frame: bytes, send_us: int = 0, paired: bool = True) -> None:
        try:
            self.arrives(frame, send_us, paired)
        except Exception:  # noqa: BLE001 - counted and reported in summary.json
            self.internal_errors += 1

    def _plausible(self, msg: Any, now_us: int, ledger: IngressLedger) -> bool:
        """Source, target and plausibility checks (`protocol.plausibility`), counted."""
        try:
            check_uplink(msg, now_us, self.limits, VEHICLE_SYSID, (MCU1_COMPID, MCU2_COMPID))
        except Rejected as rej:
            ledger.reject(rej.cause)
            return False
        ledger.accept()
        return True

    def arrives(self, frame: bytes, send_us: int = 0, paired: bool = True) -> None:
        """A datagram delivered now: logged, decoded, each message judged and dispatched."""
        now = self.clock.now_us()
        ledger = self.uplink_ledger if paired else self.unpaired_ledger
        if self.tlog is not None:
            self.tlog.write(now, frame)
        msgs = self.endpoint.feed(frame, end_of_datagram=True)
        if not msgs:  # nothing decodable: one rejection, for the datagram's first failure
            ledger.reject(self.endpoint.last_datagram_cause or "junk")
        for msg in msgs:
            if not self._plausible(msg, now, ledger):
                continue
            silence = self.link_monitor.on_message(now)
            if silence is not None:
                self._event("modem_restored", "resume", silence)
            kind = msg.get_type()
            self.sender = f"{msg.get_srcSystem()}:{msg.get_srcComponent()}"
            self.uplink_counts[kind] = self.uplink_counts.get(kind, 0) + 1
            handler = self._handlers.get(kind)
            if handler is not None:
                handler(msg, Uplink(now, send_us, self.sender))

    # -- downlink --------------------------------------------------------------------------
    def send(self, t_us: int, compid: int, msg: Any) -> None:
        """Queue one message of component `compid` for the modem (the queue decides when it
        starts)."""
        mav = self.mav[compid]
        self.downlink_queue.offer(t_us, bytes(msg.pack(mav)), msg.get_type(), mav.srcComponent)
        self._downlink_release()

    def _downlink_tick(self, t_us: int) -> None:
        self.downlink_queue.advance(t_us)
        self._downlink_release()

    def _downlink_release(self) -> None:
        """Frames the queue released: logged as they leave, into the modem model."""
        for t_us, frame in self.downlink_queue.take():
            if self.tlog is not None:
                self.tlog.write(t_us, frame)
            for t in self.modem_down.send(t_us, len(frame)):
                if self.downlink_sink is not None:
                    self.sched.at(t, self.downlink_sink, t, frame, priority=PRIO_DELIVERY)
        self._downlink_wake.request(self.downlink_queue.next_release_us())

    # -- state -----------------------------------------------------------------------------
    def link_health(self) -> LinkHealth:
        """The modem as SYS_STATUS reports it (`firmware_sim.health`)."""
        ep = self.endpoint
        return LinkHealth(self.link_monitor.lost, ep.lost,
                          sum(s.received for s in ep.sources.values()), ep.bad_frames)

    def flush(self) -> None:
        if self.tlog is not None:
            self.tlog.flush()

    def close(self) -> None:
        if self.tlog is not None:
            self.tlog.close()
            self.tlog = None

"""What a one-computer session vehicle shares with its kind's siblings: MCU2's radio.

Seed 002's quadrotor and seed 001's IBVS quadrotor each fly one on-board computer that owns
MCU2's `Radio` (modem model, tlog, ingress, signing, downlink queue) and a `ParamServer` over
its gains. Their MAVLink side is the same: PARAM_* answered on the radio, an accepted change
an event in summary.json, a failsafe event a STATUSTEXT, and the session's side of the radio
and logs. A kind supplies `radio`, `param_server`, `events`, `probe` and its gains' table
(`gain_table()`), and names itself in the events (`param_source`).
"""

from __future__ import annotations

from typing import Any

from firmware_sim.events import FailsafeEvent
from firmware_sim.mcu2.radio import Uplink
from protocol import mavlink_mapping as mm
from protocol.modem_traffic import MCU1_COMPID
from protocol.telemetry_records import StatusText


class RadioVehicle:
    """The MAVLink and session side of a vehicle whose computer owns MCU2's radio."""

    param_source = "onboard"
    radio: Any
    param_server: Any
    events: Any
    probe: Any

    def gain_table(self) -> Any:
        """The parameter table the GCS tunes (a `ParamTable`-like object with `as_dict`)."""
        raise NotImplementedError

    def _param(self, msg: Any, up: Uplink) -> None:
        """PARAM_* for the gains; an accepted change is an event (summary.json)."""
        before = self.gain_table().as_dict()
        for reply in self.param_server.handle(msg):
            self.radio.send(up.now_us, MCU1_COMPID, reply)
        changed = {n: v for n, v in self.gain_table().as_dict().items() if before[n] != v}
        if changed:
            self.events.command(self.param_source, "param_set",
                                {**changed, "from": self.radio.sender})

    def _event_downlink(self, ev: FailsafeEvent) -> None:
        if ev.cause == "command":
            return
        text = f"FS {ev.cause}: {ev.action}"[:50]
        self.radio.send(ev.t_us, MCU1_COMPID, mm.status_text_to_msg(StatusText("warning", text)))

    # -- the session's side ----------------------------------------------------------------
    def radio_receive(self, send_us: int, frame: bytes, paired: bool = True) -> None:
        self.radio.receive(send_us, frame, paired)

    def flush_logs(self) -> None:
        self.probe.flush()

    def close(self) -> None:
        self.probe.close()
        self.radio.close()

"""The live one-screen status of a running session (rich), from the station's status.json.

The ground-station process writes `status.json` twice a second (what it knows of the vehicle
from telemetry and what its vision is doing); `sitl run` shows it here, and so does
`groundstation run --status` on its own. A file keeps the view out of the station's hot loop
and works for any number of viewers.

The clock is the vehicle's session time (its telemetry and the simulator's frame stamps),
not how long the station has been up: start-up does not count, and the view ends at the
session's duration. FPS is over the latest ~19 pairs' exposure stamps (the camera's rate).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from rich.table import Table


def _fmt_vec(v: list[float] | None, scale: float = 1.0, unit: str = "") -> str:
    if not v:
        return "—"
    return "(" + ", ".join(f"{x * scale:+.3f}" for x in v) + f"){unit}"


def _modem_load(m: dict | None) -> str:
    """Share of the modem's capacity used each way over the last half second, what waits in
    the station's modem sender and what it has dropped (groundstation/uplink_scheduler)."""
    if not m or "up" not in m:
        return "—"
    queued = m.get("queued") or {}
    waiting = ", ".join(f"{k} {v}" for k, v in queued.items() if v) or "nothing"
    return (f"up {m['up'] * 100:3.0f} %, down {m['down'] * 100:3.0f} % of capacity; "
            f"waiting: {waiting}; dropped {m.get('dropped', 0)}")


def read_status(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def render(status: dict | None, mode: str, duration_s: float | None = None,
           signing: bool = False) -> Table:
    """One table: session, link quality and the modem's load, rates, latency, position,
    attitude, armed state."""
    t = Table(title=f"octo-sitl {mode} session", show_header=False, expand=False)
    t.add_column("what", style="bold")
    t.add_column("value")
    if status is None:
        t.add_row("status", "waiting for the ground station…")
        return t
    session = status.get("session_s")
    of = f" of {duration_s:g} s" if duration_s else ""
    t.add_row("time", "—" + of if session is None else f"{session:6.1f} s{of}")
    fps = status.get("fps")
    t.add_row("vision", f"{status.get('located', 0)}/{status.get('frames', 0)} frames located, "
              + ("—" if fps is None else f"{fps:5.2f}") + " FPS, "
              f"last {status.get('processing_ms') or 0:.1f} ms")
    if status.get("fixes_unsynced"):
        t.add_row("fixes held", f"{status['fixes_unsynced']} (no TIMESYNC answer yet: the "
                  "vehicle's clock is unknown)")
    t.add_row("fix (vision)", _fmt_vec(status.get("last_fix_m"), unit=" m"))
    t.add_row("position (MCU2)", _fmt_vec(status.get("position_m"), unit=" m"))
    att = status.get("attitude_rad")
    t.add_row("attitude ψ θ φ", _fmt_vec(att, 180 / math.pi, "°") if att else "—")
    mode_text = status.get("flight_mode") or "—"
    landed = status.get("landed_state")
    if status.get("vehicle_heartbeats"):
        t.add_row("armed", ("ARMED" if status.get("armed") else "disarmed")
                  + f", mode {mode_text}" + (f", {landed.replace('_', ' ')}" if landed else ""))
    else:
        t.add_row("armed", "— (no vehicle heartbeat yet)")
    bad = status.get("sensors_unhealthy") or []
    t.add_row("health", "[red]unhealthy: " + ", ".join(bad) + "[/red]" if bad else
              "all sensors healthy" if status.get("vehicle_heartbeats") else "—")
    t.add_row("downlink", f"{status.get('downlink_messages', 0)} msgs, "
              f"{status.get('downlink_lost', 0)} lost, "
              f"{status.get('downlink_bad_frames', 0)} bad")
    t.add_row("uplink", f"{status.get('uplink_datagrams', 0)} datagrams")
    t.add_row("modem load", _modem_load(status.get("modem")))
    t.add_row("GCS port", f"{status.get('gcs_out', 0)} out, {status.get('gcs_in', 0)} in")
    pwm = status.get("servo_pwm") or []
    t.add_row("PWM M1..M8", " ".join(str(p) for p in pwm) if pwm else "—")
    t.add_row("rejected", f"{status.get('rejected', 0)} hostile/bad inputs "
              "(by cause in summary.json rejected{})")
    if not (signing or status.get("signing")):
        # Documented in README "MAVLink signing": without a key anyone who reaches the
        # modem can command the vehicle.
        t.add_row("signing", "[yellow]OFF: uplink commands are not authenticated[/yellow]")
    return t

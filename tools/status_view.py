"""The live one-screen status of a running session (rich), from the station's status.json.

The ground-station process writes `status.json` twice a second (what it knows of the vehicle
from telemetry and what its vision is doing); the supervisor shows it here. A file keeps the
view out of the station's hot loop and works for any number of viewers.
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


def render(status: dict | None, mode: str, duration_s: float, signing: bool = False) -> Table:
    """One table: session, link quality and the modem's load, rates, latency, position,
    attitude, armed state."""
    t = Table(title=f"octo-sitl {mode} session", show_header=False, expand=False)
    t.add_column("what", style="bold")
    t.add_column("value")
    if status is None:
        t.add_row("status", "waiting for the ground station…")
        return t
    wall = status.get("wall_s") or 0.0
    frames = status.get("frames", 0)
    located = status.get("located", 0)
    fps = frames / wall if wall > 0 else 0.0
    t.add_row("time", f"{wall:6.1f} s of {duration_s:.0f} s")
    t.add_row("vision", f"{located}/{frames} frames located, {fps:4.1f} FPS, "
              f"last {status.get('processing_ms') or 0:.1f} ms")
    t.add_row("fix (vision)", _fmt_vec(status.get("last_fix_m"), unit=" m"))
    t.add_row("position (MCU2)", _fmt_vec(status.get("position_m"), unit=" m"))
    att = status.get("attitude_rad")
    t.add_row("attitude ψ θ φ", _fmt_vec(att, 180 / math.pi, "°") if att else "—")
    t.add_row("armed", "ARMED" if status.get("armed") else "disarmed")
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

"""`sitl fuzz` / `python -m tools.fuzz`: hostile input at a running realtime session.

    python -m tools.fuzz --inputs 100000 --duration 60 --out runs/fuzz [--seed N]
                         [--signing-key FILE] [--set section.key=value]...

Starts a `realtime` session (vehicle + ground station, `tools.two_process`) at the session's
own modem settings (by default the paper's 57 600 baud), plays the GCS on the station's router
port (it learns the station's address from the first telemetry datagram) and fires
`--inputs` hostile datagrams, half at the vehicle's modem port (MCU2's radio, `udpin`) and
half at the GCS port, evenly over the session (from 2 s after the first telemetry to 3 s
before the end); `--inputs 0` flies the same session without them (the baseline). Each input
is drawn from `CATEGORIES`: random bytes, truncated, CRC-corrupt and oversized frames,
unknown message ids, spoofed senders, commands for other targets, valid frames carrying
NaN/±inf or absurd values (1e9 m), fixes stamped in the past or the far future,
unsupported messages.

Where the inputs go. The fuzz's datagrams at the radio port come from another transmitter
than the station's paired radio: the vehicle's radio judges them on their own ledger
(``modem_up_unpaired``) after their own airtime at the modem's baud, and what their
transmitter's buffer (`[modem] tx_buffer_bytes`) cannot hold is dropped there
(``links.modem_up_unpaired.overflow``) — 50 000 of them offer ~65 kB/s, 11× what 57 600 baud
carries. The GCS port's are judged by the station *before* the modem (`groundstation.ingress`:
the vehicle's own checks) and what passes goes up through the station's modem sender, within
the GCS's share of the modem (`groundstation.uplink_scheduler`).

Then it checks, from `summary.json`:
* the aircraft still hovered (`hover` figures within `HOVER_BOUNDS`, the issue's acceptance);
* every input is accounted for: radio-port inputs = judged at ``modem_up_unpaired``
  (= its link's deliveries) + dropped at its transmitter's buffer + dropped by the kernel
  (a stalled process); GCS-port inputs = judged at ``gcs`` + dropped by the kernel; every
  admitted frame was forwarded, dropped by the station's sender (counted per cause) or
  still queued; every forwarded frame was judged by the vehicle (``modem_up``) and **none**
  was refused there
  (``rejected{modem_up.*}`` = 0: nothing the vehicle would refuse crossed the modem);
  the station's own datagrams all reached the vehicle's modem model;
* no handler raised (``uplink_internal_errors`` = 0).

`FAST_MODEM_BAUD` (2 Mbaud, `--set modem.baud=2000000`) is the case where the radio port's
flood fits the wire: every input there reaches the parser.
"""

from __future__ import annotations

import argparse
import json
import math
import random
import socket
import struct
import sys
import threading
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink2

from protocol.rejections import total_for

FAST_MODEM_BAUD = 2_000_000.0
HOVER_BOUNDS = {"rms_xy_m": 0.03, "rms_z_m": 0.03, "max_tilt_deg": 5.0}
NAN, INF = math.nan, math.inf
FUZZ_SYSID, FUZZ_COMPID = 255, 191  # a GCS-looking sender (not the station's 255/190)
VEHICLE = 1


def _vision(mav: mavlink2.MAVLink, x: float, y: float, z: float, usec: int) -> bytes:
    msg = mavlink2.MAVLink_vision_position_estimate_message(
        usec=usec, x=x, y=y, z=z, roll=0.0, pitch=0.0, yaw=NAN, covariance=[NAN] + [0.0] * 20,
        reset_counter=0)
    return bytes(msg.pack(mav))


def _param_set(mav: mavlink2.MAVLink, value: float, target: tuple[int, int] = (1, 2)) -> bytes:
    return bytes(mavlink2.MAVLink_param_set_message(
        target[0], target[1], b"SP_X", value, mavlink2.MAV_PARAM_TYPE_REAL32).pack(mav))


def _disarm(mav: mavlink2.MAVLink, target: tuple[int, int] = (1, 1),
            param1: float = 0.0) -> bytes:
    return bytes(mavlink2.MAVLink_command_long_message(
        target[0], target[1], mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 0,
        param1, 0, 0, 0, 0, 0, 0).pack(mav))


def _setpoint(mav: mavlink2.MAVLink, x: float) -> bytes:
    return bytes(mavlink2.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, mavlink2.MAV_FRAME_LOCAL_NED, 0b110111111000, x, -1.4, -0.6,
        0, 0, 0, 0, 0, 0, 0, 0).pack(mav))


def _bad_float(rng: random.Random) -> float:
    return rng.choice((NAN, INF, -INF))


class HostileInputs:
    """A seeded source of hostile datagrams, each with its category (see `CATEGORIES`)."""

    def __init__(self, seed: int = 0) -> None:
        self.rng = random.Random(seed)
        self.mav = mavlink2.MAVLink(None, FUZZ_SYSID, FUZZ_COMPID)
        self.spoof = mavlink2.MAVLink(None, VEHICLE, 1)
        self.nobody = mavlink2.MAVLink(None, 0, 0)

    def _valid(self) -> bytes:
        r = self.rng
        return r.choice((
            lambda: _vision(self.mav, 0.0, 1.4, -0.6, 5_000_000),
            lambda: _param_set(self.mav, 0.1),
            lambda: _disarm(self.mav),
        ))()

    # -- the categories: name -> (make, the cause the vehicle/station should give) ----------
    def random_bytes(self) -> bytes:
        return self.rng.randbytes(self.rng.randint(0, 280))

    def random_marker(self) -> bytes:
        return b"\xfd" + self.rng.randbytes(self.rng.randint(0, 280))

    def truncated(self) -> bytes:
        f = self._valid()
        return f[: self.rng.randint(1, len(f) - 1)]

    def crc(self) -> bytes:
        f = bytearray(self._valid())
        i = self.rng.randint(mavlink2.HEADER_LEN_V2, len(f) - 1)  # payload or checksum
        f[i] ^= self.rng.randint(1, 255)
        return bytes(f)

    def oversized(self) -> bytes:
        f = bytearray(self._valid())
        n = 255
        payload = bytes(f[10:-2]) + self.rng.randbytes(n - (len(f) - 12))
        return bytes(f[:1]) + bytes([n]) + bytes(f[2:10]) + payload + bytes(f[-2:])

    def unknown_id(self) -> bytes:
        payload = self.rng.randbytes(self.rng.randint(1, 40))
        hdr = struct.pack("<BBBBBBB", 0xFD, len(payload), 0, 0, 0, FUZZ_SYSID, FUZZ_COMPID)
        return hdr + b"\xef\xcd\xab" + payload + self.rng.randbytes(2)

    def wrong_source(self) -> bytes:
        return _vision(self.rng.choice((self.spoof, self.nobody)), 0.0, 1.4, -0.6, 5_000_000)

    def wrong_target(self) -> bytes:
        if self.rng.random() < 0.5:
            return _disarm(self.mav, (42, 1))
        return _param_set(self.mav, 0.1, (1, 99))

    def nan(self) -> bytes:
        r = self.rng
        k = r.randrange(4)
        if k == 0:
            xyz = [0.0, 1.4, -0.6]
            xyz[r.randrange(3)] = _bad_float(r)
            return _vision(self.mav, *xyz, usec=5_000_000)
        if k == 1:
            return _param_set(self.mav, _bad_float(r))
        if k == 2:
            return _setpoint(self.mav, _bad_float(r))
        return _disarm(self.mav, param1=r.choice((INF, -INF)))

    def out_of_range(self) -> bytes:
        r = self.rng
        k = r.randrange(4)
        big = r.choice((1e9, -1e9, 3e38))
        if k == 0:
            return _vision(self.mav, big, 1.4, -0.6, 5_000_000)
        if k == 1:
            return _param_set(self.mav, r.choice((1e30, -1e30)))
        if k == 2:
            return _setpoint(self.mav, big)
        return _disarm(self.mav, param1=1e20)

    def stale_timestamp(self) -> bytes:
        return _vision(self.mav, 0.0, 1.4, -0.6, usec=1)

    def future_timestamp(self) -> bytes:
        return _vision(self.mav, 0.0, 1.4, -0.6, usec=1 << 62)

    def unsupported(self) -> bytes:
        return bytes(self.mav.mission_clear_all_encode(1, 1).pack(self.mav))

    def next(self) -> tuple[bytes, str]:
        """One hostile datagram and its category."""
        name = self.rng.choice(CATEGORY_NAMES)
        return getattr(self, name)(), name


# category -> the rejection cause expected (None: whichever the bytes earn; "signed" links
# refuse every well-formed frame as "unsigned" before looking inside).
CATEGORIES: dict[str, str | None] = {
    "random_bytes": None, "random_marker": None, "truncated": "truncated", "crc": "crc",
    "oversized": "crc", "unknown_id": "unknown_id", "wrong_source": "wrong_source",
    "wrong_target": "wrong_target", "nan": "nan", "out_of_range": "out_of_range",
    "stale_timestamp": "stale_timestamp", "future_timestamp": "future_timestamp",
    "unsupported": "unsupported",
}
CATEGORY_NAMES = tuple(CATEGORIES)
FRAME_LEVEL = {"truncated", "crc", "unknown_id"}  # judged before signing / content


def expected_causes(categories: Counter[str], signing: bool = False) -> tuple[Counter, int]:
    """(expected rejections by cause, inputs of the random categories) for a fuzz mix."""
    out: Counter[str] = Counter()
    free = 0
    for cat, n in categories.items():
        cause = CATEGORIES[cat]
        if cause is None:
            free += n
        elif signing and cat not in FRAME_LEVEL:
            out["unsigned"] += n
        else:
            out[cause] += n
    return out, free


# -- the realtime run -----------------------------------------------------------------------

def _pace(sends: list[tuple[int, bytes]], start: float, window_s: float,
          send: Callable[[int, bytes], None], stop: threading.Event) -> float:
    """Send `sends` evenly over `window_s` from `start` (monotonic); returns the span."""
    n = len(sends)
    i = 0
    while i < n and not stop.is_set():
        due = min(n, int(n * (time.monotonic() - start) / window_s) + 1)
        while i < due:
            send(*sends[i])
            i += 1
        time.sleep(0.001)
    return time.monotonic() - start


def run_fuzz(n_inputs: int, duration_s: float, out: Path, seed: int = 0,
             overrides: list[str] | None = None, signing_key: str = "",
             timeout_s: float = 600.0) -> dict:
    """Fly a realtime session under `n_inputs` hostile datagrams; return the figures."""
    from tools.two_process import run_two_process

    gen = HostileInputs(seed)
    t_gen = time.perf_counter()
    inputs = [gen.next() for _ in range(n_inputs)]
    gen_s = time.perf_counter() - t_gen
    to_radio = [(0, d) for d, _ in inputs[0::2]]
    to_gcs = [(1, d) for d, _ in inputs[1::2]]
    cats = {"radio": Counter(c for _, c in inputs[0::2]),
            "gcs": Counter(c for _, c in inputs[1::2])}
    sends = [s for pair in zip(to_radio, to_gcs, strict=False) for s in pair]
    sends += to_radio[len(to_gcs):]

    gcs_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs_sock.bind(("127.0.0.1", 0))
    gcs_sock.settimeout(0.2)
    radio_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    ports: dict[str, int] = {}
    result: dict = {}
    settle = min(10.0, max(2.0, duration_s - 4.0))  # hover figures on the last ≥ 4 s
    ov = [f"session.duration_s={duration_s}",
          f"session.settle_window_s={settle}"] + list(overrides or [])

    def session() -> None:
        try:
            result["summary"] = run_two_process(
                "realtime", out, None, ov, timeout_s=timeout_s,
                gcs=f"udpout:127.0.0.1:{gcs_sock.getsockname()[1]}", ports=ports,
                signing_key=signing_key)
        except Exception as err:  # noqa: BLE001 - reported by the caller
            result["error"] = err

    th = threading.Thread(target=session, daemon=True)
    th.start()
    station_addr = None
    deadline = time.monotonic() + 60
    while station_addr is None and th.is_alive() and time.monotonic() < deadline:
        try:
            _, station_addr = gcs_sock.recvfrom(65536)
        except TimeoutError:
            pass
    if station_addr is None:
        th.join(timeout_s)
        raise RuntimeError(f"no telemetry on the GCS port: {result.get('error')}")
    first = time.monotonic()
    radio = ("127.0.0.1", ports["radio"])
    sent = Counter()

    def send(kind: int, data: bytes) -> None:
        (radio_sock if kind == 0 else gcs_sock).sendto(data, radio if kind == 0 else
                                                        station_addr)
        sent["radio" if kind == 0 else "gcs"] += 1

    stop = threading.Event()
    drain = threading.Thread(target=_drain, args=(gcs_sock, stop), daemon=True)
    drain.start()
    while time.monotonic() < first + 2.0:
        time.sleep(0.01)
    window = max(1.0, duration_s - 5.0)
    span = _pace(sends, time.monotonic(), window, send, stop)
    th.join(timeout_s)
    stop.set()
    drain.join(2)
    gcs_sock.close()
    radio_sock.close()
    if "error" in result:
        raise RuntimeError(f"session failed under fuzz: {result['error']}")
    fig = check(result["summary"], sent, cats, span, gen_s, bool(signing_key))
    fig["fix_latency_ms"] = fix_latency(out)
    return fig


def fix_latency(out: Path) -> dict:
    """Exposure → MCU2 of the fixes used (timing.json end_to_end_ms): the total to the PWM
    write and the modem stage, {n, p50, p99, max} in ms."""
    try:
        e2e = json.loads((out / "timing.json").read_text())["end_to_end_ms"]
    except (OSError, ValueError, KeyError):
        return {}
    pick = ("n", "p50", "p99", "max")
    return {"total": {k: e2e["total"].get(k) for k in pick},
            "modem": {k: e2e["stages"].get("modem", {}).get(k) for k in pick}}


def _drain(sock: socket.socket, stop: threading.Event) -> None:
    """Keep reading the telemetry the station forwards to the (fuzzing) GCS."""
    while not stop.is_set():
        try:
            sock.recvfrom(65536)
        except TimeoutError:
            continue
        except OSError:
            return


#: A render of the camera process this late means the host, not the session, stalled.
STARVED_RENDER_LATE_US = 200_000


def starvation_signs(summary: dict) -> list[str]:
    """Signs that the host starved a realtime session (whatever the inputs): an IMU-stale or
    modem-lost failsafe (the emulator's own loop stalled), a camera render 200 ms late (no
    frame for vision: it goes stale with or without a fuzz)."""
    out = [e["cause"] for e in summary.get("events", [])
           if e.get("cause") in ("imu_stale", "modem_lost")]
    late = (summary.get("camera_process") or {}).get("max_late_us", 0)
    if late >= STARVED_RENDER_LATE_US:
        out.append(f"camera render {late / 1000:.0f} ms late")
    return out


def _ledger(ing: dict, name: str) -> dict:
    return {"inputs": 0, "accepted": 0, "rejected": 0, **ing.get(name, {})}


def _tally(summary: dict, sent: Counter) -> dict:
    """Where the inputs went, from the summary's ledgers and link counters."""
    ing = summary.get("ingress", {})
    gs = summary.get("groundstation", {})
    links = summary["links"]
    paired = links["modem_up"]
    other = {"sent": 0, "delivered": 0, "lost": 0, "overflow": 0,
             **links.get("modem_up_unpaired", {})}
    up_classes = ((summary.get("modem") or {}).get("up") or {}).get("classes", {})
    gcs_q = up_classes.get("gcs", {})
    own_sent = sum(up_classes.get(c, {}).get("sent", 0) for c in ("position_fix", "station"))
    station_sent = gs.get("uplink_datagrams", 0)
    up, unp, gcs = (_ledger(ing, n) for n in ("modem_up", "modem_up_unpaired", "gcs"))
    # GCS-port frames the station admitted: forwarded, dropped by its sender, still queued.
    gcs_dropped = sum(gcs_q.get("dropped", {}).values()) + gcs_q.get("queued_at_end", 0)
    # Datagrams the kernel dropped before a process read them (a stalled process with a full
    # socket buffer): never judged, so counted apart — the fuzz's at the radio and GCS ports
    # and the station's own uplink. What reached the radio's socket after the session's end
    # was in flight, not dropped.
    after = {"paired": 0, "unpaired": 0,
             **summary["counters"].get("radio_after_end", {})}
    radio_dropped = sent["radio"] - other["sent"] - after["unpaired"]
    gcs_read = gs.get("gcs_in", sent["gcs"])  # datagrams the station read from its GCS port
    gcs_dropped_kernel = sent["gcs"] - gcs_read
    return {"paired": paired, "other": other, "up_classes": up_classes, "gcs_q": gcs_q,
            "own_sent": own_sent, "station_sent": station_sent, "up": up, "unp": unp,
            "gcs": gcs, "gcs_dropped": gcs_dropped, "forwarded": gcs_q.get("sent", 0),
            "after": after, "radio_dropped": radio_dropped, "gcs_read": gcs_read,
            "gcs_dropped_kernel": gcs_dropped_kernel,
            "dropped": radio_dropped + gcs_dropped_kernel
            + (station_sent - paired["sent"] - after["paired"])}


def _checks(summary: dict, sent: Counter, t: dict) -> dict[str, bool]:
    """Each accounting check of the module docstring, on the tallies `t`."""
    rej = summary.get("rejected", {})
    hover = summary["hover"]
    up, unp, gcs, other = t["up"], t["unp"], t["gcs"], t["other"]
    hostile = sent["radio"] + sent["gcs"]
    return {
        "hover": all(hover.get(k) is not None and hover[k] <= v
                     for k, v in HOVER_BOUNDS.items()),
        "every_uplink_judged": up["inputs"] == t["paired"]["delivered"]
        and unp["inputs"] == other["delivered"],
        "every_gcs_input_judged": gcs["inputs"] == t["gcs_read"],
        "every_admitted_gcs_frame_accounted": t["gcs_q"].get("offered", 0) == gcs["accepted"]
        and gcs["accepted"] == t["forwarded"] + t["gcs_dropped"],
        # ... and the station wrote exactly what its sender started (own + forwarded).
        "nothing_refused_crossed_the_modem": total_for(rej, "modem_up") == 0
        and t["station_sent"] == t["own_sent"] + t["forwarded"],
        "hostile_adds_up": hostile == (unp["inputs"] + other["lost"] + gcs["inputs"]
                                       + t["after"]["unpaired"] + t["radio_dropped"]
                                       + t["gcs_dropped_kernel"]),
        "no_internal_errors": summary["counters"].get("uplink_internal_errors", 0) == 0,
    }


def check(summary: dict, sent: Counter, cats: dict[str, Counter], span_s: float,
          gen_s: float, signing: bool) -> dict:
    """The fuzz figures and whether each check passed (see the module docstring)."""
    t = _tally(summary, sent)
    hover = summary["hover"]
    hostile = sent["radio"] + sent["gcs"]
    chance_gcs = t["up"]["accepted"] - t["own_sent"]  # forwarded frames the vehicle took
    chance_radio = t["unp"]["accepted"]
    starved = starvation_signs(summary)
    # A process stalled long enough for its socket buffer to overflow (kernel drops), for a
    # failsafe to see its own IMU go stale or for a frame to be rendered 200 ms late did not
    # keep real time: the host was starved.
    kept_up = not starved and t["dropped"] == 0
    checks = _checks(summary, sent, t)
    exp_radio, free_radio = expected_causes(cats["radio"], signing)
    return {
        "modem_capacity_Bps": ((summary.get("modem") or {}).get("down") or {}).get(
            "capacity_Bps"),
        "inputs_sent": dict(sent), "hostile_total": hostile,
        "send_span_s": span_s, "inputs_per_s": hostile / span_s if span_s > 0 else 0.0,
        "generate_inputs_per_s": hostile / gen_s if gen_s > 0 else 0.0,
        "rejected": summary.get("rejected", {}), "valid_by_chance": chance_gcs + chance_radio,
        "valid_by_chance_gcs": chance_gcs, "valid_by_chance_radio": chance_radio,
        "legit_uplink": t["own_sent"],
        "radio_port": {"judged": t["unp"]["inputs"],
                       "transmitter_overflow": t["other"]["overflow"],
                       "kernel_dropped": t["radio_dropped"],
                       "after_end": t["after"]["unpaired"]},
        "station_uplink_after_end": t["after"]["paired"],
        "gcs_port": {"judged": t["gcs"]["inputs"], "admitted": t["gcs"]["accepted"],
                     "forwarded": t["forwarded"], "dropped_by_sender": t["gcs_dropped"],
                     "kernel_dropped": t["gcs_dropped_kernel"]},
        "uplink_classes": {n: {k: c.get(k) for k in ("offered", "sent", "dropped",
                                                      "queue_delay_ms")}
                           for n, c in t["up_classes"].items()},
        "expected_radio_causes": dict(exp_radio), "radio_random_inputs": free_radio,
        "hover": {k: hover.get(k) for k in ("settle_time_s", "rms_xy_m", "rms_z_m",
                                            "max_tilt_deg", "final_position_m")},
        "vision_located": summary.get("vision", {}).get("located"),
        "position_fixes_used": summary["counters"].get("position_fixes_used"),
        "loopback_dropped": t["dropped"], "host_kept_real_time": kept_up,
        "host_starvation_events": starved,
        "checks": checks,
        # Hover is required when the host kept real time; the rest always.
        "ok": all(v for k, v in checks.items() if k != "hover") and
              (checks["hover"] or not kept_up),
    }


def main(argv: list[str] | None = None) -> int:
    """Command line: run, print the figures (JSON), exit 0 if every check passed."""
    ap = argparse.ArgumentParser(prog="sitl fuzz", description=__doc__.split("\n\n")[0])
    ap.add_argument("--inputs", type=int, default=100_000)
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--out", default="runs/fuzz")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--signing-key", default="", metavar="FILE")
    ap.add_argument("--set", dest="overrides", action="append", default=[])
    args = ap.parse_args(argv)
    fig = run_fuzz(args.inputs, args.duration, Path(args.out), args.seed, args.overrides,
                   args.signing_key)
    print(json.dumps(fig, indent=2))
    return 0 if fig["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())

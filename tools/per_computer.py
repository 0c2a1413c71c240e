"""`sitl run --mode lockstep --topology per_computer`: one process per computer (issue 18).

Starts the plant, MCU1 and MCU2 (`python -m firmware_sim.computers ROLE`) and the ground
station (`groundstation run --lockstep`, as `tools/two_process.py` does), wires them —

    plant ──IMU frames: pty (MCU1 opens its slave path)──▶ MCU1
    MCU1 ◀──CAN: python-can udp_multicast (ff11:: interface-local, hop limit 0)──▶ MCU2
    MCU1, MCU2 ──PWM records: Unix datagram sockets──▶ plant
    MCU1 ──status records: Unix datagram socket──▶ MCU2's radio
    MCU2's radio ──the GCS's calls on MCU1 (arm, land, parameters): Unix datagram──▶ MCU1
    MCU2 ◀──modem: UDP (MAVLink 2)──▶ ground station ◀──video: TCP── plant

— and is the lockstep coordinator between the three simulated computers
(`protocol.lockstep_sync`): it grants each process a horizon, takes its report (its next
event, what it put on each wire) and passes the announcements with the receiver's next grant.
Each process's output is in DIR/<name>.log; a child that dies ends the session naming it
(the others are stopped, none is left behind). The session's files are the in-process
ones: DIR/truth.csv (the plant's), DIR/modem.tlog and fixes.csv (MCU2's), summary.json.
"""

from __future__ import annotations

import json
import os
import select
import shutil
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from protocol.lockstep_sync import Coordinator, LineReader, encode
from protocol.shutdown import supervised_env
from tools.session_dir import clear_session_dir
from tools.two_process import SessionFailed, free_ports, rig_calibration

ROLES = ("plant", "mcu1", "mcu2")
#: Wire name → the role that reads it.
ROUTES = {"imu": "mcu1", "can21": "mcu1", "cmd": "mcu1", "pwm1": "plant", "pwm2": "plant",
          "can12": "mcu2", "status": "mcu2", "uplink": "mcu2"}
START_TIMEOUT_S = 90.0
STEP_TIMEOUT_S = 120.0
#: What each process's directory holds that the session keeps (the rest are the inert
#: replicas' files).
OWNED = {"plant": ("truth.csv",), "mcu2": ("modem.tlog", "fixes.csv")}


def check_per_computer(cfg: Any, mode: str) -> None:
    """ValueError naming the key or flag when this session cannot run per computer."""
    if cfg.vehicle.kind != "octorotor":
        raise ValueError(f"session.topology = \"per_computer\" is built for the octorotor "
                         f"(vehicle.kind = \"octorotor\"), not {cfg.vehicle.kind!r}")
    if mode not in ("lockstep", "realtime"):
        raise ValueError("--mode: session.topology = \"per_computer\" runs in lockstep or "
                         "realtime (its processes are the session)")
    if cfg.session.position_source != "stereo":
        raise ValueError("session.position_source: per_computer sessions need the stereo "
                         "ground station")
    if cfg.scenario.altitude == "manual":
        raise ValueError("scenario.altitude: the pilot's radio is not a per_computer wire yet")


def _commands(out: Path, config: str | None, overrides: list[str], gcs: str,
              control: str, signing_key: str, mode: str) -> dict[str, list[str]]:
    p_radio, p_ground, p_station_radio, p_video, p_can = free_ports(
        [socket.SOCK_DGRAM, socket.SOCK_DGRAM, socket.SOCK_DGRAM, socket.SOCK_STREAM,
         socket.SOCK_DGRAM])
    common = (["--config", config] if config else []) + \
        [a for o in overrides for a in ("--set", o)]
    py = sys.executable
    tag = f"octo-sitl-{os.getpid()}-{p_can}"
    pwm1, pwm2, status, cmd = (f"unix:@{tag}-{w}" for w in ("pwm1", "pwm2", "status", "cmd"))
    can = f"udp_multicast:ff11::5349:544c,{p_can}"
    comp = [py, "-m", "firmware_sim.computers"]
    base = ["--control", control, "--out", str(out), "--mode", mode, *common]
    key = ["--signing-key", signing_key] if signing_key else []
    return {
        "plant": [*comp, "plant", *base, "--pwm", pwm1, "--pwm", pwm2,
                  "--video-port", str(p_video)],
        "mcu2": [*comp, "mcu2", *base, "--can", can, "--pwm", pwm2, "--status", status,
                 "--cmd", cmd,
                 "--radio", f"udpin:127.0.0.1:{p_radio}",
                 "--radio-peer", f"127.0.0.1:{p_station_radio}",
                 "--ground", f"udpout:127.0.0.1:{p_ground}", *key],
        # MCU1's IMU port is the plant's pty, known once the plant has said hello.
        "mcu1": [*comp, "mcu1", *base, "--can", can, "--pwm", pwm1, "--status", status,
                 "--cmd", cmd],
        "groundstation": [py, "-m", "groundstation.cli", "run",
                          *rig_calibration(out, config, overrides),
                          "--video", f"127.0.0.1:{p_video}",
                          "--downlink", f"udpin:127.0.0.1:{p_ground}",
                          "--uplink", f"udpout:127.0.0.1:{p_radio}?bind=127.0.0.1:"
                                      f"{p_station_radio}",
                          "--out", str(out), "--gcs", gcs, "--no-status",
                          *(["--lockstep"] if mode == "lockstep" else []), *common, *key],
    }


class Interrupted(Exception):
    """SIGINT/SIGTERM to the supervisor: the session stops where it is."""


class PerComputerSession:
    """The four children, the control connections and the coordinator."""

    def __init__(self, out: Path, config: str | None, overrides: list[str], gcs: str = "",
                 signing_key: str = "", timeout_s: float = 3600.0,
                 mode: str = "lockstep") -> None:
        from tools.config import load_config

        self.cfg = load_config(config, overrides)
        check_per_computer(self.cfg, mode)
        self.mode = mode
        self.out = out
        self.timeout_s = timeout_s
        self.server = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        name = f"octo-sitl-ctl-{os.getpid()}-{id(self)}"
        self.server.bind(b"\0" + name.encode())
        self.server.listen(8)
        self.cmds = _commands(out, config, overrides, gcs, "@" + name, signing_key, mode)
        self.procs: dict[str, subprocess.Popen] = {}
        self.logs: dict[str, Any] = {}
        self.conns: dict[str, socket.socket] = {}
        self.readers: dict[str, LineReader] = {}
        self.hellos: dict[str, dict] = {}
        self.coord: Coordinator | None = None
        self.stop: Any = None  # a protocol.shutdown.StopRequest, if the caller has one

    def _check_stop(self) -> None:
        if self.stop is not None and self.stop.requested:
            raise Interrupted(self.stop.reason)

    # -- children ----------------------------------------------------------------------------
    def _start(self, name: str, extra: list[str] | None = None) -> None:
        self.logs[name] = open(self.out / f"{name}.log", "w", encoding="utf-8")
        env = supervised_env({**os.environ, "PYTHONUNBUFFERED": "1"})
        self.procs[name] = subprocess.Popen([*self.cmds[name], *(extra or [])],
                                            stdout=self.logs[name], stderr=subprocess.STDOUT,
                                            env=env, process_group=0)

    def pids(self) -> dict[str, int]:
        return {n: p.pid for n, p in self.procs.items()}

    def _dead(self) -> str | None:
        """Why the session must end: the child that exited before its time — one ended by a
        signal first (the others may have failed *because* it went: a plant whose station
        vanished, say)."""
        codes = {n: p.poll() for n, p in self.procs.items()}
        early = [n for n, c in codes.items() if c is not None and c != 0]
        early.sort(key=lambda n: codes[n] >= 0)  # type: ignore[operator]
        if not early:
            return None
        n = early[0]
        how = f"was killed by signal {-codes[n]}" if codes[n] < 0 \
            else f"exited with status {codes[n]}"  # type: ignore[operator]
        return f"the {n} process {how} (see {self.out / (n + '.log')})"

    def _accept_hello(self, deadline: float) -> None:
        """One child's control connection and its hello."""
        self.server.settimeout(0.2)
        while True:
            self._check_stop()
            why = self._dead()
            if why:
                raise SessionFailed(why)
            if time.monotonic() > deadline:
                raise SessionFailed("a computer did not start within "
                                    f"{START_TIMEOUT_S:.0f} s")
            try:
                conn, _ = self.server.accept()
                break
            except TimeoutError:
                continue
        conn.settimeout(None)
        reader = LineReader(conn)
        r, _, _ = select.select([conn], [], [], max(0.0, deadline - time.monotonic()))
        if not r:
            raise SessionFailed("a computer connected but said nothing")
        hello = reader.one()
        role = hello["hello"]
        self.conns[role], self.readers[role], self.hellos[role] = conn, reader, hello

    def start(self) -> None:
        deadline = time.monotonic() + START_TIMEOUT_S
        # In the order their sockets need: the plant binds the PWM sockets (and takes the
        # station's video connection), MCU2 the status socket, MCU1 connects to all.
        for name in ("plant", "groundstation"):
            self._start(name)
        while "plant" not in self.hellos:
            self._accept_hello(deadline)
        self._start("mcu2")
        while "mcu2" not in self.hellos:
            self._accept_hello(deadline)
        self._start("mcu1", ["--imu", self.hellos["plant"]["imu_serial"]])
        while "mcu1" not in self.hellos:
            self._accept_hello(deadline)
        la_imu = int(self.hellos["plant"]["imu_lookahead_us"])
        lookahead = {(q, p): 0 for q in ROLES for p in ROLES if q != p}
        lookahead[("plant", "mcu1")] = la_imu  # the only wire plant → MCU1: the IMU line
        self.coord = Coordinator(list(ROLES), lookahead, ROUTES,
                                 int(round(self.cfg.session.duration_s * 1e6)))
        for role in ROLES:
            self.coord.members[role].next = tuple(self.hellos[role]["next"])  # type: ignore

    # -- lockstep ----------------------------------------------------------------------------
    def step_all(self) -> None:
        """Grant, collect reports, until every computer is past the session's end."""
        coord = self.coord
        assert coord is not None
        deadline = time.monotonic() + self.timeout_s
        by_sock = {c: r for r, c in self.conns.items()}
        while True:
            self._check_stop()
            for role, h, inbox in coord.grantable():
                try:
                    self.conns[role].sendall(encode({"h": h, "in": inbox}))
                except OSError:
                    self._lost(role)
            if coord.finished():
                return
            running = [self.conns[r] for r, m in coord.members.items() if m.running]
            if not running:
                raise SessionFailed("lockstep deadlock: no computer can advance "
                                    f"({ {r: m.next for r, m in coord.members.items()} })")
            ready, _, _ = select.select(running, [], [], 0.5)
            if not ready:
                why = self._dead()
                if why:
                    raise SessionFailed(why)
                if time.monotonic() > deadline:
                    raise SessionFailed(f"session exceeded {self.timeout_s:.0f} s")
                continue
            for s in ready:
                role = by_sock[s]
                try:
                    msgs = self.readers[role].messages()
                except (EOFError, OSError):
                    self._lost(role)
                for m in msgs:
                    coord.report(role, m["done"], m["out"], m["bounds"])

    def run_realtime(self, lead_s: float = 2.0) -> None:
        """Realtime: session time 0 at one host instant for all (`lead_s` from now: each
        process takes its real-time policy and the plant starts its camera process), then
        watch them until each has flown to the end (a failure names the child)."""
        epoch = time.monotonic_ns() + int(lead_s * 1e9)
        for role in ROLES:
            self.conns[role].sendall(encode({"start": epoch}))
        deadline = time.monotonic() + lead_s + self.cfg.session.duration_s + self.timeout_s
        while True:
            self._check_stop()
            why = self._dead()
            if why:
                raise SessionFailed(why)
            if all(self.procs[n].poll() == 0 for n in ROLES):
                return
            if time.monotonic() > deadline:
                raise SessionFailed(f"session exceeded {self.timeout_s:.0f} s")
            time.sleep(0.05)

    def _lost(self, role: str, timeout_s: float = 5.0) -> None:
        """`role`'s control connection broke: SessionFailed naming who went."""
        try:
            self.procs[role].wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            pass
        time.sleep(0.2)  # whoever it was that went first, let its exit be seen
        raise SessionFailed(self._dead() or f"the {role} process closed its control "
                            "connection") from None

    def finish(self) -> None:
        for role in ROLES:
            if self.mode == "lockstep":
                self.conns[role].sendall(encode({"end": "completed"}))
        for name in (*ROLES, "groundstation"):
            try:
                code = self.procs[name].wait(timeout=60)
            except subprocess.TimeoutExpired:
                raise SessionFailed(f"the {name} process did not end after the session") from None
            if code != 0:
                raise SessionFailed(f"the {name} process exited with status {code} "
                                    f"(see {self.out / (name + '.log')})")

    def close(self) -> None:
        """Stop (then kill) every child still running; close what is open."""
        for p in self.procs.values():
            if p.poll() is None:
                p.terminate()
        for p in self.procs.values():
            try:
                p.wait(timeout=5)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=5)
        for c in self.conns.values():
            c.close()
        self.server.close()
        for f in self.logs.values():
            f.close()

    # -- the session's files -----------------------------------------------------------------
    def collect(self) -> dict[str, Any]:
        """Each computer's kept files up into DIR, the summary merged from their reports."""
        for role, names in OWNED.items():
            for n in names:
                src = self.out / role / n
                if src.exists():
                    shutil.move(str(src), self.out / n)
        for role in ROLES:
            shutil.rmtree(self.out / role, ignore_errors=True)
        reps = {r: json.loads((self.out / f"{r}.json").read_text()) for r in ROLES}
        cfg = self.cfg
        plant = reps["plant"]
        summary: dict[str, Any] = {
            "mode": self.mode, "topology": "per_computer", "seed": cfg.session.seed,
            "sim_time_s": plant["sim_time_us"] / 1e6, "duration_s": cfg.session.duration_s,
            "hover": plant.get("hover"), "frames_sent": plant.get("frames_sent"),
            "sync": {"grants": self.coord.grants if self.coord else 0,
                     "lookahead_us": {"plant->mcu1": self.hellos["plant"]["imu_lookahead_us"]}},
            "computers": {r: {k: v for k, v in rep.items() if k != "wires"
                              and k != "received"} for r, rep in reps.items()},
        }
        summary.update(self._truth_scores())
        gs_file = self.out / "groundstation.json"
        if gs_file.exists():
            from tools.session import merge_station

            gs = json.loads(gs_file.read_text())
            merge_station(summary, gs)  # vision's frames and processing; the ingresses
            summary["groundstation"] = gs
        wires = {r: {"sent": rep.get("wires", {}), "received": rep.get("received", {})}
                 for r, rep in reps.items()}
        (self.out / "wires.json").write_text(json.dumps(wires) + "\n")
        timing = self._merge_timing()
        summary.update(self._flight_figures(summary["sim_time_s"], reps,
                                            timing.get("tasks", {})))
        with open(self.out / "summary.json", "w", encoding="utf-8") as f:
            json.dump(summary, f, indent=2)
            f.write("\n")
        return summary

    def _truth_scores(self) -> dict[str, Any]:
        """summary.json's `attitude_error_deg` and `vision`: MCU1's estimates and MCU2's
        fixes scored against the plant's truth (`firmware_sim.computers.truth_scoring`), as
        one process scores them."""
        from firmware_sim.computers.truth_scoring import (
            ATTITUDE_ESTIMATES,
            EXPOSURE_TRUTH,
            IMU_TRUTH,
            attitude_errors,
            vision_errors,
        )

        truth, fixes = self.out / EXPOSURE_TRUTH, self.out / "fixes.csv"
        imu, estimates = self.out / IMU_TRUTH, self.out / ATTITUDE_ESTIMATES
        out: dict[str, Any] = {}
        if imu.exists() and estimates.exists():
            out["attitude_error_deg"] = attitude_errors(imu, estimates)
        if truth.exists() and fixes.exists():
            out["vision"] = {"frames": None, "located": None, "not_found": {},
                             "processing_ms": None, **vision_errors(fixes, truth)}
        for p in (truth, imu, estimates):
            p.unlink(missing_ok=True)
        return out

    def _flight_figures(self, sim_time_s: float, reps: dict[str, Any],
                        tasks: dict[str, Any]) -> dict[str, Any]:
        """The keys a vehicle-process summary has that `sitl report` and sweeps read: how
        the session ended, what it flew to, its speed (session time over the slowest
        computer's wall time of the flight) and the headline rates (timing.json's)."""
        cfg = self.cfg
        wall_s = max(float(rep.get("wall_s") or 0.0) for rep in reps.values())
        rates = {n: tasks[n]["achieved_rate_hz"] for n in
                 ("physics", "imu", "attitude_loop", "lateral_loop", "camera") if n in tasks}
        if "camera" in rates:  # the stereo topology's position source is its cameras
            rates["position_source"] = rates["camera"]
        return {
            "ended": "completed", "planned_duration_s": cfg.session.duration_s,
            "position_source": cfg.session.position_source,
            "setpoint_m": list(cfg.scenario.setpoint_m),
            "wall_time_s": round(wall_s, 3),
            "real_time_factor": sim_time_s / wall_s if wall_s > 0 else None,
            "rates_hz": rates,
        }

    def interrupted(self, why: str) -> dict[str, Any]:
        """The summary of a session stopped by a signal: what the logs hold."""
        from tools.logs import last_truth_time_s

        for role, names in OWNED.items():
            for n in names:
                if (self.out / role / n).exists():
                    shutil.move(str(self.out / role / n), self.out / n)
        for role in ROLES:
            shutil.rmtree(self.out / role, ignore_errors=True)
        from firmware_sim.computers.truth_scoring import HALVES

        for name in HALVES:
            (self.out / name).unlink(missing_ok=True)  # scored only at the end
        summary = {"mode": self.mode, "topology": "per_computer", "seed": self.cfg.session.seed,
                   "ended": "interrupted", "interrupted_by": why, "incomplete": True,
                   "sim_time_s": last_truth_time_s(self.out / "truth.csv")}
        (self.out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        return summary

    def _merge_timing(self) -> dict[str, Any]:
        """timing.json: each process's timing_<role>.json merged (`merge_timing`), and
        timing_samples.npz likewise; the merged timing ({} when no process wrote one)."""
        from firmware_sim.timing_report import merge_timing

        parts = [self.out / f"timing_{r}.json" for r in ROLES]
        timings = [json.loads(p.read_text()) for p in parts if p.exists()]
        timing: dict[str, Any] = merge_timing(timings) if timings else {}
        if timing:
            (self.out / "timing.json").write_text(json.dumps(timing, indent=2) + "\n")
        for p in parts:
            p.unlink(missing_ok=True)
        self._merge_samples()
        return timing

    def _merge_samples(self) -> None:
        """timing_samples.npz: each process's timing_samples_<role>.npz in one file, each
        process's events apart (`firmware_sim.timing_report.process_samples`)."""
        import numpy as np

        from firmware_sim.timing_report import process_samples

        paths = {r: self.out / f"timing_samples_{r}.npz" for r in ROLES}
        parts = {}
        for role, p in paths.items():
            if p.exists():
                with np.load(p) as z:
                    parts[role] = {k: z[k] for k in z.files}
        if parts:
            np.savez_compressed(self.out / "timing_samples.npz", **process_samples(parts))
        for p in paths.values():
            p.unlink(missing_ok=True)


def run_per_computer(out: Path, config: str | None, overrides: list[str], gcs: str = "",
                     signing_key: str = "", timeout_s: float = 3600.0,
                     on_started: Callable[[dict[str, int]], None] | None = None,
                     mode: str = "lockstep", stop: Any = None) -> dict[str, Any]:
    """Run one per-computer lockstep session; the summary; SessionFailed naming the child.

    `on_started(pids)`: called once every computer has said hello (name → pid). `stop` (a
    `protocol.shutdown.StopRequest`): SIGINT/SIGTERM end the session where it is — the
    children are stopped, what their logs hold is kept (truth.csv is flushed every 100 ms of
    session time), the summary says ``"ended": "interrupted"``."""
    out.mkdir(parents=True, exist_ok=True)
    clear_session_dir(out)
    for role in ROLES:
        shutil.rmtree(out / role, ignore_errors=True)
    s = PerComputerSession(out, config, overrides, gcs, signing_key, timeout_s, mode)
    s.stop = stop
    try:
        s.start()
        if on_started is not None:
            on_started(s.pids())
        if mode == "lockstep":
            s.step_all()
        else:
            s.run_realtime()
        s.finish()
    except Interrupted as e:
        s.close()
        return s.interrupted(str(e))
    finally:
        s.close()
    return s.collect()

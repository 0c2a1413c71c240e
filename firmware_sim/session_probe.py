"""The session probe: what the flight is measured by — truth and logs — observing only.

The MCUs never see truth; this does, beside them, and changes nothing they do. It keeps:

- `truth.csv` (`TruthLog`, `truth_rate_hz`) and the hover figures of summary.json,
  accumulated row by row (bounded memory);
- `fixes.csv`: the position every fix gave MCU2 (what the paper's Fig. 8 plots);
- the errors against truth: MCU1's attitude estimate at each IMU sample it used
  (`attitude_errors`), each vision fix's position at its exposure (`vision_errors`) and, for
  a sighting, the body-frame measurement itself (`sighting_errors`);
- each fix's end-to-end path — exposure, frame at the ground PC, fix sent, delivered, loop
  start, PWM written (`end_to_end`, timing.json's stages);
- the simulator-truth port (HIL_STATE_QUATERNION at 50 Hz, never on the modem) when a sink
  is given, and the `log_flush` task that hands every log to the OS every 100 ms.

The vehicle's parts call its `on_*` hooks at the instants they observe; its own tasks
(`task_table`) only read the plant and write files.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from firmware_sim.csv_log import CsvLog
from firmware_sim.vehicle.dynamics import Aircraft
from firmware_sim.vehicle_config import VehicleConfig
from protocol import mavlink_mapping as mm
from protocol.frames import wrap_pi
from protocol.modem_traffic import VEHICLE_SYSID
from protocol.records import AttitudeEstimate, PositionMeasurement, TargetSighting
from protocol.scheduler import PRIO_LOG, TaskSpec
from protocol.stats import AxisErrors, FoldingFloats, FoldingRows, HoverAccumulator
from protocol.telemetry_records import VehicleTruth

TRUTH_COLUMNS = ["t_s", "x_m", "y_m", "z_m", "vx_m_s", "vy_m_s", "vz_m_s", "psi_rad",
                 "theta_rad", "phi_rad", "p_rad_s", "q_rad_s", "r_rad_s"] + [
                     f"pwm{i}_us" for i in range(1, 9)]
#: Every log file is flushed to the OS at least this often (session µs).
LOG_FLUSH_PERIOD_US = 100_000
TRUTH_PORT_PERIOD_US = 20_000
TRUTH_COMPID = 200  # the simulator-truth port's MAVLink component
KEPT = 1000  # exposures / arrivals kept waiting for their fix (the rest never came back)

Fix = PositionMeasurement | TargetSighting


def _end_to_end_series(rows: np.ndarray) -> list[np.ndarray]:
    """What folding keeps of end-to-end rows (exposure, arrival, sent, delivered, start,
    end): the 5 stage durations and the total, in µs (timing.json's stage order)."""
    return [*(rows[:, i + 1] - rows[:, i] for i in range(5)), rows[:, 5] - rows[:, 0]]


class TruthLog:
    """truth.csv writer plus the flight's running hover figures (bounded memory).

    The file is handed to the OS at least every 100 ms of session time (the `log_flush`
    task, and here by row time), so a killed process leaves every row but the last ≤ 100 ms
    (the last line may be cut short). The rows of one such interval are formatted each in
    one `%` operation (the floats' repr, the pulse widths' str: the same bytes as joining
    them one by one, in half the time) and written together at the flush. The hover figures
    of summary.json are accumulated row by row (`protocol.stats.HoverAccumulator`): a 1-hour
    flight keeps no per-row lists.
    """

    def __init__(self, path: Path | None, flush_every_us: int = 100_000,
                 hover: HoverAccumulator | None = None) -> None:
        self.log = CsvLog(path, TRUTH_COLUMNS)
        self.flush_every_us = flush_every_us
        self._last_flush = 0
        self.hover = hover
        self.rows = 0
        self._pending: list[str] = []  # formatted rows not yet written
        self._fmt: str | None = None

    def row(self, t_us: int, plant: Aircraft) -> None:
        psi, th, ph = plant.euler()
        self.rows += 1
        if self.hover is not None:
            self.hover.add(t_us / 1e6, plant.pos, th, ph)
        if self.log.f:
            vals = (t_us / 1e6, *plant.pos, *plant.vel, psi, th, ph, *plant.rates)
            pwm = plant.pwm
            if self._fmt is None:  # every value's repr(float(v)), then every str(pwm)
                self._fmt = ",".join(["%r"] * len(vals) + ["%s"] * len(pwm)) + "\n"
            self._pending.append(self._fmt % (*map(float, vals), *pwm))
            if t_us - self._last_flush >= self.flush_every_us:
                self.flush()
                self._last_flush = t_us

    def flush(self) -> None:
        """Hand the buffered rows to the OS (no fsync: a killed process loses nothing
        the OS has; see docs/durable_logs.md)."""
        if self._pending and self.log.f:
            self.log.f.write("".join(self._pending))
            self._pending.clear()
        self.log.flush()

    def close(self) -> None:
        self.flush()
        self.log.close()


class SessionProbe:
    """Truth, scoring and logs of one flight (see the module docstring)."""

    def __init__(self, cfg: VehicleConfig, plant: Aircraft, now_us: Callable[[], int],
                 out_dir: Path | None, target_centre_m: tuple[float, float, float],
                 truth_sink: Callable[[bytes], None] | None = None,
                 flush_others: Callable[[], None] = lambda: None) -> None:
        """`flush_others`: the other logs the `log_flush` task hands to the OS (the radio's
        modem.tlog)."""
        self.cfg = cfg
        self.plant = plant
        self.now_us = now_us
        self.position_source = cfg.session.position_source
        self.target_centre = np.asarray(target_centre_m, dtype=float)
        self.truth_sink = truth_sink
        self.mav_truth = mavlink2.MAVLink(None, VEHICLE_SYSID, TRUTH_COMPID)
        self._flush_others = flush_others
        s = cfg.session
        self.truth = TruthLog(out_dir / "truth.csv" if out_dir else None,
                              hover=HoverAccumulator(cfg.scenario.setpoint_m,
                                                     s.settle_window_s, s.settle_tolerance_m))
        self.fixes_csv = open(out_dir / "fixes.csv", "w", encoding="ascii") if out_dir \
            else None
        if self.fixes_csv:
            self.fixes_csv.write("exposure_s,received_s,x_m,y_m,z_m,source\n")
        self._fixes_flushed_us = 0
        # Bounded: the oldest entries fold into statistics (protocol.stats) in long sessions.
        self.vision_errors = FoldingFloats()  # m; percentiles to 0.1 % once folded
        self.sighting_errors = FoldingFloats()  # m, body frame (LANDING_TARGET fixes)
        self.attitude_errors = AxisErrors(("psi", "theta", "phi"))  # rad
        self._truth_at_imu: tuple[int, tuple[float, float, float]] | None = None
        self.truth_at_exposure: dict[int, tuple[tuple[float, float, float], np.ndarray]] = {}
        # Every exposure's true position, (t_us, x, y, z), when a process other than this
        # one scores the fixes (the per-computer topology's plant: MCU2 has the fixes).
        self.exposure_log: list[tuple[int, float, float, float]] | None = None
        # Likewise every IMU sample's (t_us, stamp, ψ, θ, φ) true attitude (the plant's) and
        # every estimate's (loop t_us, stamp, ψ, θ, φ) (MCU1's: firmware_sim/computers).
        self.imu_log: list[tuple[int, int, float, float, float]] | None = None
        self.estimate_log: list[tuple[int, int, float, float, float]] | None = None
        # End-to-end timing of each fix (timing.json).
        self.frame_arrival_us: dict[int, int] = {}
        self._fix_path: dict[int, tuple[int, int, int, int]] = {}
        self.end_to_end = FoldingRows(_end_to_end_series)

    def task_table(self) -> list[TaskSpec]:
        rows: list[TaskSpec] = []
        if self.truth_sink is not None:
            # Simulator-truth port for analysis tools: HIL_STATE_QUATERNION at 50 Hz — a
            # separate port, never the modem (the vehicle's controllers never see it).
            rows.append(TaskSpec("truth_port", self._truth_out, TRUTH_PORT_PERIOD_US,
                                 priority=PRIO_LOG, computer="simulator", record=False))
        # Rows are stamped with the plant's own time: on WallClock a late release still
        # labels the state with the instant it describes.
        rows.append(TaskSpec("truth_log", lambda t: self.truth.row(self.plant.t_us, self.plant),
                             int(round(1e6 / self.cfg.session.truth_rate_hz)),
                             priority=PRIO_LOG, computer="simulator", record=False))
        # Durable logs: every log file is handed to the OS at least every 100 ms of session
        # time, so a killed session leaves all but its last ≤ 100 ms (docs/durable_logs.md).
        # Not recorded, and it touches no flight state: the flight is the same without it.
        rows.append(TaskSpec("log_flush", lambda t: self.flush(), LOG_FLUSH_PERIOD_US,
                             phase_us=LOG_FLUSH_PERIOD_US, priority=PRIO_LOG,
                             computer="simulator", record=False))
        return rows

    # -- hooks: the instants the vehicle's parts observe -----------------------------------
    def on_imu_sample(self, t_us: int, plant: Aircraft) -> None:
        stamp, euler = self._truth_at_imu = (t_us & 0xFFFFFFFF, plant.euler())  # 32-bit
        if self.imu_log is not None:
            self.imu_log.append((t_us, stamp, *euler))

    def on_attitude_estimate(self, est: AttitudeEstimate | None) -> None:
        """MCU1's estimate after a loop, against the truth at its IMU sample's instant."""
        truth = self._truth_at_imu
        if est is not None and self.estimate_log is not None:
            self.estimate_log.append((self.now_us(), est.t_us, *est.euler_rad))
        if est is not None and truth is not None and est.t_us == truth[0]:
            self.attitude_errors.add([wrap_pi(e - t) for e, t in
                                      zip(est.euler_rad, truth[1], strict=True)])

    def on_exposure(self, t_us: int, plant: Aircraft) -> None:
        self.truth_at_exposure[t_us] = (tuple(plant.pos), np.array(plant.rotation()))
        if self.exposure_log is not None:
            self.exposure_log.append((t_us, *self.truth_at_exposure[t_us][0]))
        if len(self.truth_at_exposure) > KEPT:  # fixes that never came back
            del self.truth_at_exposure[min(self.truth_at_exposure)]

    def on_frame_arrival(self, exposure_us: int, t_us: int) -> None:
        self.frame_arrival_us[exposure_us] = t_us
        if len(self.frame_arrival_us) > KEPT:
            del self.frame_arrival_us[min(self.frame_arrival_us)]

    def on_fix_received(self, exposure_us: int, send_us: int, now_us: int) -> None:
        """A fix of a frame arrived at MCU2's radio (sent at `send_us`)."""
        arrival = self.frame_arrival_us.pop(exposure_us, None)
        if arrival is not None:
            self._fix_path[exposure_us] = (exposure_us, arrival, send_us, now_us)

    def on_fix_used(self, t_us: int, received: Fix, used: PositionMeasurement | None) -> None:
        """MCU2's lateral loop ran on `received` (session stamps) and flew on `used`."""
        if used is not None:
            self._log_fix(t_us, dataclasses.replace(used, exposure_us=received.exposure_us))
            self._score_fix(received, used)

    def on_loop_done(self, exposure_us: int, start_us: int, end_us: int) -> None:
        path = self._fix_path.pop(exposure_us, None)
        if path is not None:
            # exposure, frame at the ground PC, fix sent, fix delivered, loop start, PWM written
            self.end_to_end.append((*path, start_us, end_us))

    # -- what it keeps ---------------------------------------------------------------------
    def _log_fix(self, now_us: int, meas: PositionMeasurement) -> None:
        if self.fixes_csv:
            x, y, z = meas.position_m
            self.fixes_csv.write(f"{meas.exposure_us / 1e6!r},{now_us / 1e6!r},{x!r},{y!r},"
                                 f"{z!r},{meas.source}\n")
            if now_us - self._fixes_flushed_us >= 100_000:
                self.fixes_csv.flush()
                self._fixes_flushed_us = now_us

    def _score_fix(self, rec: Fix, used: PositionMeasurement) -> None:
        """Vision's error against truth at the exposure — for the summary only (the MCUs
        never see truth): of the position MCU2 flew on and, for a sighting, of the body-frame
        measurement itself (vision alone, without the attitude's share)."""
        truth = self.truth_at_exposure.pop(rec.exposure_us, None) \
            if self.position_source == "stereo" else None
        if truth is None:
            return
        pos, R = truth
        self.vision_errors.append(math.dist(used.position_m, pos))
        if isinstance(rec, TargetSighting):
            rel = self.target_centre - np.asarray(pos)
            body = R.T @ rel  # the centre in the true body frame
            self.sighting_errors.append(math.dist(rec.position_body_m, body.tolist()))

    def _truth_out(self, t_us: int) -> None:
        p = self.plant
        rec = VehicleTruth(t_us, tuple(p.pos), tuple(p.vel), tuple(p.q), tuple(p.rates),
                           tuple(p.specific_force))
        assert self.truth_sink is not None
        self.truth_sink(bytes(mm.truth_to_msg(rec).pack(self.mav_truth)))

    def flush(self) -> None:
        """Hand every log's buffered records to the OS (truth.csv, fixes.csv, the others)."""
        self.truth.flush()
        if self.fixes_csv:
            self.fixes_csv.flush()
        self._flush_others()

    def close(self) -> None:
        self.truth.close()
        if self.fixes_csv:
            self.fixes_csv.close()
            self.fixes_csv = None

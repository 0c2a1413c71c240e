"""`groundstation replay DIR`: the recorded stereo pairs through the vision pipeline again.

A session recorded with `sitl run --record-frames` holds the pairs the ground station received
(`DIR/frames/`, see `frame_record`), the calibration it used (`DIR/calibration.yaml`), the
fixes MCU2 received (`DIR/fixes.csv`) and the simulator's truth (`DIR/truth.csv`, written by
the vehicle). Replay runs every pair, in the order received, through a fresh
`VisionProcessor` — with the recorded attitude prior where the station used one — and compares

- with the station's own estimates (frames/index.csv): with the same calibration and inlier
  threshold the replay is **bit-identical** (max |replay − recorded| = 0), which is what makes
  a recording a regression test of the vision code;
- with what MCU2 received (float32, as the message carries it): for a recording of the default
  `vision.pose = "centroid"`, the LANDING_TARGET sightings in modem.tlog (target centre, body
  frame); for the 6-DoF options, the positions in fixes.csv;
- with truth interpolated linearly at each exposure stamp (truth.csv is 100 Hz) — for a
  sighting, the target centre in the true body frame, Rᵀ(c − ξ).

Truth is read here only to score the replay after the fact: the pipeline never sees it, as in
a live session. Different settings (`--inlier-threshold`, `--vertex-noise`, another
calibration) show what they would have changed. A recording of another rig (one camera looking
down, say: frames of one image) is read the same way, without a calibration; nothing in it is
located.
"""

from __future__ import annotations

import csv
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from groundstation.frame_record import Recording, RecordingError, load_recording
from groundstation.vision.calibration import CalibrationError, load_calibration
from groundstation.vision.stereo_pipeline import (
    DEFAULT_ATTITUDE_PRIOR_STD_DEG,
    resolve_inlier_threshold,
)
from groundstation.vision_processor import VisionProcessor
from protocol import mavlink_mapping as mm
from protocol.frames import euler_zyx_to_R
from protocol.target import TargetGeometry
from protocol.tlog import TlogReader

Vec3 = tuple[float, float, float]
REPLAY_COLUMNS = ["index", "exposure_us", "located", "reason", "x_m", "y_m", "z_m", "yaw_rad",
                  "recorded_x_m", "recorded_y_m", "recorded_z_m", "truth_x_m", "truth_y_m",
                  "truth_z_m", "err_x_m", "err_y_m", "err_z_m"]


@dataclass
class ReplayRow:
    """One pair: the replay's fix, the station's recorded one, MCU2's, and truth at exposure."""

    index: int
    exposure_us: int
    reason: str
    replay: Vec3 | None
    yaw_rad: float | None
    recorded: Vec3 | None
    received: Vec3 | None  # from fixes.csv (None: lost on the modem, or not located)
    truth: Vec3 | None  # None: exposure outside truth.csv's span, or no truth.csv


@dataclass
class ReplayReport:
    """The replay's figures (what the CLI prints) and its rows (what replay.csv holds)."""

    session_dir: Path
    calibration: Path | None  # None: not a stereo recording (nothing to locate)
    inlier_threshold_px: float
    recorded_threshold_px: float | None
    rows: list[ReplayRow] = field(default_factory=list)
    wall_s: float = 0.0
    # "centroid": the rows hold the target centre in the body frame (truth likewise).
    pose: str = "6dof"
    camera_ids: tuple[int, ...] = (0, 1)  # the cameras of each recorded frame

    @property
    def frames(self) -> int:
        return len(self.rows)

    def located(self, which: str = "replay") -> int:
        return sum(getattr(r, which) is not None for r in self.rows)

    def located_differently(self) -> int:
        """Pairs located by the replay but not by the station, or the other way round."""
        return sum((r.replay is None) != (r.recorded is None) for r in self.rows)

    def max_diff_m(self, which: str = "recorded") -> tuple[float, int]:
        """max |replay − recorded| (or − received, on float32 like the message) over the
        pairs both located, and how many those were; (nan, 0) if none."""
        diffs = []
        for r in self.rows:
            other = getattr(r, which)
            if r.replay is None or other is None:
                continue
            mine = np.array(r.replay)
            if which == "received":
                mine = mine.astype(np.float32).astype(np.float64)
            diffs.append(float(np.max(np.abs(mine - np.array(other)))))
        return (max(diffs), len(diffs)) if diffs else (math.nan, 0)

    def rms_error_m(self, which: str = "replay") -> tuple[float, float, float] | None:
        """RMS error against truth per axis (x, y, z) over the located pairs with truth."""
        e = [np.subtract(getattr(r, which), r.truth) for r in self.rows
             if getattr(r, which) is not None and r.truth is not None]
        if not e:
            return None
        rms = np.sqrt(np.mean(np.array(e) ** 2, axis=0))
        return float(rms[0]), float(rms[1]), float(rms[2])


Truth = tuple[np.ndarray, np.ndarray, np.ndarray]


def read_truth(path: Path) -> Truth | None:
    """truth.csv → (t_us int64, positions N×3 m, Euler (ψ, θ, φ) N×3 rad); None if absent."""
    if not path.is_file():
        return None
    try:
        with open(path, encoding="ascii", newline="") as f:
            rows = list(csv.DictReader(f))
        t = np.array([round(float(r["t_s"]) * 1e6) for r in rows], dtype=np.int64)
        pos = np.array([[float(r["x_m"]), float(r["y_m"]), float(r["z_m"])] for r in rows])
        eul = np.array([[float(r["psi_rad"]), float(r["theta_rad"]), float(r["phi_rad"])]
                        for r in rows])
    except (OSError, KeyError, TypeError, ValueError, UnicodeDecodeError) as exc:
        raise RecordingError(f"{path} unreadable: {exc}") from None
    return (t, pos, eul) if len(t) else None


def truth_at(truth: Truth, t_us: int) -> Vec3 | None:
    """Truth position interpolated linearly at `t_us`; None outside the recorded span."""
    t, pos, _ = truth
    if t_us < t[0] or t_us > t[-1]:
        return None
    x, y, z = (float(np.interp(t_us, t, pos[:, k])) for k in range(3))
    return x, y, z


def truth_sighting_at(truth: Truth, t_us: int, centre_m: Vec3) -> Vec3 | None:
    """The target centre in the true body frame at `t_us`, Rᵀ(c − ξ) (linear interpolation
    of position and Euler angles at 100 Hz: ≪ 0.1 mm between rows in a hover)."""
    t, _, eul = truth
    pos = truth_at(truth, t_us)
    if pos is None:
        return None
    psi = float(np.interp(t_us, t, np.unwrap(eul[:, 0])))
    theta, phi = (float(np.interp(t_us, t, eul[:, k])) for k in (1, 2))
    v = euler_zyx_to_R(psi, theta, phi).T @ (np.asarray(centre_m) - np.asarray(pos))
    return float(v[0]), float(v[1]), float(v[2])


def read_sightings(path: Path) -> dict[int, Vec3]:
    """modem.tlog → {exposure µs: body-frame target centre} of the LANDING_TARGET sightings
    MCU2 received (first copy; the tlog holds uplink frames at their arrival)."""
    out: dict[int, Vec3] = {}
    if not path.is_file():
        return out
    try:
        for _, msg in TlogReader(path):
            if msg.get_type() == "LANDING_TARGET":
                try:
                    sg = mm.msg_to_target_sighting(msg)
                except ValueError:
                    continue
                out.setdefault(sg.exposure_us, sg.position_body_m)
    except (OSError, ValueError) as exc:
        raise RecordingError(f"{path} unreadable: {exc}") from None
    return out


def read_fixes(path: Path) -> dict[int, Vec3]:
    """fixes.csv → {exposure µs: position} of the stereo fixes MCU2 received (first copy)."""
    out: dict[int, Vec3] = {}
    if not path.is_file():
        return out
    try:
        with open(path, encoding="ascii", newline="") as f:
            for r in csv.DictReader(f):
                if r.get("source", "stereo") != "stereo":
                    continue
                key = round(float(r["exposure_s"]) * 1e6)
                out.setdefault(key, (float(r["x_m"]), float(r["y_m"]), float(r["z_m"])))
    except (OSError, KeyError, TypeError, ValueError, UnicodeDecodeError) as exc:
        raise RecordingError(f"{path} unreadable: {exc}") from None
    return out


def find_recording(dir_: Path) -> tuple[Path, Recording]:
    """(session directory, recording) for DIR = a session directory or its frames/."""
    if not dir_.is_dir():
        raise RecordingError(f"{dir_}: no such directory")
    if (dir_ / "frames").is_dir():
        return dir_, load_recording(dir_ / "frames")
    if (dir_ / "index.csv").is_file():
        return dir_.parent, load_recording(dir_)
    raise RecordingError(f"{dir_} holds no frame recording (no frames/ directory; record one "
                         "with `sitl run --record-frames`)")


def replay_session(dir_: str | Path, calibration: str | Path | None = None,
                   inlier_threshold_px: float | None = None,
                   vertex_noise_px: float | None = None,
                   target: TargetGeometry | None = None) -> ReplayReport:
    """Replay DIR's recording; RecordingError on unusable input (names the file and why).

    The inlier threshold is, in this order: `inlier_threshold_px`, the one the chi-square rule
    gives for `vertex_noise_px`, the one the station recorded using.
    """
    session, rec = find_recording(Path(dir_))
    stereo = rec.camera_ids == (0, 1)
    calib_path: Path | None = Path(calibration) if calibration else session / "calibration.yaml"
    calib = None
    if stereo:
        assert calib_path is not None
        if not calib_path.is_file():
            raise RecordingError(f"calibration file not found: {calib_path} (give "
                                 "--calibration)")
        try:
            calib = load_calibration(calib_path)
        except CalibrationError as exc:
            raise RecordingError(str(exc)) from None
    else:
        calib_path = None
    recorded_tau = rec.meta.get("inlier_threshold_px")
    if inlier_threshold_px is None and vertex_noise_px is None and recorded_tau is not None:
        tau = float(recorded_tau)
    else:
        tau = resolve_inlier_threshold(inlier_threshold_px, vertex_noise_px)
    prior_std_deg = float(rec.meta.get("attitude_prior_std_deg",
                                       DEFAULT_ATTITUDE_PRIOR_STD_DEG))
    pose = str(rec.meta.get("pose", "6dof"))  # recordings before "pose" held 6-DoF fixes
    target = target or TargetGeometry()
    vision = VisionProcessor(calib, target, tau,
                             attitude_prior_std_rad=math.radians(prior_std_deg), pose=pose)
    truth = read_truth(session / "truth.csv")
    centroid = pose == "centroid"
    fixes = (read_sightings(session / "modem.tlog") if centroid
             else read_fixes(session / "fixes.csv"))
    report = ReplayReport(session, calib_path, tau,
                          None if recorded_tau is None else float(recorded_tau), pose=pose,
                          camera_ids=rec.camera_ids)
    t0 = time.perf_counter()
    for fr in rec.frames:
        images = rec.read_frame(fr)
        if calib is not None:
            w, h = calib.image_size
            if any((im.shape[1], im.shape[0]) != (w, h) for im in images):
                im = images[0] if (images[0].shape[1], images[0].shape[0]) != (w, h) \
                    else images[1]
                raise RecordingError(f"pair {fr.index} is {im.shape[1]}×{im.shape[0]} but "
                                     f"the calibration {calib_path} is for {w}×{h}")
        prior = None if fr.attitude_prior is None else euler_zyx_to_R(*fr.attitude_prior)
        res = vision.process_frame(fr.exposure_us, images, prior)
        if centroid:
            sg = res.sighting
            vec, yaw = (None if sg is None else sg.position_body_m), None
            true = None if truth is None else truth_sighting_at(truth, fr.exposure_us,
                                                                 target.centre_m)
        else:
            m = res.measurement
            vec, yaw = (None if m is None else m.position_m), (None if m is None else m.yaw_rad)
            true = None if truth is None else truth_at(truth, fr.exposure_us)
        report.rows.append(ReplayRow(fr.index, fr.exposure_us, res.reason, vec, yaw,
                                     fr.position_m, fixes.get(fr.exposure_us), true))
    report.wall_s = time.perf_counter() - t0
    return report


def _num(v: float | None) -> str:
    return "" if v is None else repr(float(v))


def write_replay_csv(report: ReplayReport, path: str | Path) -> None:
    """replay.csv: one row per pair (columns REPLAY_COLUMNS; empty where not located)."""
    none3: tuple[None, None, None] = (None, None, None)
    with open(path, "w", encoding="ascii", newline="") as f:
        w = csv.writer(f)
        w.writerow(REPLAY_COLUMNS)
        for r in report.rows:
            err = (tuple(a - b for a, b in zip(r.replay, r.truth, strict=True))
                   if r.replay is not None and r.truth is not None else none3)
            w.writerow([r.index, r.exposure_us, int(r.replay is not None), r.reason,
                        *map(_num, r.replay or none3), _num(r.yaw_rad),
                        *map(_num, r.recorded or none3), *map(_num, r.truth or none3),
                        *map(_num, err)])


def format_report(report: ReplayReport) -> str:
    """The replay's figures as a small text table."""
    def mm(v: tuple[float, float, float] | None) -> list[str]:
        return ["—"] * 3 if v is None else [f"{x * 1e3:.2f}" for x in v]

    same = report.recorded_threshold_px is not None and \
        report.inlier_threshold_px == report.recorded_threshold_px
    if report.calibration is None:
        n = len(report.camera_ids)
        return (f"replay of {report.session_dir}: {report.frames} frames of {n} image(s) "
                f"(cameras {', '.join(map(str, report.camera_ids))}), read in "
                f"{report.wall_s:.2f} s; not a stereo pair: none located "
                f"({report.located('recorded')} by the station)")
    lines = [f"replay of {report.session_dir}: calibration {report.calibration}, inlier "
             f"threshold {report.inlier_threshold_px:.4g} px"
             + (" (as recorded)" if same else
                f" (recorded: {report.recorded_threshold_px:.4g} px)"
                if report.recorded_threshold_px is not None else ""),
             f"{'':<18}{'frames':>8}{'located':>9}{'rms x mm':>10}{'rms y mm':>10}"
             f"{'rms z mm':>10}   (error vs truth at exposure"
             + (", target centre in the body frame)" if report.pose == "centroid" else ")")]
    for label, which in (("station (recorded)", "recorded"), ("replay", "replay")):
        lines.append(f"{label:<18}{report.frames:>8}{report.located(which):>9}"
                     + "".join(f"{s:>10}" for s in mm(report.rms_error_m(which))))
    d, n = report.max_diff_m("recorded")
    lines.append(f"max |replay − recorded| = {'—' if n == 0 else f'{d:.3g} m'} over {n} fixes; "
                 f"{report.located_differently()} pairs located differently")
    d, n = report.max_diff_m("received")
    if n:
        where = ("modem.tlog's LANDING_TARGET" if report.pose == "centroid" else "fixes.csv")
        lines.append(f"max |replay − {where}| = {d:.3g} m over the {n} fixes MCU2 received "
                     "(float32, as sent)")
    rate = report.frames / report.wall_s if report.wall_s > 0 else math.inf
    lines.append(f"replayed {report.frames} pairs in {report.wall_s:.2f} s ({rate:.0f} pairs/s)")
    return "\n".join(lines)

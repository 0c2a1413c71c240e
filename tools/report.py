"""`sitl report DIR [--plots]`: a session's figures as tables, and its timing as pictures.

Reads `summary.json` and `timing.json` (and `timing_samples.npz` for the histograms);
`--plots` writes PNGs next to them with matplotlib: release-error histograms per task,
latency histograms per link, the end-to-end latency decomposition, and the flight in the
manner of the paper's Figs. 7–10 (`tools/flight_plots.py`).
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

from firmware_sim.timing_report import STAGES
from tools.hover_figures import hover_note

PIPED_WIDTH = 200  # columns of the tables when the output is not a terminal


def _f(v: float | None, fmt: str = ".3f") -> str:
    return "—" if v is None else format(v, fmt)


class ReportError(ValueError):
    """The directory is not a session directory."""


def load(dir_: Path) -> tuple[dict, dict]:
    try:
        summary = json.loads((dir_ / "summary.json").read_text())
        timing = json.loads((dir_ / "timing.json").read_text())
    except FileNotFoundError as e:
        raise ReportError(f"{dir_} is not a session directory ({Path(e.filename).name} "
                          "missing)") from None
    except ValueError as e:
        raise ReportError(f"{dir_}: unreadable JSON ({e})") from None
    return summary, timing


def _ended(summary: dict) -> str:
    ended = summary.get("ended", "completed")
    if ended == "completed":
        return ""
    how = summary.get("interrupted_by")
    return f" · ENDED {ended.upper()}" + (f" ({how})" if how else "")


def tracking_tables(summary: dict) -> list[Table]:
    """The first tables of a session that follows a target (seed 002's quadrotor)."""
    tr, ekf = summary["tracking"], summary["ekf"]
    tgt = summary["target"]
    t0 = Table(title=f"session {summary['mode']} · seed {summary['seed']} · "
               f"{summary['sim_time_s']:.1f} s · {summary['airframe']} over a "
               f"{tgt['path']} target at {tgt['speed_m_s']:g} m/s · {summary['estimator']}"
               + _ended(summary),
               caption=f"on truth, after {tr['converged_after_s']:g} s ({tr['samples']} rows)")
    for c in ("rms horiz. cm", "p99 cm", "max cm", "rms vert. cm", "max (whole) cm",
              "real-time ×"):
        t0.add_column(c, justify="right")
    cm = [None if v is None or v != v else v * 100 for v in (
        tr["rms_horizontal_m"], tr["p99_horizontal_m"], tr["max_horizontal_m_after"],
        tr["rms_vertical_m"], tr["max_horizontal_m"])]
    t0.add_row(*(_f(v, ".1f") for v in cm), _f(summary["real_time_factor"], ".1f"))
    t1 = Table(title="EKF consistency (NEES on truth after convergence; NIS of every update)")
    for c in ("ANEES (9)", "NIS altimeter (1)", "NIS pixels (2)", "NIS heading (1)",
              "updates alt/pix/head"):
        t1.add_column(c, justify="right")
    nis, n = ekf["nis_mean"], ekf["updates"]
    anees = ekf["anees"]
    t1.add_row(_f(None if anees != anees else anees, ".2f"),
               *(_f(nis[k], ".2f") for k in ("altimeter", "pixels", "heading")),
               f"{n['altimeter']}/{n['pixels']}/{n['heading']}")
    return [t0, t1]


def landing_tables(summary: dict) -> list[Table]:
    """The first table of a landing session (seed 003): its outcome and touchdown."""
    L, v = summary["landing"], summary.get("vision") or {}
    td = L["touchdown"] or {}
    t0 = Table(title=f"session {summary['mode']} · seed {summary['seed']} · "
               f"{summary['sim_time_s']:.1f} s · landing from {L['start_offset_m']} m · "
               f"{L['noise_px']:g} px · {L['outcome']}" + _ended(summary),
               caption="touchdown: first ground contact, pad frame; error = horizontal "
                       "distance from the pad centre")
    for c in ("touchdown s", "error cm", "vertical m/s", "horizontal m/s", "frames",
              "fixes sent", "fixes used", "pad not found", "real-time ×"):
        t0.add_column(c, justify="right")
    err = td.get("position_error_m")
    t0.add_row(_f(td.get("t_s"), ".2f"), _f(None if err is None else err * 100, ".1f"),
               _f(td.get("vertical_speed_m_s"), ".3f"), _f(td.get("horizontal_speed_m_s"),
                                                           ".3f"),
               str(v.get("frames")), str(v.get("fixes")), str(L["filter_fixes"]),
               str(v.get("not_found")), _f(summary["real_time_factor"], ".1f"))
    return [t0]


def ozawa_tables(summary: dict) -> list[Table]:
    """The first table of a seed-001 session: the case's outcome (firmware_sim.ozawa_outcomes)."""
    o, f, case = summary["outcome"], summary["flight"], summary["case"]
    flown = "flew to the end" if f["ended"] == "completed" \
        else f"FLIGHT ENDED at {f['ended_at_s']:.3f} s: {f['ended']}"
    t0 = Table(title=f"session {summary['mode']} · seed {summary['seed']} · "
               f"{summary['sim_time_s']:.1f} s · seed 001 {case['name']} · {flown}"
               + _ended(summary),
               caption=f"on the 1 ms log; tail from {o.get('t_tail_s', 0):.1f} s; converged = "
               "|p − p*| < 1 cm and |θ3 − θ3*| < 0.5° for good")
    for c in ("converged s", "xy 1 cm s", "overshoot mm", "residual mm", "residual °",
              "vibration σ mm", "max tilt °", "real-time ×"):
        t0.add_column(c, justify="right")
    if o.get("t_end_s") is not None:
        t0.add_row("never" if o["convergence_s"] is None else _f(o["convergence_s"], ".2f"),
                   "never" if o["horizontal_settling_s"] is None
                   else _f(o["horizontal_settling_s"], ".2f"),
                   _f(o["overshoot_mm"], ".0f"), _f(o["residual_mm"], ".2f"),
                   _f(o["residual_deg"], ".3f"), _f(o["vibration_mm"], ".2f"),
                   _f(o["max_tilt_deg"], ".1f"), _f(summary["real_time_factor"], ".1f"))
    return [t0]


def tables(summary: dict, timing: dict) -> list[Table]:
    """The report as rich tables (any mode's session directory, also an interrupted one)."""
    if "tracking" in summary:
        return [*tracking_tables(summary), *timing_tables(summary, timing)]
    if "landing" in summary:
        return [*landing_tables(summary), *timing_tables(summary, timing)]
    if "outcome" in summary:
        return [*ozawa_tables(summary), *timing_tables(summary, timing)]
    h = summary["hover"]
    t0 = Table(title=f"session {summary['mode']} · seed {summary['seed']} · "
               f"{summary['sim_time_s']:.1f} s · {summary['position_source']}"
               + _ended(summary), caption=hover_note(h) or None)
    for c in ("rms_xy mm", "rms_z mm", "max tilt °", "settle s", "real-time ×"):
        t0.add_column(c, justify="right")
    t0.add_row(_f(h["rms_xy_m"] * 1e3, ".1f"), _f(h["rms_z_m"] * 1e3, ".1f"),
               _f(h["max_tilt_deg"], ".2f"),
               "never" if h["settle_time_s"] is None else _f(h["settle_time_s"], ".2f"),
               _f(summary["real_time_factor"], ".1f"))
    out = [t0]
    att = summary.get("attitude_error_deg")
    if att:  # sessions written before issue 11 have none
        ta = Table(title="MCU1's attitude estimate − truth (°, at each IMU sample it used)")
        for c in ("", "ψ rms", "ψ max", "θ rms", "θ max", "φ rms", "φ max"):
            ta.add_column(c, justify="right")
        ta.add_row("error", *(_f(att[a][k], ".3f") for a in ("psi", "theta", "phi")
                              for k in ("rms", "max")))
        out.append(ta)
    return [*out, *timing_tables(summary, timing)]


def timing_tables(summary: dict, timing: dict) -> list[Table]:
    """Tasks, links, the end-to-end path, the modem's queues and the computers' clocks."""
    t1 = Table(title=f"tasks ({timing['clock']} clock)")
    for c in ("task", "computer", "period µs", "rate Hz", "rate err ppm", "rel.err p50 µs",
              "p99 µs", "max µs", "exec mean µs", "exec p99 µs", "overruns", "missed"):
        t1.add_column(c, justify="right" if c not in ("task", "computer") else "left")
    for name, t in timing["tasks"].items():
        r = t["release_error_us"]
        e = t["execution_us"]
        t1.add_row(name, t["computer"], str(t["nominal_period_us"]),
                   _f(t["achieved_rate_hz"], ".4f"), _f(t["rate_error_ppm"], ".1f"),
                   _f(r["p50"], ".0f"), _f(r["p99"], ".0f"), _f(r["max"], ".0f"),
                   _f(e["mean"], ".1f"), _f(e["p99"], ".1f"), str(t["overruns"]),
                   str(t["missed"]))
    t2 = Table(title="links")
    for c in ("link", "messages", "bytes", "lost", "dups", "lat mean ms", "p50", "p99", "max"):
        t2.add_column(c, justify="right" if c != "link" else "left")
    for name, lk in timing["links"].items():
        lat = lk["latency_ms"]
        t2.add_row(name, str(lk["messages"]), str(lk["bytes"]), str(lk["lost"]),
                   str(lk["duplicates"]), _f(lat["mean"]), _f(lat["p50"]), _f(lat["p99"]),
                   _f(lat["max"]))
    e2e = timing["end_to_end_ms"]
    t3 = Table(title=f"end-to-end: {e2e.get('path', 'camera exposure → PWM on M5–M8')} (ms)")
    for c in ("stage", "n", "mean", "p50", "p99", "max"):
        t3.add_column(c, justify="right" if c != "stage" else "left")
    for name in e2e["stages"] if "path" in e2e else STAGES:
        d = e2e["stages"].get(name)
        if d:
            t3.add_row(name, str(d["n"]), _f(d["mean"]), _f(d["p50"]), _f(d["p99"]),
                       _f(d["max"]))
    d = e2e["total"]
    t3.add_row("[bold]total[/bold]", str(d["n"]), _f(d["mean"]), _f(d["p50"]), _f(d["p99"]),
               _f(d["max"]))
    t5 = modem_table(summary.get("modem") or timing.get("modem"))
    return [t1, t2, t3] + ([t5] if t5 is not None else []) + \
        ([clocks_table(timing["computers"])] if timing["computers"] else [])


def clocks_table(computers: dict) -> Table:
    """The computers' clocks: the MCUs' configured offset and drift against what their task
    rates show; the ground PC's clock and, in realtime, the offset TIMESYNC measured."""
    t = Table(title="computers' clocks")
    for c in ("computer", "clock", "offset µs", "drift ppm (configured)",
              "drift ppm (measured)", "TIMESYNC offset µs", "TIMESYNC error µs"):
        t.add_column(c, justify="right" if c not in ("computer", "clock") else "left")
    for name, c in computers.items():
        ts = c.get("timesync") or {}
        offset = c.get("configured_offset_us", c.get("true_offset_us"))
        t.add_row(name, c.get("clock", "session view"),
                  "—" if offset is None else _f(float(offset), ".0f"),
                  _f(c.get("configured_drift_ppm"), ".1f"),
                  _f(c.get("measured_drift_ppm"), ".1f"),
                  _f(ts.get("offset_us_median"), ".0f"),
                  _f(c.get("timesync_error_us"), ".0f"))
    return t


def modem_table(modem: dict | None) -> Table | None:
    """The modem's transmit queues per class (summary.json ``modem``), None if absent."""
    if not modem or not (modem.get("up") or modem.get("down")):
        return None  # (a landing's station and vehicle have no transmit queues)
    plan = modem.get("telemetry_plan") or {}
    cap = plan.get("capacity_Bps")
    cap_txt = f"{cap:.0f} bytes/s each way" if cap else "speed not modelled"
    load = plan.get("telemetry_load")
    t = Table(title=f"modem queues ({cap_txt}; telemetry ≤ "
              f"{_f(plan.get('telemetry_Bps_worst_case'), '.0f')} bytes/s"
              + (f" = {load * 100:.0f} %" if load is not None else "") + ")")
    for c in ("queue", "offered", "sent", "dropped", "left", "wait p50 ms", "p99 ms"):
        t.add_column(c, justify="left" if c in ("queue", "dropped") else "right")
    for direction in ("up", "down"):
        rep = modem.get(direction)
        if not rep:
            continue
        for name, c in rep["classes"].items():
            dropped = c["dropped"]
            d = c["queue_delay_ms"]
            why = ", ".join(f"{k} {v}" for k, v in dropped.items() if v)
            t.add_row(f"{direction} {name}", f"{c['offered']} · {c['offered_bytes']} B",
                      f"{c['sent']} · {c['sent_bytes']} B",
                      f"{sum(dropped.values())}" + (f" ({why})" if why else ""),
                      str(c["queued_at_end"]), _f(d["p50"], ".1f"), _f(d["p99"], ".1f"))
    return t


def plots(dir_: Path) -> list[Path]:
    """Write the timing histograms as PNGs; return their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = dir_ / "timing_samples.npz"
    if not path.exists():
        raise ReportError(f"{path.name} missing: run the session again to record samples")
    s = np.load(path)
    written = []
    rel = sorted(k for k in s.files if k.startswith("release_error_us/"))
    if rel:
        fig, axes = plt.subplots(len(rel), 1, figsize=(7, 1.8 * len(rel)), squeeze=False)
        for ax, k in zip(axes[:, 0], rel, strict=True):
            ax.hist(s[k], bins=50)
            ax.set_title(k.split("/", 1)[1], fontsize=9)
            ax.set_xlabel("release error: start − deadline (µs, signed)")
            ax.set_ylabel("releases")
        fig.tight_layout()
        written.append(dir_ / "release_error.png")
        fig.savefig(written[-1], dpi=100)
        plt.close(fig)
    lat = sorted(k for k in s.files if k.startswith("latency_us/") and len(s[k]))
    if lat:
        fig, axes = plt.subplots(len(lat), 1, figsize=(7, 1.8 * len(lat)), squeeze=False)
        for ax, k in zip(axes[:, 0], lat, strict=True):
            ax.hist(s[k] / 1000.0, bins=50)
            ax.set_title(k.split("/", 1)[1], fontsize=9)
            ax.set_xlabel("latency (ms)")
            ax.set_ylabel("messages")
        fig.tight_layout()
        written.append(dir_ / "link_latency.png")
        fig.savefig(written[-1], dpi=100)
        plt.close(fig)
    if "end_to_end_us/stages" in s.files:
        st = s["end_to_end_us/stages"] / 1000.0
        names = [str(n) for n in s["end_to_end_us/stage_names"]] \
            if "end_to_end_us/stage_names" in s.files else list(STAGES)
        fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4))
        left = 0.0
        for i, name in enumerate(names):
            m = float(st[:, i].mean())
            a1.barh([0], [m], left=left, label=f"{name} {m:.1f} ms")
            left += m
        a1.set_yticks([])
        a1.set_xlabel("mean latency (ms)")
        a1.set_title("exposure → motor commands, mean per stage")
        a1.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=2)
        a2.hist(s["end_to_end_us/total"] / 1000.0, bins=50)
        a2.set_xlabel("exposure → motor commands (ms)" if names != list(STAGES)
                      else "exposure → PWM on M5–M8 (ms)")
        a2.set_ylabel("fixes")
        a2.set_title("end-to-end latency")
        fig.tight_layout()
        written.append(dir_ / "latency_decomposition.png")
        fig.savefig(written[-1], dpi=100, bbox_inches="tight")  # keep the legend below
        plt.close(fig)
    return written


def partial_tables(info: dict) -> list[Table]:
    """What an unfinished (killed) session left, as rich tables (see tools/logs.py)."""
    t0 = Table(title="INCOMPLETE session: no complete summary.json (it did not end cleanly)",
               caption=f"{info['dir']}: what its logs hold")
    for c in ("log", "records", "covers", "note"):
        t0.add_column(c)
    tr = info.get("truth")
    if tr:
        t0.add_row("truth.csv", str(tr["rows"]),
                   f"{_f(tr['first_s'], '.2f')} – {_f(tr['last_s'], '.2f')} s",
                   f"{tr['cut_lines']} cut line(s) dropped" if tr["cut_lines"] else "")
    fx = info.get("fixes")
    if fx:
        t0.add_row("fixes.csv", str(fx["rows"]), f"to {_f(fx['last_received_s'], '.2f')} s", "")
    tl = info.get("modem_tlog")
    if tl:
        t0.add_row("modem.tlog", str(tl["records"]), f"to {_f(tl['last_stamp_s'], '.2f')} s",
                   f"{tl['bad_frames']} bad frame(s), {tl['unread_bytes']} byte(s) of a cut "
                   "last record" if tl["bad_frames"] or tl["unread_bytes"] else "")
    out = [t0]
    h = info.get("hover")
    if h:
        t1 = Table(title="hover so far (on truth)")
        for c in ("rms_xy mm", "rms_z mm", "max tilt °", "settle s"):
            t1.add_column(c, justify="right")
        t1.add_row(_f(h["rms_xy_m"] * 1e3, ".1f"), _f(h["rms_z_m"] * 1e3, ".1f"),
                   _f(h["max_tilt_deg"], ".2f"), _f(h["settle_time_s"], ".2f"))
        out.append(t1)
    if tl and tl["messages"]:
        t2 = Table(title="modem.tlog messages")
        t2.add_column("message")
        t2.add_column("count", justify="right")
        for k, v in tl["messages"].items():
            t2.add_row(k, str(v))
        out.append(t2)
    return out


def wide_console() -> Console:
    """A console for tables: the terminal's width, but never rich's 80 columns when piped
    into a file or another program (the task table is ~150 wide); COLUMNS still wins."""
    piped = not sys.stdout.isatty() and "COLUMNS" not in os.environ
    return Console(width=PIPED_WIDTH if piped else None)


def _unfinished(dir_: Path) -> bool:
    """No summary.json (killed), or only the supervisor's stub of one, but a truth.csv."""
    if not (dir_ / "truth.csv").exists():
        return False
    try:
        return "rates_hz" not in json.loads((dir_ / "summary.json").read_text())
    except (FileNotFoundError, ValueError):
        return True


def report(dir_: Path, with_plots: bool, console: Console | None = None) -> list[Path]:
    con = console or wide_console()
    if _unfinished(dir_):
        # A killed session (or one stopped before the vehicle wrote its summary): report
        # what its (durable) logs hold instead of failing.
        from tools.landing_plots import is_landing_truth, landing_plot, partial_landing_table

        if is_landing_truth(dir_ / "truth.csv"):  # seed 003's landing: no hover to score
            con.print(partial_landing_table(dir_))
            paths = [landing_plot(dir_)] if with_plots else []
            for p in paths:
                con.print(f"wrote {p}")
            return paths
        from tools.config import load_config
        from tools.logs import partial_report

        sc = load_config()
        for t in partial_tables(partial_report(dir_, sc.scenario.setpoint_m,
                                               sc.session.settle_window_s,
                                               sc.session.settle_tolerance_m)):
            con.print(t)
        if with_plots:
            from firmware_sim.ozawa_session_probe import is_ozawa_truth
            from tools.flight_plots import flight_plots
            from tools.quadrotor_plots import is_tracking_truth, quadrotor_plots

            if is_ozawa_truth(dir_ / "truth.csv"):
                con.print("no plots: a seed-001 session's panels need its case, which "
                          "summary.json holds")
                return []
            paths = quadrotor_plots(dir_, sc.quadrotor.converged_after_s) \
                if is_tracking_truth(dir_ / "truth.csv") \
                else flight_plots(dir_, sc.scenario.setpoint_m)
            for p in paths:
                con.print(f"wrote {p}")
            return paths
        return []
    summary, timing = load(dir_)
    for t in tables(summary, timing):
        con.print(t)
    if with_plots:
        from tools.flight_plots import flight_plots
        from tools.quadrotor_plots import quadrotor_plots

        if "landing" in summary:
            from tools.landing_plots import landing_plot

            flight = [landing_plot(dir_)]
        elif "outcome" in summary:
            from tools.ozawa_figures import session_plots

            flight = session_plots(dir_, summary)
        elif "tracking" in summary:
            flight = quadrotor_plots(dir_, summary["tracking"]["converged_after_s"])
        else:
            flight = flight_plots(dir_, tuple(summary["setpoint_m"]))
        paths = plots(dir_) + flight
        for p in paths:
            con.print(f"wrote {p}")
        return paths
    return []

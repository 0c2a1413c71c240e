"""On `SimClock` the emulator's timing is exact, not approximately right.

Every periodic release happens at exactly phase + k·period of its computer's clock, every
modem message is delivered exactly at the time the link model says (serialisation at the baud
rate, FIFO behind earlier bytes, propagation, jitter), and the end-to-end latency of every
position fix is exactly the sum of its stages — for the stereo path, exactly video
serialisation + video propagation + modelled vision processing + modem serialisation + modem
propagation.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from protocol.clock import ClockView, SimClock
from protocol.link import Link, _stable_seed
from protocol.scheduler import PRIO_DELIVERY, PRIO_SENSOR, Scheduler
from tools.config import load_config
from tools.session import InProcessSession

IDEAL_S = 120
STEREO_S = 6
HOUR_US = 3_600_000_000
# The modem of the ideal-sensor session carries jitter (it is the downlink only: the flight
# does not depend on it), so that its deliveries can be checked against an independent replay.
MODEM_JITTER = ["modem.jitter=\"lognormal\"", "modem.jitter_mean_us=3000.0",
                "modem.jitter_std_us=2000.0"]


def ceil_div(a: int, b: int) -> int:
    return -(-a // b)


def serialisation_us(nbytes: int, bits_per_byte: float, baud: float) -> int:
    """ceil(bytes · bits / baud) in µs, in exact integer arithmetic."""
    assert float(bits_per_byte).is_integer() and float(baud).is_integer()
    return ceil_div(nbytes * int(bits_per_byte) * 1_000_000, int(baud))


def local_us(view: ClockView, s: np.ndarray) -> np.ndarray:
    """The documented mapping local = offset + s + floor(s · drift / 10⁶) (integer ppm)."""
    assert float(view.drift_ppm).is_integer()
    return view.offset_us + s + (s * int(view.drift_ppm)) // 1_000_000


def assert_releases_exact(task, planned_all: np.ndarray | None = None) -> int:
    """Every release of a periodic task at the first session µs its clock reaches
    phase + k·period (k = 0, 1, 2, … without a gap); start == end == planned. Returns n.

    A long run folds its oldest records into statistics (bounded memory): the raw tail is
    checked as above, the folded releases by their exact release-error histogram (all 0), and
    `planned_all` (every release time, seen by the task itself) against the deadlines."""
    rec = task.records
    planned = np.frombuffer(rec.planned, dtype=np.int64)
    start = np.frombuffer(rec.start, dtype=np.int64)
    end = np.frombuffer(rec.end, dtype=np.int64)
    n = len(rec)
    assert n > 0
    np.testing.assert_array_equal(start, planned, err_msg=task.name)
    np.testing.assert_array_equal(end, planned, err_msg=task.name)
    if rec.folded is not None:
        assert rec.folded.error_us.values.tolist() == [0], task.name
    if planned_all is not None:
        assert len(planned_all) == n, task.name
        np.testing.assert_array_equal(planned_all[n - len(planned):], planned, task.name)
        planned = planned_all
    k = np.arange(n - len(planned), n, dtype=np.int64)
    deadline = task.phase_us + k * task.period_us
    view = task.view
    if view.drift_ppm == 0.0:
        np.testing.assert_array_equal(planned, deadline - view.offset_us, err_msg=task.name)
    else:
        # The first session µs at which the drifting clock reads the deadline.
        assert np.all(local_us(view, planned) >= deadline), task.name
        assert np.all(local_us(view, planned - 1) < deadline), task.name
    assert task.overruns == 0 and task.missed == 0, task.name
    return n


@pytest.fixture(scope="module")
def ideal(tmp_path_factory) -> InProcessSession:
    out = tmp_path_factory.mktemp("ideal")
    s = InProcessSession(load_config(overrides=[
        "session.position_source=\"ideal\"", f"session.duration_s={IDEAL_S}", "session.seed=7",
        *MODEM_JITTER]), out)
    s.run()
    return s


@pytest.fixture(scope="module")
def stereo(tmp_path_factory) -> InProcessSession:
    out = tmp_path_factory.mktemp("stereo")
    s = InProcessSession(load_config(overrides=[
        f"session.duration_s={STEREO_S}", "session.seed=7", "modem.jitter=\"none\"",
        "modem.loss=\"none\"", "video_link.jitter=\"none\"", "video_link.loss=\"none\""]), out)
    s.run()
    return s


# -- releases -------------------------------------------------------------------------------
def test_every_periodic_release_of_a_long_session_is_at_phase_plus_k_period(ideal) -> None:
    cfg = ideal.cfg
    counts = {}
    for name, task in ideal.sched.tasks.items():
        if task.period_us is None or task.records is None:
            continue
        counts[name] = assert_releases_exact(task)
    # Every task ran for the whole session: the count is the number of deadlines in it.
    dur = IDEAL_S * 1_000_000
    expect = {"physics": dur // 1000,  # phase = one step: 1000 µs … dur
              "imu": (dur - cfg.imu.phase_us) // cfg.imu.period_us + 1,
              "attitude_loop": (dur - cfg.mcu1.loop_phase_us) // 20_000 + 1,
              "position_source": (dur - cfg.ideal_sensor.phase_us) // 55_000 + 1,
              "telemetry": (dur - 50_000) // 100_000 + 1}
    assert counts == expect
    print(f"\n{IDEAL_S} s ideal-sensor session: releases {counts}, all at phase + k·period")


def test_triggered_lateral_loop_starts_exactly_at_each_fix_delivery(ideal) -> None:
    rec = ideal.sched.tasks["lateral_loop"].records
    planned = np.frombuffer(rec.planned, dtype=np.int64)
    np.testing.assert_array_equal(np.frombuffer(rec.start, dtype=np.int64), planned)
    deliveries = np.array([r.deliver_us for r in ideal.links["position_source"].records],
                          dtype=np.int64)
    np.testing.assert_array_equal(planned, deliveries)
    # The ideal sensor's fixed latency, exactly.
    sent = np.array([r.send_us for r in ideal.links["position_source"].records])
    assert set(planned - sent) == {ideal.cfg.ideal_sensor.latency_us}


def test_scheduler_alone_for_one_hour_releases_at_exact_deadlines() -> None:
    """An hour of a task table with offset and drifting computers: not one µs of slip."""
    sched = Scheduler(SimClock())
    hits: dict[str, list[int]] = {}

    def task(name: str):
        hits[name] = []
        return lambda t: hits[name].append(t)

    sched.add_periodic("imu", 20_000, task("imu"), priority=PRIO_SENSOR)
    sched.add_periodic("mcu1", 20_000, task("mcu1"), phase_us=3_000,
                       view=ClockView(0, 100.0))
    sched.add_periodic("camera", 55_000, task("camera"), priority=PRIO_SENSOR)
    sched.add_periodic("mcu2", 100_000, task("mcu2"), phase_us=50_000,
                       view=ClockView(1_234, -50.0))
    sched.add_periodic("odd", 27_919, task("odd"), phase_us=13, view=ClockView(-500, 37.0))
    # One-shot events at awkward times run exactly then.
    shots: list[tuple[int, int]] = []
    rng = np.random.default_rng(3)
    for t in sorted(int(x) for x in rng.integers(1, HOUR_US, 500)):
        sched.at(t, lambda t=t: shots.append((t, sched.clock.now_us())),
                 priority=PRIO_DELIVERY)
    sched.run_until(HOUR_US)
    assert sched.clock.now_us() == HOUR_US
    # The callable got the release time (assert_releases_exact checks it against the tail
    # of the records and every one against its deadline).
    n = {name: assert_releases_exact(t, np.array(hits[name], dtype=np.int64))
         for name, t in sched.tasks.items()}
    assert all(t == now for t, now in shots) and len(shots) == 500
    # Each task ran to the end of the hour at its own computer's rate: its release count is
    # the number of its local deadlines in the hour (a drifting clock has more or fewer).
    for name, task in sched.tasks.items():
        last_local = int(local_us(task.view, np.int64(HOUR_US)))
        assert n[name] == (last_local - task.phase_us) // task.period_us + 1, name
    assert n["imu"] == 180_001
    assert n["mcu1"] == 180_018  # +100 ppm: 18 more 20-ms ticks in an hour than the IMU
    assert n["mcu2"] == 35_998  # −50 ppm (and a 1.234 ms boot offset): 2 fewer 100-ms ticks
    print(f"\n1 h scheduler run: releases {n}")


# -- links ----------------------------------------------------------------------------------
def check_fifo_link(link: Link, replay_jitter: bool) -> int:
    """Every Delivery of `link`: FIFO serialisation at the baud rate, then propagation (+ the
    jitter the link's own seeded stream draws, replayed independently). Returns the count."""
    c = link.config
    assert c.loss == "none" and c.duplicate_probability == 0 and c.reorder_probability == 0
    recs = link.records
    assert recs
    if replay_jitter:
        assert c.jitter == "lognormal"
        rng = np.random.default_rng(_stable_seed(7, link.name))
        sigma = math.sqrt(math.log(1 + (c.jitter_std_us / c.jitter_mean_us) ** 2))
        mu = math.log(c.jitter_mean_us) - sigma**2 / 2
    else:
        assert c.jitter == "none"
    busy = 0
    last = 0
    for r in recs:
        assert r.tx_start_us == max(r.send_us, busy)
        assert r.tx_end_us - r.tx_start_us == serialisation_us(
            r.nbytes + c.overhead_bytes, c.bits_per_byte, c.baud)
        busy = r.tx_end_us
        expect = r.tx_end_us + c.propagation_us
        if replay_jitter:
            expect += int(round(float(rng.lognormal(mu, sigma))))
            expect = max(expect, last)  # in_order: jitter never reorders
        assert r.deliver_us == expect, r
        last = r.deliver_us
    return len(recs)


def test_modem_downlink_delivers_each_message_at_its_modelled_time_with_jitter(ideal) -> None:
    down = ideal.links["modem_down"]
    n = check_fifo_link(down, replay_jitter=True)
    # Telemetry bursts queue in the radio's transmit queue (firmware_sim/downlink_scheduler),
    # which starts each frame when the wire is free: the link model never queues them again.
    queued_in_link = sum(r.tx_start_us > r.send_us for r in down.records)
    waited = [c["queue_delay_ms"]["max"] or 0.0
              for c in ideal.vehicle.radio.downlink_queue.report()["classes"].values()]
    assert n > IDEAL_S * 15 and queued_in_link == 0 and max(waited) > 0
    # The jitter really was there (the check above could not pass by accident).
    extra = np.array([r.deliver_us - r.tx_end_us - down.config.propagation_us
                      for r in down.records])
    assert 2000 < extra.mean() < 4000


def test_modem_uplink_and_downlink_deliver_exactly_in_a_stereo_session(stereo) -> None:
    n_up = check_fifo_link(stereo.links["modem_up"], replay_jitter=False)
    n_down = check_fifo_link(stereo.links["modem_down"], replay_jitter=False)
    check_fifo_link(stereo.links["video"], replay_jitter=False)
    assert n_up >= STEREO_S * 17 and n_down >= STEREO_S * 15


# -- end to end ----------------------------------------------------------------------------
def test_end_to_end_total_is_the_sum_of_its_stages_for_every_fix(stereo) -> None:
    out = stereo.out
    assert out is not None
    samples = np.load(out / "timing_samples.npz")
    stages = samples["end_to_end_us/stages"]
    total = samples["end_to_end_us/total"]
    assert stages.shape == (len(total), 5) and len(total) >= 0.95 * STEREO_S / 0.055
    np.testing.assert_array_equal(total, stages.sum(axis=1))
    assert (stages >= 0).all()
    e2e = json.loads(Path(out / "timing.json").read_text())["end_to_end_ms"]
    assert e2e["total"]["n"] == len(total)
    assert e2e["total"]["mean"] == pytest.approx(
        sum(s["mean"] for s in e2e["stages"].values()), abs=1e-9)
    np.testing.assert_allclose(e2e["total"]["max"], total.max() / 1000)


def test_stereo_fix_latency_is_exactly_the_modelled_path(stereo) -> None:
    """exposure → PWM = video serialisation + video propagation + vision.processing_ms +
    modem serialisation of that fix's own frame + modem propagation, for every fix."""
    cfg = stereo.cfg
    v = stereo.vehicle
    video = serialisation_us(v.cameras.frame_bytes, cfg.video_link.bits_per_byte,
                             cfg.video_link.baud)
    processing = int(round(cfg.vision.processing_ms * 1000))
    sent_size: dict[int, int] = {}
    for r in v.radio.modem_up.records:  # the fix is the first datagram sent for its frame
        sent_size.setdefault(r.send_us, r.nbytes)
    paths = np.array(v.probe.end_to_end, dtype=np.int64)
    assert len(paths) >= 0.95 * STEREO_S / 0.055
    for exp, arrival, sent, delivered, start, end in paths:
        modem = serialisation_us(sent_size[sent], cfg.modem.bits_per_byte, cfg.modem.baud)
        assert arrival - exp == video + cfg.video_link.propagation_us
        assert sent - arrival == processing
        assert delivered - sent == modem + cfg.modem.propagation_us
        assert start == delivered and end == start
        assert end - exp == (video + cfg.video_link.propagation_us + processing + modem
                             + cfg.modem.propagation_us)
    total_ms = (paths[:, 5] - paths[:, 0]) / 1000
    print(f"\nstereo end-to-end: {len(paths)} fixes, {total_ms.min():.3f}–{total_ms.max():.3f} ms"
          f" (video {video} µs + {cfg.video_link.propagation_us} µs, vision {processing} µs,"
          f" modem {cfg.modem.propagation_us} µs + serialisation)")

"""The conservative lockstep's pieces: keys, horizons, announcements, `Runner.run_before`."""

from __future__ import annotations

import random

from protocol.clock import SimClock
from protocol.lockstep_sync import INF, Coordinator, Runner
from protocol.scheduler import Scheduler, TaskSpec


def _sched(log: list) -> Scheduler:
    s = Scheduler(SimClock())
    s.add_table([
        TaskSpec("physics", lambda t: log.append(("physics", t)), 1000, 1000, priority=0,
                 batch=True),
        TaskSpec("imu", lambda t: log.append(("imu", t)), 20000, 0, priority=20),
        TaskSpec("loop", lambda t: log.append(("loop", t)), 20000, 3000, priority=30)])
    return s


def test_run_before_in_any_steps_is_run_until() -> None:
    """Running up to arbitrary keys, step by step, releases exactly what run_until does."""
    whole: list = []
    _sched(whole).run_until(100_000)
    rng = random.Random(1)
    for _ in range(20):
        log: list = []
        s = _sched(log)
        r = Runner(s, "plant")
        while r.next_key()[0] <= 100_000:
            k = r.next_key()
            r.run_before((k[0] + rng.randrange(0, 5000), rng.randrange(-1, 50),
                          rng.randrange(0, 3)), 100_000)
        assert log == whole


def test_run_before_stops_below_the_key() -> None:
    log: list = []
    r = Runner(_sched(log), "plant")
    r.run_before((3000, 30, 0), 10**9)  # below MCU1's key at 3 ms: the step at 3 ms runs,
    assert log[-1] == ("physics", 3000)  # this scheduler's own row at (3 ms, 30) does not
    assert r.next_key() == (3000, 30, 2)
    r.run_before((3000, 0, 2), 10**9)  # nothing is below a key already passed
    assert log[-1] == ("physics", 3000)


def test_horizons_take_lookahead_and_zero_latency_wires() -> None:
    la = {("plant", "mcu1"): 2000, ("mcu1", "plant"): 0}
    c = Coordinator(["plant", "mcu1"], la, {"imu": "mcu1", "pwm1": "plant"}, 1_000_000)
    c.members["plant"].next = (1000, 0, 2)
    c.members["mcu1"].next = (3000, 30, 0)
    assert c.horizon("mcu1") == (3000, -1, -1)  # the plant's next + the IMU frame's time
    assert c.horizon("plant") == (3000, 30, 0)  # PWM: zero latency, MCU1's next event
    grants = {r: h for r, h, _ in c.grantable()}
    assert grants == {"plant": (3000, 30, 0)}  # MCU1's event is not below its horizon
    # The plant announces an IMU frame delivered at 2500 µs: MCU1 must take it first.
    c.report("plant", (3000, 35, 2), {"imu": [[0, 2500, 26]]}, {"imu": (2500, -1, -1)})
    assert c.members["mcu1"].next == (2500, -1, -1)
    grants = {r: (h, inbox) for r, h, inbox in c.grantable()}
    assert grants["mcu1"][1] == {"imu": [[0, 2500, 26]]}


def test_finished_only_past_the_end() -> None:
    c = Coordinator(["a", "b"], {("a", "b"): 0, ("b", "a"): 0}, {}, 100)
    c.members["a"].next = (101, 0, 0)
    c.members["b"].next = INF
    assert c.finished()
    c.members["b"].next = (100, 40, 1)
    assert not c.finished()

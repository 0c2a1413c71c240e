"""Seed 001's vehicle as parts on the scheduler: the rates and the order of the paper's
simulation (§6) read back from the scheduler's own release records, and a flight that leaves
the law's domain stopped with its reason."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from firmware_sim.ozawa import OzawaQuadrotor
from firmware_sim.parts import Part
from tools.ibvs_harness import Pose, fly, load_case

CASES = Path(__file__).resolve().parents[2] / "configs" / "ozawa"


def periods_us(sched, name: str) -> set[int]:
    planned = np.asarray(sched.tasks[name].records.planned)
    return set(np.diff(planned).tolist())


@pytest.mark.parametrize("n, vision_us", [(1, 33_000), (4, 10_000)])
def test_the_tasks_run_at_the_papers_rates(n, vision_us):
    """1 ms law and IMU, 250 µs physics, a frame every 33 ms (10 ms in case 4), each frame
    processed by the triggered frame task at its own instant."""
    vehicle, sched = fly(load_case(CASES / f"case{n}.toml", duration_s=0.5))
    assert vehicle.outcome == "completed"
    assert all(isinstance(p, Part) for p in vehicle.parts)
    assert periods_us(sched, "ibvs_law") == {1000}
    assert periods_us(sched, "imu") == {1000}
    assert periods_us(sched, "physics") == {250}
    assert periods_us(sched, "camera") == {vision_us}
    cam = np.asarray(sched.tasks["camera"].records.planned)
    frames = np.asarray(sched.tasks["ibvs_frame"].records.start)
    np.testing.assert_array_equal(frames, cam)  # no latency, nothing dropped
    assert len(cam) == 500_000 // vision_us + 1
    assert vehicle.computer.frames_used == len(cam)
    assert sorted(sched.tasks["ibvs_law"].records.planned)[-1] == 500_000


def test_the_law_uses_each_frame_in_the_period_it_is_taken():
    """At a frame instant the law's Δs comes from that frame (camera and frame task run before
    the law): the first command's Δx_n is the start image's, not a stale one."""
    case = load_case(CASES / "case1.toml", duration_s=0.034)
    vehicle, _ = fly(case)
    log = vehicle.log()
    i = int(np.searchsorted(log.t_s, 0.033))
    assert log.t_s[i] == pytest.approx(0.033)
    assert not np.array_equal(log.ds[i], log.ds[i - 1])  # the new frame's error at 33 ms
    np.testing.assert_array_equal(log.ds[i - 1], log.ds[0])  # held from 0 to 32 ms


def test_a_flight_out_of_the_laws_domain_is_stopped_with_its_reason():
    """At the printed 5.5 m the spring cannot hold the tilt (docs/seed001_ibvs.md §4); with the
    320 × 240 sensor's bounds the landmarks leave the image as the body tips, the law flies on
    the last frame it had, and the body passes 90°: the program stops the scheduler at the
    instant the law refuses the inverted body, and says why, instead of raising inside it."""
    B55 = Pose((0.5, 0.5, 5.5), 0.2 * math.pi)
    base = load_case(CASES / "case1.toml")
    case = replace(base, start=B55, duration_s=5.0,
                   vision=replace(base.vision, clip_to_image=True))
    vehicle, sched = fly(case)
    assert vehicle.outcome.startswith("law left its domain at t = "), vehicle.outcome
    assert "not upright" in vehicle.outcome
    assert sched.stopped
    log = vehicle.log()
    assert log.t_s[-1] < 1.0 and log.frames_missed >= 1
    assert math.degrees(float(np.max(log.tilt_rad))) > 80
    assert isinstance(vehicle, OzawaQuadrotor)

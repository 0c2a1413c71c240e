"""Fly one of seed 001's cases without a session: the vehicle's parts on a `Scheduler` with a
`SimClock`, for the case's duration, and its time series back.

The vehicle is `firmware_sim.ozawa.OzawaQuadrotor` (the plant, the IMU, the downward camera
over four landmarks, the on-board computer running the law (56) at 1 ms with the image terms
held between 33 ms or 10 ms frames, and the probe), its task table entered on the scheduler
as a session would. `run_case(load_case("configs/ozawa/case1.toml"))` flies case 1 of
Table 2; the run repeats bit for bit (everything is seeded from the case).
"""

from __future__ import annotations

from firmware_sim.ozawa import OzawaQuadrotor, goal_image
from firmware_sim.ozawa_config import (
    IbvsCase,
    ImuSpec,
    PlantSpec,
    Pose,
    VisionSpec,
    case_from_table,
    load_case,
)
from firmware_sim.parts.ibvs_probe import IbvsLog
from protocol.clock import SimClock
from protocol.scheduler import Scheduler

__all__ = ["IbvsCase", "IbvsLog", "ImuSpec", "PlantSpec", "Pose", "VisionSpec", "case_from_table",
           "fly", "goal_image", "load_case", "run_case"]


def fly(case: IbvsCase) -> tuple[OzawaQuadrotor, Scheduler]:
    """The vehicle flown for `case.duration_s` on a SimClock, and its scheduler (the tasks'
    release records: the timing of the run)."""
    sched = Scheduler(SimClock())
    vehicle = OzawaQuadrotor(case, sched)
    vehicle.bind(sched.add_table(vehicle.task_table()))
    n_ticks = int(round(case.duration_s * 1e6)) // case.control_period_us + 1
    sched.run_until((n_ticks - 1) * case.control_period_us)
    return vehicle, sched


def run_case(case: IbvsCase) -> IbvsLog:
    """Fly one case; the log stops early (the reason in `outcome`) if the law or the plant
    leaves its domain or the landmarks leave the image for a second."""
    return fly(case)[0].log()

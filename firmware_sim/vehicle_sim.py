"""The vehicle side of a session: the configured aircraft on the session's scheduler.

`build_vehicle` takes the vehicle's typed configuration (`VehicleConfig`; a session's tree is
one), builds the composition its `[vehicle] kind` names (`firmware_sim.kinds`) and enters its
task table. The vehicle never knows how the ground station is reached: frames go to
`frame_sink`, downlink bytes to `downlink_sink`, and uplink bytes come in through
`radio_receive`; the session wires these to an in-process ground station or to sockets.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol

from firmware_sim.kinds import vehicle_kind
from firmware_sim.rng import child_rng  # noqa: F401 - re-exported: sessions import it here
from firmware_sim.session_probe import TRUTH_COLUMNS  # noqa: F401 - re-exported
from firmware_sim.vehicle_config import VehicleConfig
from protocol.scheduler import Scheduler, Task, TaskSpec


class Vehicle(Protocol):
    """What a session needs of a vehicle, whatever its kind.

    Optional: `ground_side` (a name, `tools.landing_ground.GROUND_SIDES`) — the ground
    station's side the in-process session builds for it instead of `GroundStation` (the
    landing's pad vision); a vehicle without it has none of its own."""

    kind: str
    cfg: VehicleConfig
    position_source: str
    links: dict[str, Any]
    exposure_sink: Callable[..., None] | None
    station_on_video: bool  # a ground station follows it on the video stream (process.py)

    def task_table(self) -> list[TaskSpec]: ...

    def bind(self, tasks: dict[str, Task]) -> None: ...

    def radio_receive(self, send_us: int, frame: bytes, paired: bool = True) -> None: ...

    def flush_logs(self) -> None: ...

    def close(self) -> None: ...

    # What the session's files say of it (firmware_sim.summary, firmware_sim.timing_report).
    def summary_blocks(self, sched: Scheduler) -> dict: ...

    def triggered_period_us(self) -> int: ...

    def timing_blocks(self, tasks: dict) -> dict: ...

    def timing_arrays(self) -> dict: ...


def build_vehicle(cfg: VehicleConfig, sched: Scheduler, out_dir: Path | None,
                  frame_sink: Callable[..., None] | None = None,
                  downlink_sink: Callable[[int, bytes], None] | None = None,
                  truth_sink: Callable[[bytes], None] | None = None,
                  signing_key: bytes | None = None) -> Any:
    """The configured vehicle, its task table entered on `sched`.

    `signing_key` (32 bytes, `protocol.signing`): the radio refuses uplink frames that are
    unsigned, wrongly signed or replayed (counted in its ledger)."""
    kind = vehicle_kind(cfg.vehicle.kind)
    if truth_sink is not None and not getattr(kind, "truth_port", True):
        # The simulator-truth port (HIL_STATE_QUATERNION of the paper frame) is the octorotor's.
        raise ValueError(f"--truth: a {cfg.vehicle.kind} has no simulator-truth port "
                         "(HIL_STATE_QUATERNION of the octorotor's paper frame)")
    vehicle = kind(cfg, sched, out_dir, frame_sink, downlink_sink, truth_sink, signing_key)
    vehicle.bind(sched.add_table(vehicle.task_table()))
    return vehicle

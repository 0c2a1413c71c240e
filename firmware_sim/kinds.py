"""The vehicle compositions `[vehicle] kind` chooses from.

Each kind is a class that builds its parts from a `VehicleConfig` and offers the session's side
of a vehicle (`firmware_sim.vehicle_sim.Vehicle`): the paper's octorotor (seed 000) and
Beard's quadrotor with a downward camera following a ground robot (seed 002), and Ozawa &
Chaumette's quadrotor servoed on four landmarks by image moments (seed 001).
"""

from __future__ import annotations

from firmware_sim.octorotor import Octorotor
from firmware_sim.ozawa_vehicle import OzawaVehicle
from firmware_sim.quadrotor.vehicle import QuadrotorVehicle

KINDS: dict[str, type] = {"octorotor": Octorotor, "quadrotor": QuadrotorVehicle,
                          "ozawa": OzawaVehicle}


def vehicle_kind(kind: str) -> type:
    """The composition of `kind` (ValueError naming the known ones)."""
    try:
        return KINDS[kind]
    except KeyError:
        raise ValueError(f"vehicle.kind must be one of {sorted(KINDS)}, not {kind!r}") from None

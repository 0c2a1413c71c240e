"""The vehicle compositions `[vehicle] kind` chooses from.

Each kind is a class that builds its parts from a `VehicleConfig` and offers the session's side
of a vehicle (`firmware_sim.vehicle_sim.Vehicle`): the paper's octorotor (seed 000), Beard's
quadrotor with a downward camera following a ground robot (seed 002), Ozawa & Chaumette's
quadrotor servoed on four landmarks by image moments (seed 001), and seed 003's vision
landing on a pad (its frames to the ground station's pad vision).

The registry names each composition by module and class, imported only when that kind is
flown: a session of one kind does not pay for another's imports (the quadrotor's extended
Kalman filter would bring scipy into every octorotor session's start-up).
"""

from __future__ import annotations

import importlib

#: kind → "module:Class" of its composition; the one list of kinds (the config checks it).
KINDS: dict[str, str] = {
    "octorotor": "firmware_sim.octorotor:Octorotor",
    "quadrotor": "firmware_sim.quadrotor.vehicle:QuadrotorVehicle",
    "ozawa": "firmware_sim.ozawa_vehicle:OzawaVehicle",
    "landing": "firmware_sim.landing_session:LandingSessionVehicle",
}


def vehicle_kind(kind: str) -> type:
    """The composition of `kind` (ValueError naming the known ones)."""
    try:
        where = KINDS[kind]
    except KeyError:
        raise ValueError(f"vehicle.kind must be one of {sorted(KINDS)}, not {kind!r}") from None
    module, _, cls = where.partition(":")
    return getattr(importlib.import_module(module), cls)

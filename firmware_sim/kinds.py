"""The vehicle compositions `[vehicle] kind` chooses from.

Each kind is a class that builds its parts from a `VehicleConfig` and offers the session's side
of a vehicle (`firmware_sim.vehicle_sim.Vehicle`). The paper's octorotor is the first; a
quadrotor with a downward camera (seed 002) is the next entry here, not a change to the
sessions.
"""

from __future__ import annotations

from firmware_sim.octorotor import Octorotor

KINDS: dict[str, type] = {"octorotor": Octorotor}


def vehicle_kind(kind: str) -> type:
    """The composition of `kind` (ValueError naming the known ones)."""
    try:
        return KINDS[kind]
    except KeyError:
        raise ValueError(f"vehicle.kind must be one of {sorted(KINDS)}, not {kind!r}") from None

"""`python -m tools.vehicle_main`: the vehicle's entry point, which lives with the vehicle
(`firmware_sim/cli.py`, the `firmware-sim` command); kept for the command lines that name it."""

from __future__ import annotations

import sys

from firmware_sim.cli import main

__all__ = ["main"]

if __name__ == "__main__":
    sys.exit(main())

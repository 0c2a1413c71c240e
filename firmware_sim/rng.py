"""Every random source's own reproducible stream, from the session seed and its name.

In a module of its own (not in `vehicle_sim`) so that the camera process, which needs only
this, does not import the whole vehicle (its start-up cost).
"""

from __future__ import annotations

import zlib

import numpy as np


def child_rng(seed: int, name: str) -> np.random.Generator:
    """An independent, reproducible random stream per named source."""
    return np.random.default_rng([int(seed), zlib.crc32(name.encode())])

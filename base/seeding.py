"""Named, independent random streams from one root seed (docs/design.md §3).

``stream(seed, "imu", "gyro")`` always gives the same generator for the same names, and a different,
statistically independent one for any other names, so changing one sensor's settings never changes
another sensor's draws.
"""

from __future__ import annotations

import hashlib

import numpy as np


def _name_key(name: str) -> int:
    # A stable 32-bit key per name (Python's hash() is salted per process).
    return int.from_bytes(hashlib.sha256(name.encode()).digest()[:4], "little")


def seed_sequence(seed: int, *names: str) -> np.random.SeedSequence:
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"a seed must be a non-negative integer, got {seed!r}")
    return np.random.SeedSequence(int(seed), spawn_key=tuple(_name_key(n) for n in names))


def stream(seed: int, *names: str) -> np.random.Generator:
    """A numpy Generator for the named stream under ``seed``."""
    return np.random.Generator(np.random.PCG64(seed_sequence(seed, *names)))

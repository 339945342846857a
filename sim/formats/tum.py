"""TUM RGB-D trajectory files: one pose per line, ``timestamp tx ty tz qx qy qz qw`` (seconds, metres,
Hamilton quaternion x y z w), camera-to-world; ``#`` starts a comment. Read and written only here."""

from __future__ import annotations

import os

import numpy as np
from scipy.spatial.transform import Rotation

from visynth.base.errors import InputError
from visynth.base.io import atomic_write, require_file
from visynth.sim.frames import make_pose


def read_tum(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """-> (times (N,), T_world_cam (N,4,4))."""
    path = require_file(path, "TUM trajectory file")
    rows = []
    for n, line in enumerate(path.read_text().splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        parts = line.replace(",", " ").split()
        try:
            values = [float(x) for x in parts]
        except ValueError:
            raise InputError(
                f"{path}:{n}: expected 8 numbers 'timestamp tx ty tz qx qy qz qw', got {line[:60]!r}"
            ) from None
        if len(values) != 8:
            raise InputError(f"{path}:{n}: expected 8 numbers 'timestamp tx ty tz qx qy qz qw', got {len(values)}")
        rows.append(values)
    if len(rows) < 4:
        raise InputError(f"{path}: a trajectory needs at least 4 poses, found {len(rows)}")
    a = np.asarray(rows)
    if np.any(np.linalg.norm(a[:, 4:], axis=1) < 1e-9):
        raise InputError(f"{path}: a quaternion is zero")
    return a[:, 0], make_pose(Rotation.from_quat(a[:, 4:]).as_matrix(), a[:, 1:4])


def write_tum(
    path: str | os.PathLike, times: np.ndarray, T_world_cam: np.ndarray, stamps_ns: np.ndarray | None = None
) -> None:
    """``times`` in seconds; or, with integer nanosecond ``stamps_ns`` (exports, whose epoch stamps float64
    cannot hold to the ns), the timestamp column is written from those exactly (``sec.nnnnnnnnn``)."""
    q = Rotation.from_matrix(np.asarray(T_world_cam)[:, :3, :3]).as_quat()
    t = np.asarray(T_world_cam)[:, :3, 3]
    if stamps_ns is None:
        stamps = [f"{ti:.17g}" for ti in times]
    else:
        stamps = [f"{ns // 1_000_000_000}.{ns % 1_000_000_000:09d}" for ns in np.asarray(stamps_ns, np.int64).tolist()]
    lines = ["# timestamp tx ty tz qx qy qz qw"]
    lines += [" ".join([si, *(f"{x:.17g}" for x in (*ti_t, *qi))]) for si, ti_t, qi in zip(stamps, t, q)]
    atomic_write(path, "\n".join(lines) + "\n")

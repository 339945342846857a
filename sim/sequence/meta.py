"""A sequence's meta.json: ``write_meta`` starts a sequence, ``update_meta`` is every later change (a locked
read-modify-write), ``read_meta`` reads it; and what meta.json records of the config and the installed packages."""

from __future__ import annotations

import fcntl
import functools
import hashlib
import json
import os
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from importlib import metadata
from pathlib import Path
from typing import Any

from visynth.base.errors import InputError
from visynth.base.io import atomic_write
from visynth.sim.sequence.layout import META


def config_hash(config: dict) -> str:
    return hashlib.sha256(json.dumps(config, sort_keys=True).encode()).hexdigest()[:16]


def write_meta(seq: Path, meta: dict) -> None:
    """Write a new sequence's meta.json (``generate`` starts a sequence with it). Every later change goes
    through ``update_meta``."""
    atomic_write(Path(seq) / META, json.dumps(meta, indent=1, sort_keys=True) + "\n")


def read_meta(seq: Path) -> dict | None:
    """meta.json as a mapping (None when the folder has none). ``check_meta`` checks what a reader needs."""
    path = Path(seq) / META
    if not path.is_file():
        return None
    try:
        meta = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise InputError(f"{path}: corrupt meta.json ({e})") from None
    if not isinstance(meta, dict):
        raise InputError(f"{path}: corrupt meta.json (expected a mapping of entries, got {type(meta).__name__})")
    return meta


# The entries every meta.json holds from generate's first write, each with what its value must be; the IMU entry
# (imu synth) when the sequence has one. One table, so a reader never meets a missing key as a KeyError.
_NUMBER = (int, float)
SCHEMA: dict[str, tuple] = {
    "status": (str,),
    "config": (dict,),
    "config_hash": (str,),
    "intrinsics": (dict,),
    "fps": _NUMBER,
    "num_frames": (int,),
}
SUB_SCHEMA: dict[str, dict[str, tuple]] = {
    "config": {"seed": (int,)},
    "intrinsics": {k: _NUMBER for k in ("fx", "fy", "cx", "cy", "width", "height")},
    "imu": {"preset": (str,), "rate_hz": _NUMBER, "T_cam_imu": (list,), "timeshift_cam_imu": _NUMBER},
}


def check_meta(meta: dict, seq: str | os.PathLike) -> dict:
    """``meta`` (a sequence's meta.json) holds every entry ``SCHEMA`` lists with a value of its type, else one
    InputError naming the missing or wrong key; returns ``meta``."""
    path = Path(seq) / META

    def check(table: dict[str, tuple], d: dict, prefix: str) -> None:
        for key, types in table.items():
            if key not in d:
                raise InputError(f"{path}: no {prefix}{key!r} entry; not a sequence meta.json visynth can read")
            value = d[key]
            if isinstance(value, bool) or not isinstance(value, types):
                wanted = " or ".join(t.__name__ for t in types)
                raise InputError(f"{path}: {prefix}{key!r} must be a {wanted}, got {value!r}")

    check(SCHEMA, meta, "")
    for key, table in SUB_SCHEMA.items():
        if key in meta:
            if not isinstance(meta[key], dict):
                raise InputError(f"{path}: {key!r} must be a mapping, got {meta[key]!r}")
            check(table, meta[key], f"{key}.")
    if not meta["fps"] > 0:
        raise InputError(f"{path}: 'fps' must be positive, got {meta['fps']!r}")
    return meta


@contextmanager
def _locked(seq: Path) -> Iterator[None]:
    # An advisory lock on the sequence folder itself (no lock file to leave behind): two writers of one
    # sequence (say two `visynth sparsify` runs) never lose each other's meta.json entries.
    try:
        fd = os.open(seq, os.O_RDONLY)
    except FileNotFoundError:
        raise InputError(f"{seq}: not a sequence folder (it does not exist)") from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # closing releases the lock


def update_meta(seq: str | os.PathLike, change: Callable[[dict], None] | None = None, **entries: Any) -> dict:
    """The one read-modify-write of a sequence's meta.json: set the top-level ``entries``, then let
    ``change(meta)`` edit it in place; written atomically under a lock. Returns the new meta."""
    seq = Path(seq)
    with _locked(seq):
        meta = read_meta(seq)
        if meta is None:
            raise InputError(f"{seq}: no meta.json, so not a visynth sequence")
        meta.update(entries)
        if change is not None:
            change(meta)
        write_meta(seq, meta)
    return meta


def package_versions() -> dict[str, Any]:
    return dict(_package_versions())


@functools.cache  # reading package metadata costs ~0.08 s; installed versions do not change within a process
def _package_versions() -> dict[str, Any]:
    out = {}
    for name in ("visynth", "numpy", "scipy", "mujoco", "opencv-python-headless", "trimesh"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out

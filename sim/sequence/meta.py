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
    path = Path(seq) / META
    if not path.is_file():
        return None
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise InputError(f"{path}: corrupt meta.json ({e})") from None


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

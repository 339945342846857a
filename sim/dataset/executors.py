"""Where sequences run: a local process pool (the default) or Ray tasks, behind one small interface.

Every sequence runs in a fresh process (``max_tasks_per_child=1`` locally, ``max_calls=1`` on Ray): MuJoCo's
EGL / OSMesa context is per process, and renderers grow memory across scenes, so a process never holds more
than one scene. The worker does everything that touches files (``generate`` and the checksum list) and
returns an ``Outcome``; the coordinator in ``sim.dataset.build`` alone writes the manifest and decides
about retries. Executors only submit and wait:

    handle = executor.submit(root, record)
    for handle, outcome in executor.wait(handles): ...   # blocks until at least one is done
"""

from __future__ import annotations

import concurrent.futures as cf
import logging
import multiprocessing
import os
import socket
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from visynth.base.errors import InputError
from visynth.base.parallel import start_spawned, worker_import_path
from visynth.sim.dataset.manifest import SequenceRecord, write_checksums
from visynth.sim.generate import GenerateConfig, generate

EXECUTORS = ("local", "ray")


@dataclass(frozen=True)
class Outcome:
    ok: bool
    error: str | None = None
    files: int | None = None
    bytes: int | None = None
    sha256: str | None = None
    rendered: int = 0  # frames rendered by this attempt (the rest were already on disk)


def run_sequence(root: str, record: SequenceRecord) -> Outcome:
    """Make one sequence (resuming whatever is on disk) and its checksum list. Never raises."""
    try:
        config = GenerateConfig.from_dict(record.generate, source=record.id)
        result = generate(config, record.path(Path(root)), overwrite=False, progress=False)  # sparse sets too
        files, size, digest = write_checksums(Path(root), record)
        return Outcome(True, None, files, size, digest, result.rendered)
    except Exception as e:  # any failure is this sequence's, recorded and retried by the coordinator
        return Outcome(False, f"{type(e).__name__}: {e}".strip())


class Executor(Protocol):
    capacity: int  # how many sequences to keep in flight

    def submit(self, root: Path, record: SequenceRecord) -> Any: ...

    def wait(self, handles: list[Any]) -> list[tuple[Any, Outcome]]: ...

    def close(self) -> None: ...


def default_workers() -> int:
    # Software GL (llvmpipe) already renders with several threads per process, so half the cores.
    return max(1, (os.cpu_count() or 2) // 2)


class LocalExecutor:
    """``concurrent.futures.ProcessPoolExecutor`` with the 'spawn' start method (no forked GL state)."""

    def __init__(self, workers: int):
        self.capacity = workers
        self._pool: cf.ProcessPoolExecutor | None = None

    def _ensure_pool(self) -> cf.ProcessPoolExecutor:
        if self._pool is None:
            self._pool = cf.ProcessPoolExecutor(
                self.capacity,
                mp_context=multiprocessing.get_context("spawn"),
                max_tasks_per_child=1,
                initializer=start_spawned,
                initargs=(os.getpid(), worker_import_path()),
            )
        return self._pool

    def submit(self, root: Path, record: SequenceRecord) -> cf.Future:
        return self._ensure_pool().submit(run_sequence, str(root), record)

    def wait(self, handles: list[cf.Future]) -> list[tuple[cf.Future, Outcome]]:
        done, _ = cf.wait(handles, return_when=cf.FIRST_COMPLETED)
        out = []
        for f in done:
            try:
                out.append((f, f.result()))
            except BrokenProcessPool:
                # A worker died without a Python exception (killed, out of memory, a GL driver crash). The
                # pool cannot say whose task it was, so every sequence in flight counts one failed attempt.
                out.append(
                    (
                        f,
                        Outcome(
                            False,
                            "the worker process died (killed, out of memory, or a crash in "
                            "native code) while this sequence was in flight",
                        ),
                    )
                )
                self._discard_pool()
        return out

    def _discard_pool(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = None

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None


def check_ray_address(address: str) -> None:
    """Fail fast on an address where nothing listens (Ray itself retries for minutes)."""
    if address == "auto":
        return
    host, _, port = address.split("://", 1)[-1].rpartition(":")
    if not host or not port.isdigit():
        raise InputError(f"--ray-address {address!r}: expected HOST:PORT, ray://HOST:PORT or auto")
    try:
        socket.create_connection((host, int(port)), timeout=5).close()
    except OSError as e:
        raise InputError(f"--ray-address {address}: no Ray cluster answers there ({e.strerror or e})") from None


class RayExecutor:
    """Ray tasks, one sequence each, on an existing cluster (``address``) or a local instance.

    The cluster's nodes must see the output folder at the same path (a shared file system) and have visynth
    installed in the same environment path (a wheel, or ``pip install -e`` of a shared checkout): the
    ``visynth.*`` packages import only through an installation.
    """

    def __init__(self, workers: int | None, address: str | None):
        try:
            import ray
        except ImportError:
            raise InputError(
                "--executor ray needs the `ray` package, which is not installed "
                "(pip install ray), or use --executor local"
            ) from None
        self._ray = ray
        env = {}
        for name in ("MUJOCO_GL", "PYOPENGL_PLATFORM"):
            if name in os.environ:
                env[name] = os.environ[name]
        self._owns_connection = not ray.is_initialized()
        if self._owns_connection:
            common = dict(runtime_env={"env_vars": env}, logging_level=logging.WARNING, log_to_driver=False)
            try:
                if address:
                    check_ray_address(address)
                    ray.init(address=address, **common)
                else:
                    ray.init(num_cpus=workers or default_workers(), include_dashboard=False, **common)
            except ConnectionError as e:
                raise InputError(f"--ray-address {address}: cannot connect to a Ray cluster ({e})") from None
        self._task = ray.remote(num_cpus=1, max_calls=1, max_retries=0)(run_sequence)
        self.capacity = workers or max(1, int(ray.cluster_resources().get("CPU", 1)))

    def submit(self, root: Path, record: SequenceRecord):
        return self._task.remote(str(root), record)

    def wait(self, handles: list) -> list[tuple[Any, Outcome]]:
        ray = self._ray
        ready, rest = ray.wait(handles, num_returns=1)
        if rest:
            more, _ = ray.wait(rest, num_returns=len(rest), timeout=0)
            ready += more
        out = []
        for ref in ready:
            try:
                out.append((ref, ray.get(ref)))
            except ray.exceptions.RayError as e:  # the worker died, or the node went away
                out.append((ref, Outcome(False, f"Ray task failed: {type(e).__name__}: {str(e).strip()[:500]}")))
        return out

    def close(self) -> None:
        if self._owns_connection and self._ray.is_initialized():
            self._ray.shutdown()


def check_executor(name: str, workers: int | None, ray_address: str | None) -> None:
    """Refuse bad executor settings (before a build writes anything)."""
    if name not in EXECUTORS:
        raise InputError(f"--executor {name!r} is unknown; expected one of {', '.join(EXECUTORS)}")
    if workers is not None and (not isinstance(workers, int) or isinstance(workers, bool) or workers < 1):
        raise InputError(f"--workers must be a positive integer, got {workers!r}")
    if name == "local" and ray_address:
        raise InputError("--ray-address needs --executor ray")


def make_executor(name: str, workers: int | None, ray_address: str | None) -> Executor:
    check_executor(name, workers, ray_address)
    if name == "local":
        return LocalExecutor(workers or default_workers())
    return RayExecutor(workers, ray_address)

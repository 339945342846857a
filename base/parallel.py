"""Independent jobs on every core: worker processes with one torch thread each, results in job order.

A demo stage (sparse sets, training seeds, evaluations) is a list of jobs that share nothing but files each writes
alone. On a small CPU, one process per core with one thread each beats one process with every thread: the
small convolutions of a 96 x 128 SML scale poorly across threads. When there are fewer jobs than processes, each
job gets the processes' share of threads (``processes // jobs``), in a worker or here. torch's results depend on
its thread count, so a job's result depends on ``processes`` and the number of jobs, never on anything else.

Workers are spawned (no forked torch, GL or OpenMP state), start from this process's import path less Blender's
entries (``worker_import_path``), and die with this process (even on SIGKILL), so no orphan keeps writing into a
folder that a re-run resumes. The first job to raise ends the run with its error
(an ``InputError`` keeps its message); the jobs not yet started are cancelled.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import ctypes
import multiprocessing
import os
import signal
import sys
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from tqdm import tqdm

from visynth.base.errors import InputError


def die_with_parent(parent_pid: int) -> None:
    """A worker process dies with its parent (Linux: PR_SET_PDEATHSIG), even when the parent is SIGKILLed."""
    if sys.platform.startswith("linux"):
        PR_SET_PDEATHSIG = 1
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
    if os.getppid() != parent_pid:  # the parent died before prctl took effect
        os._exit(1)


def worker_import_path() -> list[str]:
    """This process's ``sys.path`` for a spawned worker, without the folders Blender prepends on ``import bpy``.

    Spawn copies the parent's ``sys.path`` into the child. Once bpy is imported here, Blender's script folders come
    first, and the pure-Python ``bpy`` package in them shadows the compiled module in the child: ``import bpy``
    there fails with "No module named '_bpy'".
    """
    bpy = sys.modules.get("bpy")
    if bpy is None or not hasattr(bpy, "utils"):
        return list(sys.path)
    roots = [*bpy.utils.script_paths(), bpy.utils.script_path_user()]
    roots = [os.path.join(os.path.abspath(r), "") for r in roots if r]
    return [p for p in sys.path if not any(os.path.join(os.path.abspath(p or "."), "").startswith(r) for r in roots)]


def start_spawned(parent_pid: int, import_path: list[str]) -> None:
    """A spawned worker's first step (its pool's initializer): the import path ``worker_import_path`` gave, and death
    with the parent."""
    sys.path[:] = import_path
    die_with_parent(parent_pid)


@contextlib.contextmanager
def child_threads(threads: int) -> Iterator[None]:
    """The OpenMP settings spawned workers inherit, set here for the block: a worker imports the parent's main
    module before its initializer runs (spawn's bootstrap), so a script that imports torch would otherwise start
    every worker's OpenMP at this machine's CPU count, actively waiting: 3 trainings on 2 cores then ran 8x slower.
    OpenMP reads these once, so this process's own threads stay as they were."""
    before = {key: os.environ.get(key) for key in ("OMP_NUM_THREADS", "OMP_WAIT_POLICY")}
    os.environ["OMP_NUM_THREADS"] = str(threads)
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    try:
        yield
    finally:
        for key, value in before.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


def _worker_start(parent_pid: int, import_path: list[str], threads: int, setup: Callable[[], None] | None) -> None:
    start_spawned(parent_pid, import_path)
    if "torch" in sys.modules:  # imported with the parent's main module: its count is set, the wait policy is not
        sys.modules["torch"].set_num_threads(threads)
    if setup is not None:
        setup()


@contextlib.contextmanager
def torch_threads(threads: int) -> Iterator[None]:
    """torch at ``threads`` intra-op threads for the block (a job run in this process), then as it was."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def run_jobs(
    function: Callable[..., Any],
    jobs: Sequence[tuple],
    processes: int,
    *,
    desc: str,
    progress: bool = True,
    setup: Callable[[], None] | None = None,
) -> list[Any]:
    """``function(*job)`` for every job, in up to ``processes`` worker processes; the results in job order.

    ``function`` and ``setup`` (run once in each worker, e.g. to quiet a library's logging) must be importable
    module-level functions, and jobs and results picklable. With one process, or one job, everything runs here,
    with torch at ``processes`` threads.
    """
    if isinstance(processes, bool) or not isinstance(processes, int) or processes < 1:
        raise InputError(f"processes must be a positive integer, got {processes!r}")
    jobs = list(jobs)
    workers = max(1, min(processes, len(jobs)))
    threads = processes // workers
    bar = tqdm(total=len(jobs), desc=desc, unit="job", disable=not progress)
    try:
        if workers == 1:
            results = []
            for job in jobs:
                with torch_threads(threads):
                    results.append(function(*job))
                bar.update()
            return results
        results: list[Any] = [None] * len(jobs)
        with (
            child_threads(threads),
            cf.ProcessPoolExecutor(
                workers,
                mp_context=multiprocessing.get_context("spawn"),
                initializer=_worker_start,
                initargs=(os.getpid(), worker_import_path(), threads, setup),
            ) as pool,
        ):
            futures = {pool.submit(function, *job): k for k, job in enumerate(jobs)}
            try:
                for future in cf.as_completed(futures):
                    results[futures[future]] = future.result()
                    bar.update()
            except BaseException:
                pool.shutdown(wait=True, cancel_futures=True)
                raise
        return results
    finally:
        bar.close()

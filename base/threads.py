"""How many CPU threads a torch-running command uses: the CPUs this process may run on, not the machine's.

torch's default is the machine's core count and OpenMP threads that *spin* while they wait for each other. On a
shared or loaded machine (a 2-core box with load 6, a container with a CPU quota) that collapses: spinning
threads take the time slices the working thread needs, and an SML training step ran 16x slower with torch's
default than with one thread. So every torch-running command (``add_threads_argument``) runs
:func:`configure_threads` before its work:

* the thread count is ``--threads N`` if given, else :func:`available_cpus`: the CPUs in this process's
  affinity mask (``os.sched_getaffinity``), capped by the cgroup CPU quota (v2 ``cpu.max``, v1
  ``cpu.cfs_quota_us / cpu.cfs_period_us``), rounded up, at least 1;
* OpenMP's idle threads sleep instead of spinning (``OMP_WAIT_POLICY=PASSIVE``) unless the environment already
  says otherwise; OpenMP reads it when torch is first imported, so the command line does this before any
  torch import (``visynth.cli``'s parser imports none).

An explicit ``OMP_NUM_THREADS`` in the environment is respected as the default when ``--threads`` is not given.
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path

from visynth.base.errors import InputError

CGROUP_ROOT = Path("/sys/fs/cgroup")
PROC_CGROUP = Path("/proc/self/cgroup")


def _read(path: Path) -> str | None:
    try:
        return path.read_text().strip()
    except OSError:
        return None


def cgroup_cpu_quota(root: Path = CGROUP_ROOT, proc_cgroup: Path = PROC_CGROUP) -> float | None:
    """The CPU quota (in CPUs, e.g. 1.5) of this process's cgroup, or None when there is none.

    cgroup v2: ``<root>/<path>/cpu.max`` holds ``"max 100000"`` or ``"QUOTA PERIOD"``; v1:
    ``<root>/cpu[,cpuacct]/<path>/cpu.cfs_quota_us`` (-1 = none) over ``cpu.cfs_period_us``. ``<path>`` comes from
    /proc/self/cgroup; the root of the hierarchy is tried too (inside a container it is the container's)."""
    lines = (_read(proc_cgroup) or "").splitlines()
    v2_path, v1_path = "/", "/"
    for line in lines:
        _, controllers, path = (line.split(":", 2) + ["", ""])[:3]
        if controllers == "":
            v2_path = path or "/"
        elif "cpu" in controllers.split(","):
            v1_path = path or "/"
    for folder in dict.fromkeys([root / v2_path.lstrip("/"), root]):
        text = _read(folder / "cpu.max")
        if text:
            quota, _, period = text.partition(" ")
            if quota == "max":
                return None
            try:
                return int(quota) / int(period or 100000)
            except ValueError:
                return None
    for name in ("cpu", "cpu,cpuacct", "cpuacct,cpu"):
        for folder in dict.fromkeys([root / name / v1_path.lstrip("/"), root / name]):
            quota, period = _read(folder / "cpu.cfs_quota_us"), _read(folder / "cpu.cfs_period_us")
            if quota is None or period is None:
                continue
            try:
                q, p = int(quota), int(period)
            except ValueError:
                return None
            return None if q <= 0 or p <= 0 else q / p
    return None


def affinity_cpus() -> int:
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def available_cpus(quota: float | None = None, affinity: int | None = None) -> int:
    """CPUs this process may use: its affinity mask, capped by the cgroup quota (rounded up), at least 1."""
    n = affinity_cpus() if affinity is None else affinity
    q = cgroup_cpu_quota() if quota is None else quota
    if q is not None and q > 0:
        n = min(n, math.ceil(q))
    return max(1, n)


def default_threads() -> int:
    """``OMP_NUM_THREADS`` when the environment sets it to a positive integer, else :func:`available_cpus`."""
    env = os.environ.get("OMP_NUM_THREADS", "")
    if env.isdigit() and int(env) > 0:
        return int(env)
    return available_cpus()


def check_threads(threads: int | None) -> int:
    if threads is None:
        return default_threads()
    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
        raise InputError(f"--threads must be a positive integer, got {threads!r}")
    return threads


def configure_threads(threads: int | None = None) -> int:
    """Set torch's intra-op thread count (``threads`` or the default) and passive OpenMP waiting; returns the
    count. Call it before torch is imported for the wait policy to take effect (later, only the count does)."""
    n = check_threads(threads)
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    os.environ.setdefault("OMP_NUM_THREADS", str(n))  # also what a DataLoader worker or subprocess inherits
    import torch

    torch.set_num_threads(n)
    try:
        torch.set_num_interop_threads(n)
    except RuntimeError:  # only allowed before torch's first parallel work; the intra-op count is what matters
        pass
    return n


def add_threads_argument(p: argparse.ArgumentParser) -> None:
    """``--threads N`` for a torch-running command; ``visynth.cli`` calls :func:`configure_threads` with it
    before the command runs."""
    p.add_argument(
        "--threads",
        type=int,
        default=None,
        help="torch CPU threads (default: the CPUs this process may use, from its affinity and cgroup quota)",
    )
    p.set_defaults(configure_torch_threads=True)

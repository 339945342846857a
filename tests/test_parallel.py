"""base.parallel.run_jobs: job order, the processes' threads shared among the jobs, errors that keep their message."""

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest

from visynth.base.errors import InputError
from visynth.base.parallel import run_jobs


def _threads_and_pid(k: int) -> tuple[int, int, int]:
    import torch

    return k, torch.get_num_threads(), os.getpid()


def _fail_on(k: int, bad: int) -> int:
    if k == bad:
        raise InputError(f"job {k}: no such file")
    return k


def test_results_come_back_in_job_order_at_one_thread_in_workers():
    jobs = [(k,) for k in range(5)]
    out = run_jobs(_threads_and_pid, jobs, 2, desc="t", progress=False)
    assert [k for k, _, _ in out] == list(range(5))
    assert all(threads == 1 for _, threads, _ in out)
    pids = {pid for _, _, pid in out}
    assert os.getpid() not in pids and 1 <= len(pids) <= 2  # ran in (at most two) other processes


def test_one_process_runs_here_at_one_thread_and_restores_the_count():
    import torch

    before = torch.get_num_threads()
    out = run_jobs(_threads_and_pid, [(0,), (1,)], 1, desc="t", progress=False)
    assert [(k, threads, pid) for k, threads, pid in out] == [(0, 1, os.getpid()), (1, 1, os.getpid())]
    assert torch.get_num_threads() == before


def test_a_lone_job_runs_here_with_every_process_thread():
    import torch

    before = torch.get_num_threads()
    assert run_jobs(_threads_and_pid, [(7,)], 2, desc="t", progress=False) == [(7, 2, os.getpid())]
    assert torch.get_num_threads() == before


@pytest.mark.parametrize("processes", [1, 2])
def test_a_failing_job_raises_its_own_message(processes):
    with pytest.raises(InputError, match="job 2: no such file"):
        run_jobs(_fail_on, [(k, 2) for k in range(4)], processes, desc="t", progress=False)


def test_processes_must_be_a_positive_integer():
    with pytest.raises(InputError, match="processes must be a positive integer"):
        run_jobs(_fail_on, [(0, 1)], 0, desc="t", progress=False)


def _bpy_version() -> str:
    import bpy

    return bpy.app.version_string


# Spawn copies the parent's import path; after `import bpy` there, Blender's scripts folder comes first and shadowed the
# compiled bpy in every worker ("No module named '_bpy'"): the demo's Cycles build failed once a test in the same
# pytest worker had imported bpy. A fresh process, since importing bpy here would change this one's path for good.
@pytest.mark.skipif(importlib.util.find_spec("bpy") is None, reason="bpy not installed (pip install bpy==5.0.1)")
def test_workers_spawned_after_bpy_was_imported_here_import_bpy():
    code = (
        "import bpy\n"
        "from visynth.base.parallel import run_jobs\n"
        "from visynth.sim.dataset.executors import LocalExecutor\n"
        "from tests.test_parallel import _bpy_version\n"
        "assert run_jobs(_bpy_version, [(), ()], 2, desc='t', progress=False) == [bpy.app.version_string] * 2\n"
        "pool = LocalExecutor(1)._ensure_pool()\n"
        "assert pool.submit(_bpy_version).result() == bpy.app.version_string\n"
        "pool.shutdown()\n"
    )
    root = Path(__file__).resolve().parents[1]
    done = subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]


# Spawn's bootstrap imports the parent's main script in every worker before the pool's initializer runs. A script that
# imports torch (scripts/demo_retrain.py) then started each worker's OpenMP at the machine's CPU count, actively
# waiting: three one-thread trainings on 2 cores ran 8x slower. A fresh process, whose main script imports torch.
def test_workers_of_a_script_that_imports_torch_get_one_thread_and_passive_waits(tmp_path):
    script = tmp_path / "main.py"
    script.write_text(
        "import os\n"
        "import torch\n"
        "from visynth.base.parallel import run_jobs\n"
        "def threads(_):\n"
        "    import torch\n"
        "    return torch.get_num_threads(), os.environ.get('OMP_WAIT_POLICY')\n"
        "if __name__ == '__main__':\n"
        "    os.environ.pop('OMP_NUM_THREADS', None)\n"
        "    os.environ.pop('OMP_WAIT_POLICY', None)\n"
        "    torch.set_num_threads(2)\n"
        "    print(run_jobs(threads, [(0,), (1,)], 2, desc='t', progress=False))\n"
        "    print(torch.get_num_threads(), 'OMP_NUM_THREADS' in os.environ)\n"
    )
    env = {k: v for k, v in os.environ.items() if not k.startswith("OMP_")}
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=300, env=env)
    assert done.returncode == 0, done.stderr[-2000:]
    workers, here = done.stdout.strip().splitlines()
    assert workers == "[(1, 'PASSIVE'), (1, 'PASSIVE')]"
    assert here == "2 False"  # this process's own threads and environment are as they were

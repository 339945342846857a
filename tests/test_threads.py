"""base.threads: the thread count comes from the CPUs this process may use (affinity, cgroup quota), and every
torch-running command takes --threads."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from visynth.base.errors import InputError
from visynth.base.threads import available_cpus, cgroup_cpu_quota, check_threads, configure_threads, default_threads
from visynth.cli import build_parser


def test_cgroup_v2_quota_is_read_from_the_process_cgroup(tmp_path):
    proc = tmp_path / "cgroup"
    proc.write_text("0::/jobs/one\n")
    (tmp_path / "fs" / "jobs" / "one").mkdir(parents=True)
    (tmp_path / "fs" / "jobs" / "one" / "cpu.max").write_text("150000 100000\n")
    assert cgroup_cpu_quota(tmp_path / "fs", proc) == 1.5
    (tmp_path / "fs" / "jobs" / "one" / "cpu.max").write_text("max 100000\n")
    assert cgroup_cpu_quota(tmp_path / "fs", proc) is None


def test_cgroup_v1_quota_and_no_limit(tmp_path):
    proc = tmp_path / "cgroup"
    proc.write_text("4:memory:/x\n1:cpu,cpuacct:/docker/abc\n0::/\n")
    folder = tmp_path / "fs" / "cpu,cpuacct" / "docker" / "abc"
    folder.mkdir(parents=True)
    (folder / "cpu.cfs_quota_us").write_text("250000\n")
    (folder / "cpu.cfs_period_us").write_text("100000\n")
    assert cgroup_cpu_quota(tmp_path / "fs", proc) == 2.5
    (folder / "cpu.cfs_quota_us").write_text("-1\n")
    assert cgroup_cpu_quota(tmp_path / "fs", proc) is None
    assert cgroup_cpu_quota(tmp_path / "nothing", proc) is None


def test_available_cpus_is_the_affinity_capped_by_the_quota(monkeypatch):
    assert available_cpus(quota=1.5, affinity=4) == 2  # a 1.5-CPU quota: two threads, not four
    assert available_cpus(quota=8.0, affinity=3) == 3
    assert available_cpus(quota=0.2, affinity=16) == 1
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    assert default_threads() == available_cpus() <= len(os.sched_getaffinity(0))
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    assert default_threads() == 1


def test_configure_threads_sets_torch_and_refuses_nonsense(monkeypatch):
    import torch

    before = torch.get_num_threads()
    monkeypatch.delenv("OMP_WAIT_POLICY", raising=False)
    try:
        assert configure_threads(1) == 1 and torch.get_num_threads() == 1
        assert os.environ["OMP_WAIT_POLICY"] == "PASSIVE"  # idle OpenMP threads sleep
        monkeypatch.setenv("OMP_WAIT_POLICY", "ACTIVE")
        configure_threads(1)
        assert os.environ["OMP_WAIT_POLICY"] == "ACTIVE"  # the user's own setting wins
    finally:
        torch.set_num_threads(before)
    for bad in (0, -2, True, 1.5):
        with pytest.raises(InputError, match="--threads must be a positive integer"):
            check_threads(bad)


def test_every_torch_running_command_takes_threads():
    from test_docs import flags, resolve

    root = build_parser()
    for words in (
        ["train"],
        ["train-mono"],
        ["infer"],
        ["export-model"],
        ["eval"],
        ["eval-mono"],
        ["study", "sparsity"],
        ["study", "transfer"],
        ["bench", "pipeline"],
        ["demo"],
    ):
        parser, path = resolve(root, words)
        assert path == words and "--threads" in flags(parser), words
        assert parser.get_default("configure_torch_threads") is True


def test_as_avx2_holds_each_run_time_dispatch_to_avx2():
    """scripts/as_avx2.sh (docs/demo.md, "On another instruction set"): torch, numpy and OpenCV each take the setting
    under a name they know (OpenCV warns of one it does not, and ignores it); with no command it exits 2."""
    import torch

    script = Path(__file__).resolve().parents[1] / "scripts" / "as_avx2.sh"
    probe = (
        "import cv2, torch; from numpy.core._multiarray_umath import __cpu_features__ as f; "
        "print(torch.backends.cpu.get_cpu_capability(), f['AVX512F'], cv2.getCPUFeaturesLine())"
    )
    run = subprocess.run(
        ["bash", str(script), sys.executable, "-c", probe], capture_output=True, text=True, timeout=120
    )
    assert run.returncode == 0, run.stderr
    assert "unknown CPU feature" not in run.stderr
    capability, numpy_avx512, opencv = run.stdout.split(maxsplit=2)
    host = torch.backends.cpu.get_cpu_capability()
    assert capability == ("AVX2" if host in ("AVX2", "AVX512") else host)
    assert numpy_avx512 == "False"
    assert "*AVX512-SKX " not in opencv + " "  # dispatched and not disabled would read "*AVX512-SKX"
    assert subprocess.run(["bash", str(script)], capture_output=True).returncode == 2

"""SML training speed with and without another CPU-heavy job beside it, for three thread settings:

* ``torch default``: what a bare ``import torch`` gives (one thread per core, OpenMP threads that spin);
* ``visynth default``: base.threads.configure_threads() as every torch-running command calls it (the CPUs this
  process may use, passive OpenMP waiting);
* ``1 thread``: OMP_NUM_THREADS=1, the issue's workaround.

    .venv/bin/python bench/threads.py [--steps 6] [--size 96x128] [--batch 2] [--load N]

Each setting runs in a fresh process (OpenMP reads its settings once, at torch's import), quiet and then beside
``--load`` busy processes (default: one per CPU this process may use), and prints iterations per second and the
loaded/quiet ratio. The machine's load average is printed too: a "quiet" run on a shared machine is only as
quiet as the other users leave it.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

from visynth.base.cli import run_command
from visynth.base.threads import available_cpus, configure_threads
from visynth.training.losses import sml_loss
from visynth.training.sml import ScaleMapLearner

MODES = ("torch default", "visynth default", "1 thread")


def child(mode: str, steps: int, height: int, width: int, batch: int) -> None:
    if mode == "visynth default":
        configure_threads(None)
    import torch

    torch.manual_seed(0)
    model = ScaleMapLearner().train()
    optimizer = torch.optim.AdamW(model.parameters(), lr=5e-4, weight_decay=1e-3)
    x = torch.randn(batch, 2, height, width)
    ga = 0.2 + torch.rand(batch, 1, height, width)
    target = 0.2 + torch.rand(batch, 1, height, width)
    valid = torch.ones(batch, 1, height, width, dtype=torch.bool)

    def step():
        inv, _ = model(x, ga)
        loss = sml_loss(inv, target, valid).total
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()

    step()  # warm-up (allocations, oneDNN kernels)
    start = time.perf_counter()
    for _ in range(steps):
        step()
    rate = steps / (time.perf_counter() - start)
    print(f"{rate:.4f} {torch.get_num_threads()}")


def run_child(mode: str, args) -> tuple[float, int]:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("OMP_", "MKL_", "KMP_"))}
    if mode == "1 thread":
        env["OMP_NUM_THREADS"] = "1"
    cmd = [sys.executable, __file__, "--child", mode, "--steps", str(args.steps), "--size", args.size]
    out = subprocess.run(cmd + ["--batch", str(args.batch)], env=env, capture_output=True, text=True, check=True)
    rate, threads = out.stdout.split()[-2:]
    return float(rate), int(threads)


def start_load(n: int) -> list[subprocess.Popen]:
    spin = "x = 0\nwhile True:\n    x += 1\n"
    return [subprocess.Popen([sys.executable, "-c", spin]) for _ in range(n)]


def stop_load(procs: list[subprocess.Popen]) -> None:
    for p in procs:  # only the processes this bench started
        p.kill()
    for p in procs:
        p.wait()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=6)
    parser.add_argument("--size", default="96x128", help="HxW of the training crops (multiples of 32)")
    parser.add_argument("--batch", type=int, default=2)
    parser.add_argument("--load", type=int, default=None, help="busy processes beside the run (default: CPUs)")
    parser.add_argument("--child", choices=MODES, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    height, width = (int(v) for v in args.size.lower().split("x"))
    if args.child:
        child(args.child, args.steps, height, width, args.batch)
        return 0

    load = available_cpus() if args.load is None else args.load
    print(
        f"SML training, batch {args.batch} at {height}x{width}, {args.steps} steps after 1 warm-up; "
        f"{os.cpu_count()} CPUs, {available_cpus()} available to this process; load beside: {load} busy processes"
    )
    results = {}
    for loaded in (False, True):
        procs = start_load(load) if loaded else []
        try:
            time.sleep(1.0 if loaded else 0.0)
            before = os.getloadavg()[0]
            for mode in MODES:
                results[mode, loaded] = run_child(mode, args)
            print(f"{'loaded' if loaded else 'quiet'} runs: load average {before:.1f} -> {os.getloadavg()[0]:.1f}")
        finally:
            stop_load(procs)
    print(f"{'threads':<16} {'n':>3} {'quiet it/s':>11} {'loaded it/s':>12} {'loaded/quiet':>13}")
    for mode in MODES:
        (quiet, n), (busy, _) = results[mode, False], results[mode, True]
        print(f"{mode:<16} {n:>3} {quiet:>11.3f} {busy:>12.3f} {busy / quiet:>13.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(run_command("bench/threads.py", main))

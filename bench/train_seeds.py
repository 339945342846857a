"""The demo's train stage laid out two ways on a finished demo's cache: its seeds in rounds of one per CPU (the layout
before ``Demo.train_processes``) against all at once, one torch thread each either way. Prints the wall and CPU
seconds of each, side by side, and whether each seed's final weights are the same to the bit in both.

    .venv/bin/python bench/train_seeds.py DEMO_DIR [--steps 60] [--cpus N]

DEMO_DIR is a finished full `visynth demo` run: its `configs/train.yaml` and its cache are read, never written (the
trainings write under a temporary folder). ``--steps`` shortens each training (the demo's are 300); at a few steps the
worker processes' start-up, which costs more with three starting at once, outweighs the training (2 steps: +41 %
wall), so keep it at tens of steps or more. ``--cpus`` (default: the CPUs this process may use) sets the rounds' width.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import os
import sys
import tempfile
import time
from pathlib import Path

from visynth.base.cli import run_command


def _weights_digest(checkpoint: Path) -> str:
    import torch

    state = torch.load(checkpoint, map_location="cpu", weights_only=False)["state_dict"]
    digest = hashlib.sha256()
    for key in sorted(state):
        digest.update(key.encode())
        digest.update(state[key].cpu().numpy().tobytes())
    return digest.hexdigest()[:16]


def main(argv=None) -> int:
    from visynth.base.errors import InputError
    from visynth.base.parallel import run_jobs
    from visynth.base.threads import available_cpus
    from visynth.demo.pipeline import _cpu_seconds, _train_job  # what the demo's stage times and runs
    from visynth.training.cli import quiet_lightning
    from visynth.training.trainer import load_config

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("demo", type=Path, metavar="DEMO_DIR")
    parser.add_argument("--steps", type=int, default=60)
    parser.add_argument("--cpus", type=int, default=None)
    args = parser.parse_args(argv)
    path = args.demo / "configs" / "train.yaml"
    if not path.is_file():
        raise InputError(f"{path}: not found; expected a finished `visynth demo` run's train config")
    if args.steps < 1:
        raise InputError(f"--steps: expected an integer >= 1, got {args.steps}")
    config = load_config(path)
    config = dataclasses.replace(config, trainer=dataclasses.replace(config.trainer, max_steps=args.steps))
    seeds = [config.seed + k for k in range(3)]
    cpus = args.cpus or available_cpus()
    layouts = {f"rounds of {cpus}": cpus, "all at once": max(cpus, len(seeds))}
    rows = []
    with tempfile.TemporaryDirectory(prefix="visynth-train-seeds-") as tmp:
        for name, processes in layouts.items():
            jobs = [(config, seed, config.seed, Path(tmp, name, f"seed{seed}"), False) for seed in seeds]
            wall, cpu = time.perf_counter(), _cpu_seconds()
            runs = run_jobs(_train_job, jobs, processes, desc=name, progress=False, setup=quiet_lightning)
            wall, cpu = time.perf_counter() - wall, _cpu_seconds() - cpu
            rows.append((name, processes, wall, cpu, [_weights_digest(r["checkpoint"]) for r in runs]))
    print(f"{len(seeds)} seeds x {args.steps} steps of {path} on {cpus} CPUs, one torch thread per training")
    print(f"{'layout':<16}{'processes':>10}{'wall [s]':>10}{'CPU [s]':>10}  weights (sha256, per seed)")
    for name, processes, wall, cpu, digests in rows:
        print(f"{name:<16}{processes:>10}{wall:>10.1f}{cpu:>10.1f}  {' '.join(digests)}")
    base, new = rows
    same = base[4] == new[4]
    print(
        f"all at once: {100 * (new[2] / base[2] - 1):+.1f} % wall, {100 * (new[3] / base[3] - 1):+.1f} % CPU; "
        f"weights {'the same' if same else 'DIFFERENT'}; load average now: "
        + ", ".join(f"{v:.1f}" for v in os.getloadavg())
    )
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(run_command("bench/train_seeds.py", main))

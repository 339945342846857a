"""The demo's train stage laid out two ways on a finished demo's cache: its seeds in rounds of one per CPU (the layout
before ``Demo.train_processes``) against all at once, one torch thread each either way. Prints the wall and CPU
seconds of each, side by side, and whether each seed's final weights are the same to the bit in both.

    .venv/bin/python bench/train_seeds.py DEMO_DIR [--steps 60]

DEMO_DIR is a finished full `visynth demo` run: its `demo.json` (its seeds), `configs/train.yaml` and cache are read,
never written (the trainings write under a temporary folder). The two layouts are ``Demo.processes()`` and
``Demo.train_processes()`` on this machine's CPUs. ``--steps`` shortens each training (the demo's are 300); at a
few steps the worker processes' start-up, which costs more with three starting at once, outweighs the training
(2 steps: +41 % wall), so keep it at tens of steps or more.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import os
import sys
import tempfile
import time
from pathlib import Path

from visynth.base.cli import run_command


def _weights_digest(checkpoint: Path) -> str:
    from visynth.training.sml import read_checkpoint

    state = read_checkpoint(checkpoint)["state_dict"]
    digest = hashlib.sha256()
    for key in sorted(state):
        digest.update(key.encode())
        digest.update(state[key].cpu().numpy().tobytes())
    return digest.hexdigest()[:16]


def main(argv=None) -> int:
    from visynth.base.errors import InputError
    from visynth.base.parallel import run_jobs
    from visynth.demo.pipeline import _cpu_seconds, train_job  # what the demo's stage times and runs
    from visynth.demo.settings import Demo, DemoConfig
    from visynth.training.cli import quiet_lightning
    from visynth.training.trainer import load_config

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("demo", type=Path, metavar="DEMO_DIR")
    parser.add_argument("--steps", type=int, default=60)
    args = parser.parse_args(argv)
    path, record = args.demo / "configs" / "train.yaml", args.demo / "demo.json"
    for needed in (path, record):
        if not needed.is_file():
            raise InputError(f"{needed}: not found; expected a finished `visynth demo` run")
    if args.steps < 1:
        raise InputError(f"--steps: expected an integer >= 1, got {args.steps}")
    stored = json.loads(record.read_text())
    identity = stored["identity"]
    demo = Demo(DemoConfig(out=args.demo, profile=identity["profile"], seed=identity["seed"]), stored["settings"])
    config = load_config(path)
    config = dataclasses.replace(config, trainer=dataclasses.replace(config.trainer, max_steps=args.steps))
    seeds, cpus = demo.train_seeds(), demo.processes()
    layouts = {f"rounds of {cpus}": cpus, "all at once": demo.train_processes()}
    rows = []
    with tempfile.TemporaryDirectory(prefix="visynth-train-seeds-") as tmp:
        for name, processes in layouts.items():
            jobs = [(config, seed, demo.config.seed, Path(tmp, name, f"seed{seed}"), False) for seed in seeds]
            wall, cpu = time.perf_counter(), _cpu_seconds()
            runs = run_jobs(train_job, jobs, processes, desc=name, progress=False, setup=quiet_lightning)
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

"""frames/s of `visynth generate` at 640x480 (fast and default quality) beside the raw MuJoCo render rate
of the same frames, in one run, for each preset named (by default the furnished ``indoor`` worlds beside
the primitive ``indoor-basic`` rooms they replaced: the new worlds must stay within 2x of the old rate).
Usage: python bench/generate.py [--frames N] [--seeds S] [--presets indoor-basic,indoor] [--repeats R]
                                [--baseline TREE:PRESET]

``--baseline TREE:PRESET`` times PRESET as another checkout of visynth makes it (a ``git worktree`` of an
older commit, e.g. the one before the furnished worlds: ``git worktree add /tmp/old 0b727af^``, whose
``indoor`` preset is today's ``indoor-basic``), by TREE's own copy of this script in TREE's own environment
(``TREE/.venv``, made by ``bash TREE/scripts/setup.sh``) in a child process, and prints it first, as the row the
others are compared with ("vs first").

Each figure is over scenes 0..S-1 (5 by default): frames rendered over the seconds they took, all scenes together.
A furnished room's cost moves with what it holds (seed 0's 139 objects render at 1.7x the rate of seed 3's 410),
so one scene would say little about the family.

"raw" times only the renderer's render() calls for the sequence's own poses (RGB + depth + instance ids), with
the render settings generate uses (its default auto-exposure included);
"end to end" is the whole generate() call: scene, trajectory, renderer set-up (model, GL context, textures),
rendering, PNG/npy encoding (sim.sequence.writer.FrameWriter, off the render thread), atomic writes, meta.json.
Python's one-time imports (MuJoCo, Mesa's GL, Triton's LLVM) and the GL set-up of the process (the driver, and
the shader compile of the first MuJoCo context on the thread's shared GL context) are paid once per process
before either clock starts, and printed on their own line: without that, whichever run came first would
carry them. A dataset build pays them once per worker process, not per sequence.

The CPU columns (process CPU time: every thread, llvmpipe's and the frame writer's included) do not depend on
the machine's load. On a saturated machine the wall-clock ratio falls to the CPU ratio; on idle cores the
frame writer's encoding overlaps the render and the wall-clock ratio rises above it.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

from visynth.base.cli import run_command
from visynth.scenes.textures import clear_cache
from visynth.sim.generate import GenerateConfig, build_scene, generate
from visynth.sim.render.base import RenderSettings, open_renderer
from visynth.sim.sequence.reader import load_sequence


def warm_up_gl(preset: str) -> None:
    """Open and close one tiny renderer: the process's one-time GL costs, outside both clocks."""
    cfg = GenerateConfig(preset=preset, frames=1, width=64, height=48)
    r = open_renderer("mujoco", build_scene(cfg), cfg.camera(), RenderSettings("fast"))
    r.close()


def time_scene(cfg: GenerateConfig, repeats: int) -> np.ndarray:
    """One scene's (end-to-end s, its CPU s, raw render s, its CPU s), each the best of ``repeats``: the
    machine's other load only ever slows a run."""
    best = np.full(4, np.inf)
    for _ in range(repeats):
        with tempfile.TemporaryDirectory() as tmp:
            clear_cache()  # a new sequence draws its scene's textures (a dataset's scenes differ)
            t0, c0 = time.perf_counter(), time.process_time()
            generate(cfg, Path(tmp) / "seq", progress=False)
            e2e = (time.perf_counter() - t0, time.process_time() - c0)
            seq = load_sequence(Path(tmp) / "seq")
            r = open_renderer("mujoco", build_scene(cfg), cfg.camera(), cfg.render_settings())
            r.render(seq.poses[0])  # warm-up (context, textures upload)
            t0, c0 = time.perf_counter(), time.process_time()
            for T in seq.poses:
                r.render(T)
            raw = (time.perf_counter() - t0, time.process_time() - c0)
            r.close()
        best = np.minimum(best, [*e2e, *raw])
    return best


def time_preset(preset: str, quality: str, seeds: int, frames: int, repeats: int) -> list[float]:
    """(end-to-end s, its CPU s, raw render s, its CPU s) summed over scenes 0..seeds-1."""
    totals = np.zeros(4)
    for seed in range(seeds):
        cfg = GenerateConfig(
            preset=preset,
            trajectory="handheld",
            frames=frames,
            fps=10.0,
            width=640,
            height=480,
            seed=seed,
            quality=quality,
        )
        totals += time_scene(cfg, repeats)
    return totals.tolist()


def baseline_rows(spec: str, args) -> dict[str, list[float]]:
    """--baseline TREE:PRESET: TREE's copy of this script in TREE's environment, its seconds per quality."""
    tree, sep, preset = spec.rpartition(":")
    script, python = Path(tree, "bench", "generate.py"), Path(tree, ".venv", "bin", "python")
    if not sep or not script.is_file() or not python.is_file():
        raise SystemExit(
            f"--baseline {spec!r}: expected TREE:PRESET with TREE a visynth checkout set up by its scripts/setup.sh"
        )
    command = [str(python), str(script), "--presets", preset, "--json"]
    command += ["--seeds", str(args.seeds), "--frames", str(args.frames), "--repeats", str(args.repeats)]
    child = subprocess.run(command, capture_output=True, text=True)
    if child.returncode != 0:
        raise SystemExit(f"--baseline {spec!r}: the child run failed:\n{child.stderr[-2000:]}")
    return json.loads(child.stdout.strip().splitlines()[-1])[preset]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--presets", default="indoor-basic,indoor")
    ap.add_argument("--seeds", type=int, default=5, help="scenes per preset (seeds 0..S-1)")
    ap.add_argument("--repeats", type=int, default=1, help="runs of each scene; the best time of each is kept")
    ap.add_argument("--baseline", help="TREE:PRESET, another checkout's preset, timed first (see the docstring)")
    ap.add_argument("--json", action="store_true", help=argparse.SUPPRESS)  # the child's output to its parent
    args = ap.parse_args()
    presets = args.presets.split(",")
    rows: list[tuple[str, str, list[float]]] = []
    if args.baseline:  # first, while this process has imported no GL: the child pays its own set-up
        name = f"{args.baseline.rpartition(':')[2]} @ {Path(args.baseline.rpartition(':')[0]).name}"
        rows += [(name, q, t) for q, t in baseline_rows(args.baseline, args).items()]
    t0 = time.perf_counter()
    warm_up_gl(presets[0])
    imports = time.perf_counter() - t0
    load0 = os.getloadavg()[0]
    for preset in presets:
        for quality in ("fast", "default"):
            rows.append((preset, quality, time_preset(preset, quality, args.seeds, args.frames, args.repeats)))
    if args.json:
        print(json.dumps({p: {q: t for p_, q, t in rows if p_ == p} for p in presets}))
        return
    print(
        f"visynth generate, {', '.join(r[0] for r in rows[::2])}, 640x480, {args.seeds} scenes x {args.frames} "
        f"frames, best of {args.repeats} per scene, MUJOCO_GL={os.environ['MUJOCO_GL']}, {os.cpu_count()} CPUs"
    )
    print(
        f"{'preset':<22} {'quality':<8} {'raw render fps':>15} {'end-to-end fps':>15} {'ratio':>7} {'vs first':>9}   "
        f"{'CPU ms/frame: raw':>18} {'end to end':>11} {'ratio':>6}"
    )
    first: dict[str, float] = {}
    frames = args.frames * args.seeds
    for preset, quality, (e2e, e2e_cpu, raw, raw_cpu) in rows:
        first.setdefault(quality, frames / e2e)
        print(
            f"{preset:<22} {quality:<8} {frames / raw:>15.1f} {frames / e2e:>15.1f} {raw / e2e:>6.0%} "
            f"{frames / e2e / first[quality]:>8.0%}   "
            f"{raw_cpu / frames * 1e3:>18.1f} {e2e_cpu / frames * 1e3:>11.1f} {raw_cpu / e2e_cpu:>5.0%}"
        )
    print(f"one-time imports and GL set-up, per process, in neither figure: {imports:.2f} s")
    print(
        f"load average (1 min) at the start / end: {load0:.1f} / {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs "
        "(a shared machine: other jobs' load slows both figures)"
    )
    print(
        "goals: end to end >= 70% of the raw render rate at both qualities; "
        "each preset's end-to-end rate >= 50% of the first's"
    )


if __name__ == "__main__":
    sys.exit(run_command("bench/generate.py", main))

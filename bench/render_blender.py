"""s/frame of the Blender back-end at 640x480 (Cycles, 16 samples, with and without denoising) beside
MuJoCo on the same frames, in one run.  Usage: python bench/render_blender.py [--frames N] [--preset indoor]

Each renderer opens once, renders one warm-up frame (scene sync, kernel and texture loading; printed as
"first"), then the timed frames. Blender's s/frame includes its ground-truth pass (depth + ids, a 1-sample
ray cast), shown separately. "cpu s" is this process's CPU time per frame (user + system, all threads):
on a shared machine it is steadier than wall time. RSS after each renderer shows whether memory grows.
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import sys
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np

from visynth.base.cli import run_command
from visynth.scenes.families import make_scene
from visynth.sim.camera import PinholeCamera
from visynth.sim.motion import MotionSettings, generate_trajectory
from visynth.sim.render.base import RenderSettings, open_renderer


def rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def cpu_s() -> float:
    u = resource.getrusage(resource.RUSAGE_SELF)
    return u.ru_utime + u.ru_stime


def run(name: str, scene, camera, settings: RenderSettings, poses: np.ndarray) -> dict:
    t0 = time.perf_counter()
    r = open_renderer(name, scene, camera, settings)
    try:
        t_open = time.perf_counter() - t0
        t0 = time.perf_counter()
        r.render(poses[0])
        first = time.perf_counter() - t0
        times, truth, cpu = [], [], []
        for T in poses[1:]:
            t0, c0 = time.perf_counter(), cpu_s()
            r.render(T)
            times.append(time.perf_counter() - t0)
            cpu.append(cpu_s() - c0)
            truth.append(getattr(r, "last_seconds", {}).get("ground_truth", float("nan")))
        return dict(
            open=t_open,
            first=first,
            per_frame=float(np.mean(times)),
            cpu=float(np.mean(cpu)),
            truth=float(np.mean(truth)),
            rss=rss_mb(),
            device=getattr(r, "device", "EGL" if name == "mujoco" else "?"),
        )
    finally:
        r.close()


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=2, help="timed frames per renderer (plus one warm-up)")
    ap.add_argument("--preset", default="indoor")
    ap.add_argument("--samples", type=int, default=16)
    args = ap.parse_args()
    scene = make_scene(args.preset, 0)
    traj = generate_trajectory(scene, MotionSettings("handheld", 4.0), 0)
    poses = traj.poses(np.linspace(traj.t_start, traj.t_end, args.frames + 1))
    camera = PinholeCamera.default_for(640, 480)
    print(f"load average before: {os.getloadavg()[0]:.1f}")
    print(
        f"renderers at 640x480, {args.preset} scene, {args.frames} timed frames + 1 warm-up, "
        f"{os.cpu_count()} CPUs ({platform.processor() or platform.machine()}), MUJOCO_GL={os.environ['MUJOCO_GL']}"
    )
    rows = [
        ("mujoco (baseline, default quality)", "mujoco", RenderSettings("default")),
        (f"blender cycles {args.samples} spp", "blender", RenderSettings(samples=args.samples)),
        (f"blender cycles {args.samples} spp + denoise", "blender", RenderSettings(samples=args.samples, denoise=True)),
        ("blender workbench", "blender", RenderSettings(engine="workbench", samples=8)),
    ]
    print(
        f"{'renderer':<36} {'device':>6} {'open s':>7} {'first s':>8} {'s/frame':>8} "
        f"{'cpu s':>7} {'of it GT':>9} {'x mujoco':>9} {'RSS MB':>7}"
    )
    base = None
    for label, name, settings in rows:
        m = run(name, scene, camera, settings, poses)
        base = base or m["per_frame"]
        truth = "-" if np.isnan(m["truth"]) else f"{m['truth']:.3f}"
        print(
            f"{label:<36} {m['device']:>6} {m['open']:>7.2f} {m['first']:>8.2f} {m['per_frame']:>8.3f} "
            f"{m['cpu']:>7.2f} {truth:>9} {m['per_frame'] / base:>9.0f} {m['rss']:>7.0f}"
        )


if __name__ == "__main__":
    sys.exit(run_command("bench/render_blender.py", main))

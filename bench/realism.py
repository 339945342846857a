"""How real the worlds look, against NYUv2's rooms: the realism bands of issue 14, measured over 5 seeds,
indoor and outdoor, for both renderers, in one run; plus the time to build a scene.

    python bench/realism.py [--seeds 5] [--cycles-size 120x160] [--samples 8] [--tracker-frames 60]

Per seed: the sample job's hand-held trajectory (3 frames, 1 s apart, as the lead's check renders them).
MuJoCo renders at 640x480; Cycles (8 spp, denoised, auto-exposure + AgX) at a small size so the run takes
minutes on CPUs. The depth figures (edge density, instance shares and counts) are geometry: both renderers
see the same depth to <= 2 mm (tests/test_render_blender.py), so they are measured on the 640x480 MuJoCo
frames, where the band is defined; luminance, clipping and saturation are measured on each renderer's own
images. The metric code is the lead's reference check (the before-stop hook), unchanged.

``--tracker-frames N`` adds the sparse trackers on the indoor worlds: per seed, the hand-held trajectory's
first N frames at 30 Hz, 640x480, MuJoCo, seen through each camera of ``--tracker-hfov`` (the D435i's 63.8
degrees of the void-like preset, and 90); ``vins`` at 150 points and ``xivo`` at 1500 (the void-like
preset's densest set) count their reported points per frame, and the raw FAST corners (threshold 20, the
xivo detector's) per frame say how much texture the frames hold. xivo reports a track only once it is
``min_track_age`` frames old, so its first frames (the warm-up) are left out of its figures.
``--corner-materials`` (with ``--tracker-frames``) then says where the FAST corners come from: per material
class, its share of the indoor pixels and its corners per 10,000 of them. Each seed's line gives that
sequence's own depth-edge density, 5-largest share and instance count, and the geometric bands it misses.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import cv2
import numpy as np

from visynth.base.checks import parse_size
from visynth.base.cli import run_command
from visynth.sim.camera import PinholeCamera
from visynth.sim.generate import GenerateConfig, build_scene, make_trajectory
from visynth.sim.render.base import RenderSettings, open_renderer
from visynth.sim.sparse.trackers import XivoParams, make_tracker

BANDS = {  # issue 14's acceptance bands; NYUv2's figures beside them (docs/design.md §7)
    "edge": ("depth-edge density", ">= 0.01", "0.006-0.012"),
    "top5": ("5-largest-instance share", "<= 0.8", "cluttered"),
    "instances": ("instances per frame", ">= 20", "~24"),
    "lum": ("mean luminance", "0.3-0.6", "0.42"),
    "clip": ("clipped pixels", "<= 10 %", "2-10 %"),
    "sat": ("mean HSV saturation", "0.15-0.35", "0.27"),
}
GEOMETRIC_BANDS = {"edge": lambda v: v >= 0.01, "top5": lambda v: v <= 0.8, "instances": lambda v: v >= 20}


def photometric(rgb: np.ndarray) -> dict:
    """Luminance, clipped share, saturation of one uint8 RGB frame (the reference check's formulas)."""
    x = rgb / 255.0
    bgr = np.ascontiguousarray(rgb[..., ::-1])
    return {
        "lum": float((x @ [0.2126, 0.7152, 0.0722]).mean()),
        "clip": float(((x > 0.98).any(-1) | (x < 0.02).all(-1)).mean()),
        "sat": float(cv2.cvtColor(bgr, cv2.COLOR_BGR2HSV)[..., 1].mean() / 255),
    }


def geometric(depth: np.ndarray, seg: np.ndarray) -> dict:
    """Depth-edge density, 5-largest-instance share and instance count of one frame."""
    lap = cv2.Laplacian(np.log(np.maximum(depth, 1e-3)).astype(np.float32), cv2.CV_32F)
    c = np.sort(np.bincount(seg.ravel().astype(np.int64)))[::-1]
    return {
        "edge": float((np.abs(lap) > 0.1)[depth > 0].mean()),
        "top5": float(c[:5].sum() / seg.size),
        "instances": float((c > 0).sum()),
    }


def sequence_poses(preset: str, seed: int, frames: int = 3, fps: float = 1.0, fx: float | None = None):
    cfg = GenerateConfig(
        preset=preset, trajectory="handheld", frames=frames, fps=fps, width=640, height=480, seed=seed, fx=fx
    )
    t0 = time.perf_counter()
    scene = build_scene(cfg)
    build_s = time.perf_counter() - t0
    traj = make_trajectory(cfg, scene)
    poses = traj.poses(traj.t_start + np.arange(cfg.frames) / cfg.fps)
    return cfg, scene, poses, build_s


def tracker_counts(seed: int, frames: int, hfov_deg: float) -> dict[str, np.ndarray]:
    """Points per frame of vins (150) and xivo (1500), and raw FAST corners, on one indoor sequence."""
    fx = 320.0 / np.tan(np.radians(hfov_deg) / 2)
    cfg, scene, poses, _ = sequence_poses("indoor", seed, frames, 30.0, fx)
    K = cfg.camera().K
    vins, xivo = make_tracker("vins", {"max_features": 150}, K), make_tracker("xivo", {"max_features": 1500}, K)
    fast = cv2.FastFeatureDetector_create(threshold=XivoParams.fast_threshold)
    out: dict[str, list[int]] = {"vins": [], "xivo": [], "fast": []}
    r = open_renderer("mujoco", scene, cfg.camera(), cfg.render_settings())
    try:
        for T in poses:
            rgb = r.render(T).rgb
            out["vins"].append(len(vins.track(rgb)))
            out["xivo"].append(len(xivo.track(rgb)))
            out["fast"].append(len(fast.detect(cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY))))
    finally:
        r.close()
    warm = XivoParams.min_track_age - 1
    return {"vins": np.array(out["vins"]), "xivo": np.array(out["xivo"][warm:]), "fast": np.array(out["fast"])}


def print_trackers(seeds: int, frames: int, hfovs: list[float]) -> None:
    print(f"\nSparse trackers on the indoor worlds: {frames} frames at 30 Hz per seed, 640x480, MuJoCo")
    print(
        f"{'hfov':>6} {'seed':>5} {'vins >= 150':>12} {'vins median':>12} {'xivo median':>12} {'xivo max':>9} "
        f"{'xivo >= 1500':>13} {'FAST median':>12}"
    )
    for hfov in hfovs:
        share, xivo_med = [], []
        for seed in range(seeds):
            c = tracker_counts(seed, frames, hfov)
            share.append(np.mean(c["vins"] >= 150))
            xivo_med.append(np.median(c["xivo"]))
            print(
                f"{hfov:>6.1f} {seed:>5} {share[-1]:>12.0%} {np.median(c['vins']):>12.0f} {xivo_med[-1]:>12.0f} "
                f"{c['xivo'].max():>9} {np.mean(c['xivo'] >= 1500):>13.0%} {np.median(c['fast']):>12.0f}",
                flush=True,
            )
        print(
            f"{hfov:>6.1f} {'all':>5}: vins at 150 on > 50 % of frames in {sum(s > 0.5 for s in share)} of {seeds} "
            f"seeds; xivo median {np.median(xivo_med):.0f} points per frame"
        )


def print_corner_materials(seeds: int, frames: int) -> None:
    """Where FAST-20 corners come from: per material class, its share of the indoor frames' pixels and its
    corners per 10,000 of its pixels (every 11th of the first ``frames`` frames per seed, 63.8 degrees)."""
    fx = 320.0 / np.tan(np.radians(63.8) / 2)
    fast = cv2.FastFeatureDetector_create(threshold=XivoParams.fast_threshold)
    pixels: dict[str, int] = {}
    corners: dict[str, int] = {}
    for seed in range(seeds):
        cfg, scene, poses, _ = sequence_poses("indoor", seed, frames, 30.0, fx)
        # instance id k + 1 is object k; a material's name is its class and a number ("brick_3")
        names = ["background"] + [o.material.rsplit("_", 1)[0] for o in scene.objects]
        r = open_renderer("mujoco", scene, cfg.camera(), cfg.render_settings())
        try:
            for T in poses[::11]:
                f = r.render(T)
                ids, counts = np.unique(f.instance, return_counts=True)
                for i, c in zip(ids, counts):
                    pixels[names[i]] = pixels.get(names[i], 0) + int(c)
                for k in fast.detect(cv2.cvtColor(f.rgb, cv2.COLOR_RGB2GRAY)):
                    u, v = (min(int(round(x)), n - 1) for x, n in zip(k.pt, (f.rgb.shape[1], f.rgb.shape[0])))
                    name = names[f.instance[v, u]]
                    corners[name] = corners.get(name, 0) + 1
        finally:
            r.close()
    total, found = sum(pixels.values()), sum(corners.values())
    print(f"\nFAST-20 corners by material, indoor, {seeds} seeds, every 11th of {frames} frames, 63.8 deg, MuJoCo")
    print(f"{'material':<16}{'pixels':>9}{'corners / 10k px':>18}{'corners':>9}")
    for name, n in sorted(pixels.items(), key=lambda kv: -kv[1])[:20]:
        print(f"{name:<16}{n / total:>9.1%}{corners.get(name, 0) / n * 1e4:>18.1f}{corners.get(name, 0) / found:>9.1%}")


def render(renderer: str, scene, camera, poses, settings: RenderSettings):
    r = open_renderer(renderer, scene, camera, settings)
    try:
        return [r.render(T) for T in poses]
    finally:
        r.close()


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--cycles-size", default="120x160", help="HxW of the Cycles renders")
    ap.add_argument("--samples", type=int, default=8)
    ap.add_argument("--families", default="indoor,outdoor,indoor-basic")
    ap.add_argument("--no-cycles", action="store_true")
    ap.add_argument("--tracker-frames", type=int, default=0, help="frames per seed for the trackers (0: skip)")
    ap.add_argument("--tracker-hfov", default="63.8,90", help="horizontal fields of view (deg) for the trackers")
    ap.add_argument("--no-bands", action="store_true", help="only the trackers")
    ap.add_argument("--corner-materials", action="store_true", help="FAST corners per material (with the trackers)")
    args = ap.parse_args()
    if args.tracker_frames:
        print_trackers(args.seeds, args.tracker_frames, [float(v) for v in args.tracker_hfov.split(",")])
        if args.corner_materials:
            print_corner_materials(args.seeds, args.tracker_frames)
    if args.no_bands:
        return
    ch, cw = parse_size(args.cycles_size, "--cycles-size")
    rows = []
    for fam in args.families.split(","):
        figures: dict[str, list[float]] = {}
        build, compile_ = [], []
        for seed in range(args.seeds):
            cfg, scene, poses, build_s = sequence_poses(fam, seed)
            build.append(build_s)
            t0 = time.perf_counter()
            r = open_renderer("mujoco", scene, cfg.camera(), cfg.render_settings())
            compile_.append(time.perf_counter() - t0)
            frames = [r.render(T) for T in poses]
            r.close()
            shape = [geometric(f.depth, f.instance) for f in frames]
            for f, g in zip(frames, shape):
                for k, v in {**g, **photometric(f.rgb)}.items():
                    figures.setdefault(f"mujoco {k}", []).append(v)
            # This sequence's own geometry (the bands are set on the means over seeds; one sequence can miss).
            seq = {k: float(np.mean([g[k] for g in shape])) for k in shape[0]}
            missed = [k for k, within in GEOMETRIC_BANDS.items() if not within(seq[k])]
            if not args.no_cycles:
                cam = PinholeCamera(cw / 2, cw / 2, cw / 2, ch / 2, cw, ch)  # the same 90 degree hfov
                t0 = time.perf_counter()
                for f in render(
                    "blender",
                    scene,
                    cam,
                    poses[1:2],
                    RenderSettings(samples=args.samples, denoise=True, exposure="auto", seed=seed),
                ):
                    for k, v in photometric(f.rgb).items():
                        figures.setdefault(f"cycles {k}", []).append(v)
                figures.setdefault("cycles s/frame", []).append(time.perf_counter() - t0)
            print(
                f"  {fam} seed {seed}: {len(scene.objects)} objects, scene {build_s:.2f} s + MuJoCo compile "
                f"{compile_[-1]:.2f} s; this sequence: edge {seq['edge']:.4f}, top5 {seq['top5']:.2f}, "
                f"{seq['instances']:.0f} instances" + (f" (out of band: {', '.join(missed)})" if missed else ""),
                flush=True,
            )
        rows.append((fam, figures, build, compile_))
    print(
        f"\nRealism bands, {args.seeds} seeds x 3 frames (MuJoCo 640x480; Cycles {cw}x{ch}, {args.samples} spp, "
        f"denoised, auto-exposure + AgX, 1 frame per seed). Mean [min-max] over frames."
    )
    print(
        f"{'':<28}{'band':>11}{'NYUv2':>13}"
        + "".join(f"{f + ' ' + r:>24}" for f, _, _, _ in rows for r in ("mujoco", "cycles"))
    )
    for key, (label, band, nyu) in BANDS.items():
        line = f"{label:<28}{band:>11}{nyu:>13}"
        for _, figures, _, _ in rows:
            for r in ("mujoco", "cycles"):
                v = figures.get(f"{r} {key}") or (
                    figures.get(f"mujoco {key}") if key in ("edge", "top5", "instances") else None
                )
                if not v:
                    line += f"{'-':>24}"
                    continue
                scale = 100 if key == "clip" else 1
                fmt = ".0f" if key in ("instances", "clip") else ".4f" if key == "edge" else ".2f"
                line += f"{f'{np.mean(v) * scale:{fmt}} [{np.min(v) * scale:{fmt}}-{np.max(v) * scale:{fmt}}]':>24}"
        print(line)
    print("\nScene building (make_scene) and MuJoCo compile, s per scene (goal: building < 2 s):")
    for fam, figures, build, compile_ in rows:
        extra = (
            f", Cycles {np.mean(figures['cycles s/frame']):.1f} s/frame incl. opening"
            if "cycles s/frame" in figures
            else ""
        )
        print(
            f"  {fam:<14} build {np.mean(build):.2f} (max {np.max(build):.2f}), compile {np.mean(compile_):.2f}{extra}"
        )


if __name__ == "__main__":
    sys.exit(run_command("bench/realism.py", main))

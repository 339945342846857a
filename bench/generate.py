"""frames/s of `visynth generate` at 640x480 (fast and default quality) beside the raw MuJoCo render rate
of the same frames, in one run, for each preset named (by default the furnished ``indoor`` worlds beside
the primitive ``indoor-basic`` rooms they replaced: the new worlds must stay within 2x of the old rate).
Usage: python bench/generate.py [--frames N] [--presets indoor-basic,indoor]

"raw" times only the renderer's render() calls for the sequence's own poses (RGB + depth + instance ids);
"end to end" is the whole generate() call: scene, trajectory, rendering, PNG/npy encoding, atomic writes.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sim.generate import GenerateConfig, build_scene, generate  # noqa: E402
from sim.render.base import RenderSettings, open_renderer  # noqa: E402
from sim.sequence import load_sequence  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--presets", default="indoor-basic,indoor")
    args = ap.parse_args()
    presets = args.presets.split(",")
    print(f"visynth generate, {', '.join(presets)}, 640x480, {args.frames} frames, MUJOCO_GL={os.environ['MUJOCO_GL']}, "
          f"{os.cpu_count()} CPUs")
    print(f"{'preset':<14} {'quality':<8} {'raw render fps':>15} {'end-to-end fps':>15} {'ratio':>7} {'vs first':>9}")
    first: dict[str, float] = {}
    for preset in presets:
        for quality in ("fast", "default"):
            cfg = GenerateConfig(preset=preset, trajectory="handheld", frames=args.frames, fps=10.0,
                                 width=640, height=480, seed=0, quality=quality)
            with tempfile.TemporaryDirectory() as tmp:
                t0 = time.perf_counter()
                generate(cfg, Path(tmp) / "seq", progress=False)
                e2e = args.frames / (time.perf_counter() - t0)
                seq = load_sequence(Path(tmp) / "seq")
                r = open_renderer("mujoco", build_scene(cfg), cfg.camera(), RenderSettings(quality))
                r.render(seq.poses[0])  # warm-up (context, textures upload)
                t0 = time.perf_counter()
                for T in seq.poses:
                    r.render(T)
                raw = len(seq.poses) / (time.perf_counter() - t0)
                r.close()
            first.setdefault(quality, e2e)
            print(f"{preset:<14} {quality:<8} {raw:>15.1f} {e2e:>15.1f} {e2e / raw:>6.0%} {e2e / first[quality]:>8.0%}")
    print("goals: end to end >= 40% of the raw render rate; each preset's end-to-end rate >= 50% of the first's")


if __name__ == "__main__":
    main()

"""train-mono speed at 256x320: inference ms (batch 1) and training samples/s (forward, SSI + gradient loss,
backward, AdamW at batch 8), for MiDaS-small and a small CPU encoder, beside the loader's samples/s (cached
frames with the full augmentation: scale-crop, flip, exposure, saturation, sensor noise, blur; 0 and 2 workers).
The loader must outrun the step it feeds.

    .venv/bin/python bench/mono.py [--repeats 5] [--threads N] [--small mobilenetv3_small_100:32]

Runs on the CPU, and on CUDA too when torch.cuda.is_available() (fp32, and fp16 autocast for training there).
Weights are random (timing does not depend on them). The loader reads a TartanAir-layout folder of 256x320
random frames written to a temporary folder and cached by training.mono_train.build_mono_cache.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
import torch  # noqa: E402

from bench.sml import time_ms  # noqa: E402
from training.losses import ssi_loss  # noqa: E402
from training.mono import MidasNetConfig, MidasSmall  # noqa: E402

HEIGHT, WIDTH = 256, 320
BATCH = 8


def networks(small: str) -> dict[str, MidasNetConfig]:
    encoder, _, features = small.partition(":")
    return {
        "MiDaS-small (tf_efficientnet_lite3, 64)": MidasNetConfig(),
        f"small ({encoder}, {features or 64})": MidasNetConfig(encoder, int(features or 64)),
    }


def bench_network(config: MidasNetConfig, device: str, repeats: int) -> tuple[float, float, float | None]:
    """(inference ms, training samples/s fp32, training samples/s fp16 autocast or None)."""
    torch.manual_seed(0)
    network = MidasSmall(config).to(device)
    x1 = torch.randn(1, 3, HEIGHT, WIDTH, device=device)
    network.eval()
    with torch.inference_mode():
        infer_ms, _ = time_ms(lambda: network(x1), device, warmup=2, repeats=repeats)
    network.train()
    optimizer = torch.optim.AdamW(network.parameters(), lr=1e-4)
    x = torch.randn(BATCH, 3, HEIGHT, WIDTH, device=device)
    target = 0.1 + torch.rand(BATCH, HEIGHT, WIDTH, device=device)
    valid = torch.rand(BATCH, HEIGHT, WIDTH, device=device) > 0.1

    def step(amp: bool):
        def run():
            with torch.autocast("cuda", dtype=torch.float16, enabled=amp):
                loss = ssi_loss(network(x), target, valid).total
            loss.backward()
            optimizer.step()
            optimizer.zero_grad(set_to_none=True)

        return run

    fp32_ms, _ = time_ms(step(False), device, warmup=1, repeats=max(2, repeats // 2))
    fp16 = None
    if device == "cuda":
        fp16_ms, _ = time_ms(step(True), device, warmup=2, repeats=repeats)
        fp16 = 1000.0 * BATCH / fp16_ms
    return infer_ms, 1000.0 * BATCH / fp32_ms, fp16


def bench_loader(tmp: Path, workers: int, batches: int = 6) -> float:
    import cv2

    from training.mono_train import AugmentConfig, MonoFrames, MonoSource, build_mono_cache

    root = tmp / "frames"
    if not root.exists():
        rng = np.random.default_rng(0)
        seq = root / "bench" / "Easy" / "P000"
        (seq / "image_left").mkdir(parents=True)
        (seq / "depth_left").mkdir(parents=True)
        n = BATCH * batches
        for i in range(n):
            image = rng.integers(0, 256, (HEIGHT, WIDTH, 3), np.uint8)
            cv2.imwrite(str(seq / "image_left" / f"{i:06d}_left.png"), image)
            depth = (1 + 4 * rng.random((HEIGHT, WIDTH))).astype(np.float32)
            np.save(seq / "depth_left" / f"{i:06d}_left_depth.npy", depth)
        np.savetxt(seq / "pose_left.txt", np.tile([0, 0, 0, 0, 0, 0, 1.0], (n, 1)))
    path = build_mono_cache(MonoSource("tartanair", str(root)), tmp / "cache", None, (0.1, 80.0), progress=False)
    frames = MonoFrames([path], (HEIGHT, WIDTH), AugmentConfig())
    loader = torch.utils.data.DataLoader(frames, batch_size=BATCH, shuffle=True, num_workers=workers)
    for _ in loader:  # warm-up epoch (worker start, file handles)
        break
    start = time.perf_counter()
    count = sum(batch["x"].shape[0] for batch in loader)
    return count / (time.perf_counter() - start)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--threads", type=int, default=None, help="torch CPU threads (default: torch's choice)")
    parser.add_argument("--small", default="mobilenetv3_small_100:32", help="ENCODER:FEATURES of the small network")
    args = parser.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    devices = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])
    print(
        f"train-mono at {HEIGHT}x{WIDTH}, batch {BATCH} for training; torch {torch.__version__}, "
        f"{torch.get_num_threads()} CPU thread(s)"
    )
    print(f"{'device':6} {'network':44} {'infer ms':>9} {'train samples/s':>16} {'fp16 samples/s':>15}")
    step_rates = {}
    for device in devices:
        for name, config in networks(args.small).items():
            infer_ms, rate, fp16 = bench_network(config, device, args.repeats)
            step_rates[(device, name)] = rate
            fp16_text = f"{fp16:15.1f}" if fp16 is not None else f"{'-':>15}"
            print(f"{device:6} {name:44} {infer_ms:9.1f} {rate:16.2f} {fp16_text}", flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        for workers in (0, 2):
            rate = bench_loader(Path(tmp), workers)
            fastest = max(step_rates.items(), key=lambda kv: kv[1])
            verdict = "keeps up with" if rate >= fastest[1] else "is slower than"
            print(
                f"loader, {workers} worker(s): {rate:7.1f} samples/s (augmented 256x320 crops); it {verdict} the "
                f"fastest step above ({fastest[0][1]} on {fastest[0][0]}: {fastest[1]:.1f} samples/s)",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

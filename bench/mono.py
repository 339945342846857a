"""train-mono speed at 256x320: inference ms (batch 1) and training samples/s (forward, SSI + gradient loss,
backward, AdamW at batch 8), for MiDaS-small and a small CPU encoder, beside the loader's samples/s (cached
frames with the full augmentation: scale-crop, flip, exposure, saturation, sensor noise, blur; 0 and 2 workers).
The loader must outrun the step it feeds.

    .venv/bin/python bench/mono.py [--repeats 5] [--threads N] [--networks ENC:FEAT,...] [--size HxW] [--batch N]
                                   [--channels-last] [--no-loader]

Runs on the CPU, and on CUDA too when torch.cuda.is_available() (fp32, and fp16 autocast for training there).
Weights are random (timing does not depend on them). The loader reads a TartanAir-layout folder of 256x320
random frames written to a temporary folder and cached by training.mono.cache.build_mono_cache.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from visynth.base.checks import parse_size
from visynth.base.cli import run_command
from visynth.eval.bench_pipeline import time_ms
from visynth.training.losses import ssi_loss
from visynth.training.mono.cache import build_mono_cache
from visynth.training.mono.config import AugmentConfig, MonoSource
from visynth.training.mono.dataset import MonoFrames
from visynth.training.mono.network import MidasNetConfig, MidasSmall

HEIGHT, WIDTH = 256, 320
BATCH = 8


def networks(specs: str) -> dict[str, MidasNetConfig]:
    """ "ENCODER:FEATURES,..." -> {label: config}; tf_efficientnet_lite3:64 is MiDaS-small."""
    out = {}
    for spec in specs.split(","):
        encoder, _, features = spec.strip().partition(":")
        config = MidasNetConfig(encoder, int(features or 64))
        out[f"{'MiDaS-small' if config.is_official else 'small'} ({encoder}, {config.features})"] = config
    return out


def bench_network(
    config: MidasNetConfig,
    device: str,
    repeats: int,
    size: tuple[int, int] = (HEIGHT, WIDTH),
    batch: int = BATCH,
    channels_last: bool = False,
) -> tuple[float, float, float | None]:
    """(inference ms at batch 1, training samples/s fp32, training samples/s fp16 autocast or None)."""
    torch.manual_seed(0)
    height, width = size
    memory = torch.channels_last if channels_last else torch.contiguous_format
    network = MidasSmall(config).to(device).to(memory_format=memory)
    x1 = torch.randn(1, 3, height, width, device=device).contiguous(memory_format=memory)
    network.eval()
    with torch.inference_mode():
        infer_ms, _ = time_ms(lambda: network(x1), device, warmup=2, repeats=repeats)
    network.train()
    optimizer = torch.optim.AdamW(network.parameters(), lr=1e-4, fused=device in ("cpu", "cuda"))
    x = torch.randn(batch, 3, height, width, device=device).contiguous(memory_format=memory)
    target = 0.1 + torch.rand(batch, height, width, device=device)
    valid = torch.rand(batch, height, width, device=device) > 0.1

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
        fp16 = 1000.0 * batch / fp16_ms
    return infer_ms, 1000.0 * batch / fp32_ms, fp16


def bench_loader(
    tmp: Path, workers: int, size: tuple[int, int] = (HEIGHT, WIDTH), batch: int = BATCH, batches: int = 6
) -> float:
    import cv2

    height, width = size
    root = tmp / f"frames-{height}x{width}-{batch}"
    if not root.exists():
        rng = np.random.default_rng(0)
        seq = root / "bench" / "Easy" / "P000"
        (seq / "image_left").mkdir(parents=True)
        (seq / "depth_left").mkdir(parents=True)
        n = batch * batches
        for i in range(n):
            image = rng.integers(0, 256, (height, width, 3), np.uint8)
            cv2.imwrite(str(seq / "image_left" / f"{i:06d}_left.png"), image)
            depth = (1 + 4 * rng.random((height, width))).astype(np.float32)
            np.save(seq / "depth_left" / f"{i:06d}_left_depth.npy", depth)
        np.savetxt(seq / "pose_left.txt", np.tile([0, 0, 0, 0, 0, 0, 1.0], (n, 1)))
    path = build_mono_cache(MonoSource("tartanair", str(root)), tmp / "cache", None, (0.1, 80.0), progress=False)
    frames = MonoFrames([path], (height, width), AugmentConfig())
    loader = torch.utils.data.DataLoader(frames, batch_size=batch, shuffle=True, num_workers=workers)
    for _ in loader:  # warm-up epoch (worker start, file handles)
        break
    start = time.perf_counter()
    count = sum(batch["x"].shape[0] for batch in loader)
    return count / (time.perf_counter() - start)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--threads", type=int, default=None, help="torch CPU threads (default: torch's choice)")
    parser.add_argument(
        "--networks",
        default="tf_efficientnet_lite3:64,mobilenetv3_small_100:32",
        help="comma-separated ENCODER:FEATURES (any timm encoder; tf_efficientnet_lite3:64 is MiDaS-small)",
    )
    parser.add_argument("--size", default=f"{HEIGHT}x{WIDTH}", help="HxW of the frames (multiples of 32)")
    parser.add_argument("--batch", type=int, default=BATCH, help="training batch size")
    parser.add_argument("--channels-last", action="store_true", help="channels_last memory format for the network")
    parser.add_argument("--no-loader", action="store_true", help="skip the loader rows")
    args = parser.parse_args(argv)
    height, width = parse_size(args.size, "--size", multiple=32)
    if args.threads:
        torch.set_num_threads(args.threads)
    devices = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])
    print(
        f"train-mono at {height}x{width}, batch {args.batch} for training; torch {torch.__version__}, "
        f"{torch.get_num_threads()} CPU thread(s), {'channels_last' if args.channels_last else 'contiguous'}"
    )
    print(f"{'device':6} {'network':44} {'infer ms':>9} {'train samples/s':>16} {'fp16 samples/s':>15}")
    step_rates = {}
    for device in devices:
        for name, config in networks(args.networks).items():
            infer_ms, rate, fp16 = bench_network(
                config, device, args.repeats, (height, width), args.batch, args.channels_last
            )
            step_rates[(device, name)] = rate
            fp16_text = f"{fp16:15.1f}" if fp16 is not None else f"{'-':>15}"
            print(f"{device:6} {name:44} {infer_ms:9.1f} {rate:16.2f} {fp16_text}", flush=True)
    if args.no_loader:
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        for workers in (0, 2):
            rate = bench_loader(Path(tmp), workers, (height, width), args.batch)
            fastest = max(step_rates.items(), key=lambda kv: kv[1])
            verdict = "keeps up with" if rate >= fastest[1] else "is slower than"
            print(
                f"loader, {workers} worker(s): {rate:7.1f} samples/s (augmented {height}x{width} crops); it "
                f"{verdict} the fastest step above ({fastest[0][1]} on {fastest[0][0]}: {fastest[1]:.1f} samples/s)",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    sys.exit(run_command("bench/mono.py", main))

"""SML inference time at 384x288 (batch 1, after warm-up), beside MiDaS small (the mono network) at the same size;
then the training data path: cached-frame DataLoader throughput beside the training step it feeds.

    .venv/bin/python bench/sml.py [--repeats 20] [--warmup 5] [--threads N] [--skip-training]

The training part renders two small visynth sequences (384x288, uniform 150-point sparse depth), runs the
precompute (simulated stand-in mono depth, GA, scaffolding -> HDF5), and times samples/s of the DataLoader
(random crops + flips, 0 and 2 workers) against samples/s of a full training step (forward, loss, backward,
AdamW) at batch 4 on 288x384 crops.

Runs on the CPU, and on CUDA too when torch.cuda.is_available() (fp32 and fp16 autocast there). Weights are
random (timing does not depend on them); MiDaS small gets 3 ImageNet-normalised channels, SML its 2 inputs.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import torch  # noqa: E402

from training.mono import midas_small_network  # noqa: E402
from training.sml import ScaleMapLearner  # noqa: E402

WIDTH, HEIGHT = 384, 288


def time_ms(run, device: str, warmup: int, repeats: int) -> tuple[float, float]:
    """Median and minimum milliseconds per call."""
    def sync():
        if device == "cuda":
            torch.cuda.synchronize()

    for _ in range(warmup):
        run()
    sync()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        run()
        sync()
        times.append(1000.0 * (time.perf_counter() - start))
    return statistics.median(times), min(times)


def bench_device(device: str, amp: bool, warmup: int, repeats: int) -> list[tuple[str, float, float]]:
    torch.manual_seed(0)
    sml = ScaleMapLearner().eval().to(device)
    midas = midas_small_network().eval().to(device)
    x = torch.rand(1, 2, HEIGHT, WIDTH, device=device)
    ga_inv = 0.2 + torch.rand(1, 1, HEIGHT, WIDTH, device=device)
    rgb = torch.randn(1, 3, HEIGHT, WIDTH, device=device)

    def context():
        return torch.autocast("cuda", dtype=torch.float16) if amp else torch.autocast(device, enabled=False)

    def run_sml():
        with torch.inference_mode(), context():
            sml(x, ga_inv)

    def run_midas():
        with torch.inference_mode(), context():
            midas(rgb)

    return [
        ("SML (2 inputs, 21.3 M)", *time_ms(run_sml, device, warmup, repeats)),
        ("MiDaS small (mono)", *time_ms(run_midas, device, warmup, repeats)),
    ]


def bench_training(device: str, batch: int = 4, steps: int = 6) -> None:
    import tempfile

    from sim.generate import GenerateConfig, generate
    from training.cache import CachedFrames, PrecomputeSpec, precompute
    from training.data import DataConfig
    from training.mono import MonoChoice
    from training.sources import SourceConfig
    from training.losses import sml_loss
    from training.sml import InputSpec

    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "seqs"
        for seed in (0, 1):
            generate(GenerateConfig(preset="indoor", frames=16, fps=10.0, width=WIDTH, height=HEIGHT, seed=seed,
                                    quality="fast", sparse=("uniform:150:gt",)), root / f"seq{seed}", progress=False)
        data = DataConfig(train=SourceConfig(kind="visynth", root=str(root), sparse="uniform_150_gt"),
                          mono=MonoChoice("simulated"), cache_dir=str(Path(tmp) / "cache"),
                          train_size=(HEIGHT, WIDTH), batch_size=batch, num_workers=0)
        start = time.perf_counter()
        report = precompute(PrecomputeSpec.from_config(data, (0.1, 80.0), 0), data.cache_dir, progress=False)
        frames = len(CachedFrames(report.path, "train", InputSpec.parse("ga_depth,scaffolding"), (HEIGHT, WIDTH)))
        print(f"precompute (stand-in mono + GA + scaffolding -> HDF5): {frames / (time.perf_counter() - start):.1f} frames/s")
        dataset = CachedFrames(report.path, "train", InputSpec.parse("ga_depth,scaffolding"), (HEIGHT, WIDTH), augment=True)
        for workers in (0, 2):
            loader = torch.utils.data.DataLoader(dataset, batch_size=batch, shuffle=True, num_workers=workers,
                                                 persistent_workers=workers > 0)
            for _ in loader:  # warm-up epoch (and worker start-up)
                pass
            start, n = time.perf_counter(), 0
            for _ in range(3):
                for b in loader:
                    n += b["x"].shape[0]
            print(f"data loader, {workers} workers: {n / (time.perf_counter() - start):8.1f} samples/s")
        model = ScaleMapLearner().train().to(device)
        optimizer = torch.optim.AdamW(model.parameters(), lr=5e-4, betas=(0.9, 0.999), weight_decay=1e-3)
        loader = torch.utils.data.DataLoader(dataset, batch_size=batch, shuffle=True, num_workers=0)
        batches = [next(iter(loader)) for _ in range(2)]

        def step(b):
            inv, _ = model(b["x"].to(device), b["ga_inv"].to(device))
            loss = sml_loss(inv, b["target_inv"].to(device), b["target_valid"].to(device)).total
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()

        step(batches[0])
        start = time.perf_counter()
        for k in range(steps):
            step(batches[k % 2])
        if device == "cuda":
            torch.cuda.synchronize()
        seconds = (time.perf_counter() - start) / steps
        print(f"training step ({device}, batch {batch}, {HEIGHT}x{WIDTH}): {1000 * seconds:8.1f} ms = "
              f"{batch / seconds:8.1f} samples/s  (the loader must beat this to keep the step fed)")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--warmup", type=int, default=5)
    parser.add_argument("--threads", type=int, default=None, help="CPU threads (default: torch's choice)")
    parser.add_argument("--skip-training", action="store_true", help="only the inference timings")
    args = parser.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)

    settings = [("cpu", False)]
    if torch.cuda.is_available():
        settings += [("cuda", False), ("cuda", True)]
    print(f"SML inference at {WIDTH}x{HEIGHT}, batch 1, median (min) of {args.repeats} after {args.warmup} warm-up")
    print(f"torch {torch.__version__}; CPU threads {torch.get_num_threads()}"
          + (f"; GPU {torch.cuda.get_device_name(0)}" if torch.cuda.is_available() else "; no GPU"))
    print(f"{'device':<12} {'network':<26} {'ms/frame':>10} {'min ms':>8} {'fps':>7}")
    for device, amp in settings:
        rows = bench_device(device, amp, args.warmup, args.repeats)
        name = f"{device}{' fp16' if amp else ' fp32'}"
        for network, median, fastest in rows:
            print(f"{name:<12} {network:<26} {median:>10.2f} {fastest:>8.2f} {1000.0 / median:>7.1f}")
        ratio = rows[0][1] / rows[1][1]
        print(f"{name:<12} {'SML / MiDaS small':<26} {ratio:>10.2f}x")
    if not args.skip_training:
        print()
        bench_training("cuda" if torch.cuda.is_available() else "cpu")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""SML inference time at 384x288 (batch 1, after warm-up): VI-Depth's released forward (the baseline), our network
as built, our prediction path's network (training.inputs.inference_network: BatchNorm folded, channels-last), the
same network on ONNX Runtime (training.onnx.OnnxSml, what `--runtime onnx` runs; CPU only), beside it the plain
export without training.onnx.export_graph's rewrite, and OpenVINO on the same ONNX model (when openvino is
installed); beside MiDaS small (the mono network) at the same size; then the training data path: cached-frame
DataLoader throughput beside the training step it feeds.

    .venv/bin/python bench/sml.py [--repeats 20] [--warmup 5] [--threads N] [--skip-training] [--profile-onnx]

Threads: ``--threads`` or base.threads' default (the CPUs this process may use), for torch, ONNX Runtime and
OpenVINO alike. The ratio columns are each SML's median wall-clock time, and median CPU time, over the released
code's (the issue's goal for ONNX Runtime: <= 0.5x); on a shared machine the CPU time is the steadier figure.

The baseline re-implements VI-Depth's ``MidasNet_small_videpth`` forward as released (modules/midas): the encoder
from gen-efficientnet (``geffnet``, ``exportable=True``, which is what its torch.hub call builds), the MiDaS
decoder blocks with their activation modules and FloatFunctional adds, and its head. It loads our network's
random weights (the keys are the same), and the bench checks that it returns the same depth and scales before
timing. The three networks are timed interleaved on the same input with the same threads, so load on the
machine biases none of them. (geffnet is the optional `bench` extra: pip install geffnet.)

The training part renders two small visynth sequences (384x288, uniform 150-point sparse depth), runs the
precompute (simulated stand-in mono depth, GA, scaffolding -> HDF5) and the precompute of a 3-source mix (the
stand-in run once per frame, beside once per source as before), and times samples/s of the DataLoader
(random crops + flips, 0 and 2 workers) against samples/s of a full training step (forward, loss, backward,
AdamW) at batch 4 on 288x384 crops.

Runs on the CPU, and on CUDA too when torch.cuda.is_available() (fp32 and fp16 autocast there). Weights are
random (timing does not depend on them); MiDaS small gets 3 ImageNet-normalised channels, SML its 2 inputs.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import torch
from torch import nn
from torch.nn import functional as F

from visynth.base.cli import run_command
from visynth.base.threads import configure_threads
from visynth.sim.generate import GenerateConfig, generate
from visynth.training.cache import CachedFrames, PrecomputeSpec, precompute
from visynth.training.data import DataConfig
from visynth.training.inputs import inference_network
from visynth.training.losses import sml_loss
from visynth.training.mono.network import midas_small_network
from visynth.training.mono.spec import MonoChoice
from visynth.training.onnx import OnnxSml
from visynth.training.sml import InputSpec, ScaleMapLearner
from visynth.training.sources import SourceConfig

WIDTH, HEIGHT = 384, 288


class _ResidualConvUnit(nn.Module):
    """MiDaS ResidualConvUnit_custom (bn=False): activation, conv, activation, conv, FloatFunctional add."""

    def __init__(self, features: int, activation: nn.Module) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(features, features, 3, 1, 1, bias=True)
        self.conv2 = nn.Conv2d(features, features, 3, 1, 1, bias=True)
        self.activation = activation
        self.skip_add = torch.ao.nn.quantized.FloatFunctional()

    def forward(self, x):
        out = self.conv2(self.activation(self.conv1(self.activation(x))))
        return self.skip_add.add(out, x)


class _FeatureFusionBlock(nn.Module):
    """MiDaS FeatureFusionBlock_custom (deconv=False, bn=False, expand, align_corners=True)."""

    def __init__(self, features: int, activation: nn.Module, expand: bool) -> None:
        super().__init__()
        out_features = features // 2 if expand else features
        self.out_conv = nn.Conv2d(features, out_features, 1, 1, 0, bias=True)
        self.resConfUnit1 = _ResidualConvUnit(features, activation)
        self.resConfUnit2 = _ResidualConvUnit(features, activation)
        self.skip_add = torch.ao.nn.quantized.FloatFunctional()

    def forward(self, *xs):
        output = xs[0]
        if len(xs) == 2:
            output = self.skip_add.add(output, self.resConfUnit1(xs[1]))
        output = self.resConfUnit2(output)
        output = F.interpolate(output, scale_factor=2, mode="bilinear", align_corners=True)
        return self.out_conv(output)


class _Interpolate(nn.Module):
    def forward(self, x):
        return F.interpolate(x, scale_factor=2, mode="bilinear", align_corners=False)


class ViDepthSml(nn.Module):
    """VI-Depth's released SML forward (MidasNet_small_videpth), for timing beside ours."""

    def __init__(self, in_channels: int = 2, min_pred: float = 0.1, max_pred: float = 8.0) -> None:
        import geffnet

        super().__init__()
        self.min_pred, self.max_pred = min_pred, max_pred
        self.first = nn.Sequential(nn.Conv2d(in_channels, 3, 3, 1, 1), nn.BatchNorm2d(3), nn.ReLU())
        effnet = geffnet.create_model("tf_efficientnet_lite3", pretrained=False, exportable=True)
        self.pretrained = nn.Module()
        self.pretrained.layer1 = nn.Sequential(effnet.conv_stem, effnet.bn1, effnet.act1, *effnet.blocks[0:2])
        self.pretrained.layer2 = nn.Sequential(*effnet.blocks[2:3])
        self.pretrained.layer3 = nn.Sequential(*effnet.blocks[3:5])
        self.pretrained.layer4 = nn.Sequential(*effnet.blocks[5:7])
        features = 64
        self.scratch = nn.Module()
        for n, (cin, cout) in enumerate(zip((32, 48, 136, 384), (64, 128, 256, 512)), start=1):
            setattr(self.scratch, f"layer{n}_rn", nn.Conv2d(cin, cout, 3, 1, 1, bias=False))
        self.scratch.activation = nn.ReLU(False)
        for n, width in zip((4, 3, 2), (512, 256, 128)):
            setattr(self.scratch, f"refinenet{n}", _FeatureFusionBlock(width, self.scratch.activation, expand=True))
        self.scratch.refinenet1 = _FeatureFusionBlock(features, self.scratch.activation, expand=False)
        self.scratch.output_conv = nn.Module()
        self.scratch.output_conv.output_conv = nn.Sequential(
            nn.Conv2d(features, features // 2, 3, 1, 1),
            _Interpolate(),
            nn.Conv2d(features // 2, 32, 3, 1, 1),
            self.scratch.activation,
            nn.Conv2d(32, 1, 1, 1, 0),
            nn.Identity(),
            nn.Identity(),
        )

    def forward(self, x, d):
        x = self.first(x)
        layer_1 = self.pretrained.layer1(x)
        layer_2 = self.pretrained.layer2(layer_1)
        layer_3 = self.pretrained.layer3(layer_2)
        layer_4 = self.pretrained.layer4(layer_3)
        path_4 = self.scratch.refinenet4(self.scratch.layer4_rn(layer_4))
        path_3 = self.scratch.refinenet3(path_4, self.scratch.layer3_rn(layer_3))
        path_2 = self.scratch.refinenet2(path_3, self.scratch.layer2_rn(layer_2))
        path_1 = self.scratch.refinenet1(path_2, self.scratch.layer1_rn(layer_1))
        scales = F.relu(1.0 + self.scratch.output_conv.output_conv(path_1))
        pred = torch.clamp(d * scales, 1.0 / self.max_pred, 1.0 / self.min_pred)
        return pred, scales


class OpenVinoSml:
    """The ONNX model OnnxSml runs, compiled by OpenVINO's CPU plugin (fp32, latency hint, one stream, the same
    threads), called like the torch network; for timing beside ONNX Runtime."""

    def __init__(self, model_bytes: bytes, threads: int) -> None:
        import openvino

        core = openvino.Core()
        config = {
            "INFERENCE_NUM_THREADS": threads,
            "NUM_STREAMS": 1,
            "PERFORMANCE_HINT": "LATENCY",
            "INFERENCE_PRECISION_HINT": "f32",  # no bf16/f16 down-casting: the same numbers as ONNX Runtime
        }
        self.compiled = core.compile_model(core.read_model(model_bytes, b""), "CPU", config)
        self.request = self.compiled.create_infer_request()

    def __call__(self, x, ga_inv):
        out = self.request.infer({"inputs": x.numpy(), "ga_inverse_depth": ga_inv.numpy()})
        return tuple(torch.from_numpy(out[self.compiled.output(name)].copy()) for name in ("inverse_depth", "scales"))


def openvino_sml(model_bytes: bytes):
    """OpenVINO on the exported SML, or None (and a line saying so) when openvino is not installed."""
    try:
        return OpenVinoSml(model_bytes, torch.get_num_threads())
    except ImportError:
        print("OpenVINO row skipped: pip install openvino")
        return None


def vi_depth_baseline(ours: ScaleMapLearner):
    """VI-Depth's forward with our weights, or None (and why) when geffnet is not installed."""
    try:
        baseline = ViDepthSml()
    except ImportError:
        return None
    state = {k: v for k, v in ours.state_dict().items()}
    baseline.load_state_dict(state, strict=True)
    return baseline.eval()


def time_interleaved(runs: dict, device: str, warmup: int, repeats: int) -> dict[str, tuple[float, float, float]]:
    """Median and minimum wall-clock ms per call of each callable, timed in turn (so a busy machine slows them
    alike), and the median CPU ms per call (this process's, all its threads: time spent waiting for a core that
    another job holds is not in it, so on a shared machine it is the steadier figure)."""

    def sync():
        if device == "cuda":
            torch.cuda.synchronize()

    for run in runs.values():
        for _ in range(warmup):
            run()
    sync()
    times = {name: [] for name in runs}
    cpu = {name: [] for name in runs}
    for _ in range(repeats):
        for name, run in runs.items():
            start, start_cpu = time.perf_counter(), time.process_time()
            run()
            sync()
            times[name].append(1000.0 * (time.perf_counter() - start))
            cpu[name].append(1000.0 * (time.process_time() - start_cpu))
    return {name: (statistics.median(t), min(t), statistics.median(cpu[name])) for name, t in times.items()}


def bench_device(device: str, amp: bool, warmup: int, repeats: int) -> list[tuple[str, float, float]]:
    torch.manual_seed(0)
    sml = ScaleMapLearner().eval().to(device)
    with torch.no_grad():  # non-trivial BatchNorm statistics, so folding them is tested on real numbers
        for module in sml.modules():
            if isinstance(module, nn.BatchNorm2d):
                module.running_mean.uniform_(-0.5, 0.5)
                module.running_var.uniform_(0.5, 2.0)
    fast = inference_network(sml)
    baseline = vi_depth_baseline(sml)
    midas = midas_small_network().eval().to(device)
    x = torch.rand(1, 2, HEIGHT, WIDTH, device=device)
    x_fast = x.contiguous(memory_format=torch.channels_last)
    ga_inv = 0.2 + torch.rand(1, 1, HEIGHT, WIDTH, device=device)
    rgb = torch.randn(1, 3, HEIGHT, WIDTH, device=device)

    def context():
        return torch.autocast("cuda", dtype=torch.float16) if amp else torch.autocast(device, enabled=False)

    def call(network, *inputs):
        def run():
            with torch.inference_mode(), context():
                return network(*inputs)

        return run

    runs = {"SML, ours as built": call(sml, x, ga_inv), "SML, prediction path": call(fast, x_fast, ga_inv)}
    if device == "cpu":
        onnx_sml = OnnxSml(sml)
        runs["SML, ONNX Runtime"] = call(onnx_sml, x, ga_inv)
        # The same network exported as it is (no training.onnx.export_graph rewrite): what the rewrite saves.
        runs["SML, ONNX, plain export"] = call(OnnxSml(sml, rewrite=False), x, ga_inv)
        openvino = openvino_sml(onnx_sml.model_bytes)
        if openvino is not None:
            runs["SML, OpenVINO"] = call(openvino, x, ga_inv)
    if baseline is not None:
        baseline = baseline.to(device)
        runs = {"SML, VI-Depth released": call(baseline, x, ga_inv), **runs}
        if not amp:
            ref, fast_out = runs["SML, VI-Depth released"](), runs["SML, prediction path"]()
            ours_out = runs["SML, ours as built"]()
            compared = [("ours as built", ours_out), ("prediction path", fast_out)]
            for runtime in ("ONNX Runtime", "ONNX, plain export", "OpenVINO"):
                if f"SML, {runtime}" in runs:
                    compared.append((runtime, runs[f"SML, {runtime}"]()))
            for name, out in compared:
                depth_err = float((out[0] - ref[0]).abs().max() / ref[0].abs().max())
                scale_err = float((out[1] - ref[1]).abs().max() / ref[1].abs().max())
                print(
                    f"{device}: {name} vs VI-Depth released: max relative difference depth {depth_err:.1e}, "
                    f"scales {scale_err:.1e}"
                )
    else:
        print("VI-Depth baseline skipped: its encoder needs geffnet (pip install geffnet, the `bench` extra)")
    runs["MiDaS small (mono)"] = call(midas, rgb)
    return [(name, *timing) for name, timing in time_interleaved(runs, device, warmup, repeats).items()]


def profile_onnx(runs: int = 3, top: int = 5) -> None:
    """ONNX Runtime's own profiler (SessionOptions.enable_profiling) on the SML as `--runtime onnx` runs it, at
    384x288 with the configured threads: the share of each operator type in the last run, and the slowest nodes."""
    import collections
    import json
    import tempfile

    import onnxruntime as ort

    torch.manual_seed(0)
    model_bytes = OnnxSml(ScaleMapLearner().eval()).model_bytes
    feeds = {
        "inputs": torch.rand(1, 2, HEIGHT, WIDTH).numpy(),
        "ga_inverse_depth": torch.rand(1, 1, HEIGHT, WIDTH).numpy(),
    }
    with tempfile.TemporaryDirectory() as tmp:
        options = ort.SessionOptions()
        options.intra_op_num_threads, options.inter_op_num_threads = torch.get_num_threads(), 1
        options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        options.enable_profiling, options.profile_file_prefix = True, str(Path(tmp) / "ort")
        session = ort.InferenceSession(model_bytes, options, providers=["CPUExecutionProvider"])
        for _ in range(runs):
            session.run(None, feeds)
        events = json.loads(Path(session.end_profiling()).read_text())
    nodes = [e for e in events if e.get("cat") == "Node" and e["name"].endswith("_kernel_time")]
    nodes = nodes[-(len(nodes) // runs) :]  # the last run: the first ones warm up
    total = sum(e["dur"] for e in nodes)
    by_type = collections.Counter()
    for e in nodes:
        by_type[e["args"]["op_name"]] += e["dur"]
    print(f"ONNX Runtime profile, last of {runs} runs: {total / 1000:.1f} ms in {len(nodes)} nodes")
    for op, us in by_type.most_common():
        print(f"  {op:<16} {us / 1000:8.2f} ms {100 * us / total:5.1f} %")
    for e in sorted(nodes, key=lambda e: -e["dur"])[:top]:
        shape = e["args"].get("output_type_shape")
        print(f"  slowest: {e['dur'] / 1000:7.2f} ms {e['args']['op_name']:<8} {e['name'][:70]} {shape}")


def bench_mix_precompute(root: Path, tmp: Path) -> None:
    """The precompute of a 3-source mix (the demo's shape: the same frames, three sparse sets): the stand-in run once
    per frame, its maps held for the next source (training.cache), beside once per source, as before (nothing held)."""
    from visynth.training import cache

    mapping = {
        "train": {"kind": "visynth", "root": str(root), "sparse": ["uniform_150_gt", "uniform:50:gt", "uniform:12:gt"]},
        "mono": {"name": "simulated"},
        "train_size": [HEIGHT, WIDTH],
    }
    seconds = {}
    for label, held in (("once per frame", cache.MAX_HELD_BYTES), ("once per source (before)", 0)):
        data = DataConfig.from_mapping({**mapping, "cache_dir": str(tmp / f"mix_{held}")}, "bench")
        kept = cache.MAX_HELD_BYTES
        cache.MAX_HELD_BYTES = held
        try:
            start = time.perf_counter()
            precompute(PrecomputeSpec.from_config(data, (0.1, 80.0), 0), data.cache_dir, progress=False)
            seconds[label] = time.perf_counter() - start
        finally:
            cache.MAX_HELD_BYTES = kept
    first, before = seconds.values()
    print(
        "precompute of a 3-source mix: "
        + ", ".join(f"{label} {s:.2f} s" for label, s in seconds.items())
        + f" ({before / first:.2f}x)"
    )


def bench_training(device: str, batch: int = 4, steps: int = 6) -> None:
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "seqs"
        for seed in (0, 1):
            generate(
                GenerateConfig(
                    preset="indoor",
                    frames=16,
                    fps=10.0,
                    width=WIDTH,
                    height=HEIGHT,
                    seed=seed,
                    quality="fast",
                    sparse=("uniform:150:gt",),
                ),
                root / f"seq{seed}",
                progress=False,
            )
        data = DataConfig(
            train=SourceConfig(kind="visynth", root=str(root), sparse="uniform_150_gt"),
            mono=MonoChoice("simulated"),
            cache_dir=str(Path(tmp) / "cache"),
            train_size=(HEIGHT, WIDTH),
            batch_size=batch,
            num_workers=0,
        )
        start = time.perf_counter()
        report = precompute(PrecomputeSpec.from_config(data, (0.1, 80.0), 0), data.cache_dir, progress=False)
        frames = len(CachedFrames(report.path, "train", InputSpec.parse("ga_depth,scaffolding"), (HEIGHT, WIDTH)))
        rate = frames / (time.perf_counter() - start)
        print(f"precompute (stand-in mono + GA + scaffolding -> HDF5): {rate:.1f} frames/s")
        bench_mix_precompute(root, Path(tmp))
        inputs = InputSpec.parse("ga_depth,scaffolding")
        dataset = CachedFrames(report.path, "train", inputs, (HEIGHT, WIDTH), augment=True)
        for workers in (0, 2):
            loader = torch.utils.data.DataLoader(
                dataset, batch_size=batch, shuffle=True, num_workers=workers, persistent_workers=workers > 0
            )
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
        print(
            f"training step ({device}, batch {batch}, {HEIGHT}x{WIDTH}): {1000 * seconds:8.1f} ms = "
            f"{batch / seconds:8.1f} samples/s  (the loader must beat this to keep the step fed)"
        )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--warmup", type=int, default=5)
    parser.add_argument(
        "--threads", type=int, default=None, help="CPU threads (default: the CPUs this process may use)"
    )
    parser.add_argument("--skip-training", action="store_true", help="only the inference timings")
    parser.add_argument(
        "--profile-onnx", action="store_true", help="only ONNX Runtime's per-operator profile of the SML, then stop"
    )
    args = parser.parse_args(argv)
    configure_threads(args.threads)
    if args.profile_onnx:
        print(f"load average at the start: {', '.join(f'{v:.1f}' for v in os.getloadavg())} on {os.cpu_count()} CPUs")
        profile_onnx()
        return 0

    settings = [("cpu", False)]
    if torch.cuda.is_available():
        settings += [("cuda", False), ("cuda", True)]
    print(f"SML inference at {WIDTH}x{HEIGHT}, batch 1, median (min) of {args.repeats} after {args.warmup} warm-up")
    print(
        f"torch {torch.__version__}; CPU threads {torch.get_num_threads()}"
        + (f"; GPU {torch.cuda.get_device_name(0)}" if torch.cuda.is_available() else "; no GPU")
    )
    print(f"load average at the start: {', '.join(f'{v:.1f}' for v in os.getloadavg())} on {os.cpu_count()} CPUs")
    header = (
        f"{'device':<12} {'network':<26} {'ms/frame':>10} {'min ms':>8} {'CPU ms':>8} {'fps':>7} {'speed-up':>9} "
        f"{'time ratio':>11} {'CPU ratio':>10}"
    )
    print(header)
    for device, amp in settings:
        rows = bench_device(device, amp, args.warmup, args.repeats)
        name = f"{device}{' fp16' if amp else ' fp32'}"
        released = next((row for row in rows if row[0] == "SML, VI-Depth released"), None)
        for network, median, fastest, cpu in rows:
            versus = ""
            if released and network.startswith("SML"):
                versus = f"{released[1] / median:>8.2f}x {median / released[1]:>10.2f}x {cpu / released[3]:>9.2f}x"
            print(
                f"{name:<12} {network:<26} {median:>10.2f} {fastest:>8.2f} {cpu:>8.2f} {1000.0 / median:>7.1f} "
                f"{versus:>31}"
            )
    print(f"load average at the end: {', '.join(f'{v:.1f}' for v in os.getloadavg())}")
    if not args.skip_training:
        print()
        bench_training("cuda" if torch.cuda.is_available() else "cpu")
    return 0


if __name__ == "__main__":
    sys.exit(run_command("bench/sml.py", main))

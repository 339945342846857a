"""`visynth bench pipeline`: per-stage runtime of the full pipeline, laid out as the paper's runtime table
(tab:performance_tx2): depth inference, device-to-host copy of the depth map, global alignment, scale-map
scaffolding, host-to-device copy of the SML inputs, SML inference; plus the step the paper folds into its copies
(building the SML's normalised input channels), shown as its own row.

The stages run as the reference pipeline runs them: the monocular network and the SML on the chosen device, GA
and scaffolding on the CPU in numpy (VI-Depth's LeastSquaresEstimator and griddata run there too). Each timed
run goes through every stage once, in order; the first ``warmup`` runs are dropped; means (the paper's statistic)
and medians are reported. Weights are random unless given: the work per call does not depend on them. GA and
scaffolding get a realistic input (a simulated monocular map of a synthetic scene with ``points`` sparse
points), so the fit and the triangulation are the ones a real frame costs.

The baseline printed beside our scaffolding is the reference's own method (scipy griddata at every pixel), and
beside every stage the paper's Jetson AGX Orin numbers (MiDaS-small, 150 points; SML in TensorRT there).
"""

from __future__ import annotations

import platform
import statistics
import time
from dataclasses import dataclass, field

import cv2
import numpy as np
import torch
from torch.nn import functional as F

from visynth.base.errors import InputError
from visynth.base.seeding import stream
from visynth.eval.reference_numbers import RUNTIME_REFERENCE, RUNTIME_TABLE
from visynth.training.align import DepthRange, global_align, sparse_inverse_depth
from visynth.training.inputs import NormStats, inference_network, normalized_inputs, unit_range
from visynth.training.mono.checkpoint import load_midas_small
from visynth.training.mono.network import (
    midas_small_input_size,
    midas_small_network,
    network_input,
)
from visynth.training.mono.simulated import SimulatedEstimator
from visynth.training.scaffold import scaffold, scaffold_reference
from visynth.training.sml import InputSpec, ScaleMapLearner, load_checkpoint


def time_ms(run, device: str, warmup: int, repeats: int) -> tuple[float, float]:
    """Median and minimum milliseconds per call of ``run`` (the bench scripts' one timer; CUDA synchronised)."""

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


STAGES = (
    ("depth_inference", "Depth inference (MiDaS-small)"),
    ("d2h_copy", "D2H copy depth map"),
    ("global_alignment", "Global alignment"),
    ("scaffolding", "Scale map scaffolding"),
    ("sml_inputs", "SML input channels (normalise, stack)"),
    ("h2d_copy", "H2D copy SML inputs"),
    ("sml_inference", "SML inference"),
)
COPY_STAGES = ("d2h_copy", "h2d_copy")


@dataclass(frozen=True)
class BenchConfig:
    height: int = 480
    width: int = 640
    points: int = 150
    runs: int = 100  # the paper: 100 runs after 20 warm-up runs
    warmup: int = 20
    seed: int = 0
    midas_weights: str | None = None
    sml_checkpoint: str | None = None

    def __post_init__(self) -> None:
        for name in ("height", "width"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 32 or value % 32:
                raise InputError(
                    f"bench pipeline: --{name} must be a positive multiple of 32 (the SML's stride), got {value!r}"
                )
        if not isinstance(self.points, int) or self.points < 3:
            raise InputError(f"bench pipeline: --points must be an integer >= 3, got {self.points!r}")
        if self.points > self.height * self.width // 4:
            raise InputError(
                f"bench pipeline: --points {self.points} is too many for a {self.width}x{self.height} frame"
            )
        if not isinstance(self.runs, int) or self.runs < 1:
            raise InputError(f"bench pipeline: --runs must be a positive integer, got {self.runs!r}")
        if not isinstance(self.warmup, int) or self.warmup < 0:
            raise InputError(f"bench pipeline: --warmup must be an integer >= 0, got {self.warmup!r}")


@dataclass(frozen=True)
class StageTiming:
    stage: str
    mean_ms: float
    median_ms: float
    runs: int


@dataclass(frozen=True)
class DeviceTimings:
    device: str
    description: str
    stages: dict[str, StageTiming]
    baseline_scaffolding_ms: float  # scipy griddata over every pixel (VI-Depth's Interpolator2D)
    notes: tuple[str, ...] = field(default=())

    @property
    def total_mean_ms(self) -> float:
        return float(sum(t.mean_ms for t in self.stages.values()))

    @property
    def fps(self) -> float:
        return 1000.0 / self.total_mean_ms if self.total_mean_ms > 0 else float("inf")


def synthetic_frame(height: int, width: int, points: int, seed: int):
    """A floor, a back wall and two boxes (metric planar depth), an RGB image, ``points`` sparse pixels and a
    monocular-like relative inverse depth (the simulated stand-in), all seeded."""
    rng = stream(seed, "bench", "pipeline", "frame")
    rows, cols = np.mgrid[0:height, 0:width].astype(np.float64)
    depth = np.full((height, width), 4.0)
    floor = rows > 0.55 * height
    depth[floor] = 4.0 * (0.45 * height) / np.maximum(rows[floor] - 0.1 * height, 1.0)
    for top, left, size, d in ((0.35, 0.15, 0.25, 2.2), (0.45, 0.6, 0.3, 1.4)):
        r0, c0 = int(top * height), int(left * width)
        box = (slice(r0, r0 + int(size * height)), slice(c0, c0 + int(size * width)))
        depth[box] = d
    depth = np.clip(depth, 0.3, 4.9).astype(np.float32)
    rgb = (rng.uniform(0, 255, (height, width, 3))).astype(np.uint8)
    flat = rng.choice(height * width, size=points, replace=False)
    sparse = np.zeros((height, width), np.float32)
    sparse.flat[flat] = depth.flat[flat]
    mono = SimulatedEstimator(seed=seed).predict(rgb, name="bench", depth=depth)
    return rgb, depth, sparse, sparse > 0, mono


def _device_description(device: str) -> str:
    if device == "cuda":
        return f"{torch.cuda.get_device_name(0)} (torch {torch.__version__}, CUDA {torch.version.cuda})"
    return f"CPU {platform.processor() or platform.machine()}, {torch.get_num_threads()} torch threads"


def bench_device(device: str, config: BenchConfig) -> DeviceTimings:
    """Time every stage on ``device`` ('cpu' or 'cuda')."""
    if device == "cuda" and not torch.cuda.is_available():
        raise InputError("bench pipeline: --device cuda, but torch sees no CUDA device")
    torch.manual_seed(config.seed)
    midas = (
        (load_midas_small(config.midas_weights) if config.midas_weights else midas_small_network()).eval().to(device)
    )
    sml = (load_checkpoint(config.sml_checkpoint) if config.sml_checkpoint else ScaleMapLearner()).eval().to(device)
    spec = sml.inputs or InputSpec()
    network = inference_network(sml)  # as the prediction path runs it (BatchNorm folded, channels-last)
    if set(spec.channels) - {"ga_depth", "scaffolding", "confidence"}:
        raise InputError(
            f"bench pipeline: the SML's inputs {list(spec.channels)} need RGB channels the bench does not build"
        )
    rgb, _depth, sparse_depth, sparse_valid, mono_inv = synthetic_frame(
        config.height, config.width, config.points, config.seed
    )
    valid_range, prediction_range = DepthRange(0.2, 5.0), DepthRange(0.1, 8.0)  # VOID's
    stats = NormStats(0.5, 0.3, 0.5, 0.2)  # any finite values cost the same
    net_h, net_w = midas_small_input_size(config.height, config.width)
    image = cv2.resize(rgb.astype(np.float32) / 255.0, (net_w, net_h), interpolation=cv2.INTER_CUBIC)
    x_rgb = network_input(image)[None].to(device)

    def sync():
        if device == "cuda":
            torch.cuda.synchronize()

    samples: dict[str, list[float]] = {key: [] for key, _ in STAGES}
    for run in range(config.warmup + config.runs):
        times = {}
        sync()
        t0 = time.perf_counter()
        with torch.inference_mode():
            out = midas(x_rgb)[:, None]
            out = F.interpolate(out, size=(config.height, config.width), mode="bicubic", align_corners=False)
        sync()
        t1 = time.perf_counter()
        times["depth_inference"] = t1 - t0
        _network_depth = out[0, 0].float().cpu().numpy()  # the copy the paper times (its values are not used)
        t2 = time.perf_counter()
        times["d2h_copy"] = t2 - t1
        sparse_inv, valid = sparse_inverse_depth(sparse_depth, sparse_valid, valid_range)
        ga_inv, _fit = global_align(mono_inv, sparse_inv, valid, prediction_range)
        t3 = time.perf_counter()
        times["global_alignment"] = t3 - t2
        scale_map = scaffold(ga_inv, sparse_inv, valid)
        t4 = time.perf_counter()
        times["scaffolding"] = t4 - t3
        x = normalized_inputs(spec, stats, ga_inv, unit_range(scale_map), sparse_valid=valid)
        t5 = time.perf_counter()
        times["sml_inputs"] = t5 - t4
        x_dev = torch.from_numpy(x)[None].to(device).contiguous(memory_format=torch.channels_last)
        ga_dev = torch.from_numpy(np.ascontiguousarray(ga_inv, np.float32))[None, None].to(device)
        sync()
        t6 = time.perf_counter()
        times["h2d_copy"] = t6 - t5
        with torch.inference_mode():
            network(x_dev, ga_dev)
        sync()
        t7 = time.perf_counter()
        times["sml_inference"] = t7 - t6
        if run >= config.warmup:
            for key, seconds in times.items():
                samples[key].append(1000.0 * seconds)

    baseline_runs = max(1, min(config.runs, 10))
    sparse_inv, valid = sparse_inverse_depth(sparse_depth, sparse_valid, valid_range)
    ga_inv, _ = global_align(mono_inv, sparse_inv, valid, prediction_range)
    baseline = []
    for _ in range(baseline_runs):
        t = time.perf_counter()
        scaffold_reference(ga_inv, sparse_inv, valid)
        baseline.append(1000.0 * (time.perf_counter() - t))

    stages = {}
    notes = []
    for key, _label in STAGES:
        values = samples[key]
        if device == "cpu" and key in COPY_STAGES:
            # No device boundary on the CPU: what was timed is a host-side tensor conversion only.
            notes.append(f"{key}: no device copy on the CPU (host-side tensor conversion only)")
        stages[key] = StageTiming(key, float(np.mean(values)), float(statistics.median(values)), len(values))
    return DeviceTimings(device, _device_description(device), stages, float(np.mean(baseline)), tuple(notes))


def default_devices() -> list[str]:
    return ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])


def _paper_column(model: str):
    return next(c for c in RUNTIME_REFERENCE if c.depth_model == model and c.platform == "Jetson AGX Orin")


def format_report(results: list[DeviceTimings], config: BenchConfig) -> str:
    """The per-stage table (mean ms) beside the paper's Orin MiDaS-s and MiDaS-s-TRT columns."""
    orin, orin_trt = _paper_column("MiDaS-s"), _paper_column("MiDaS-s-TRT")
    headers = ["stage"] + [f"{r.device} mean ms" for r in results] + [f"{r.device} median ms" for r in results]
    headers += ["paper Orin MiDaS-s", "paper Orin MiDaS-s-TRT"]
    net_h, net_w = midas_small_input_size(config.height, config.width)
    lines = [
        f"visynth bench pipeline: {config.width}x{config.height} frame, {config.points} sparse points, "
        f"{config.runs} runs after {config.warmup} warm-up runs (means, as the paper reports); MiDaS-small runs at "
        f"{net_w}x{net_h}, the SML at {config.width}x{config.height}",
    ]
    lines += [f"  {r.device}: {r.description}" for r in results]
    lines.append("")
    lines.append("| " + " | ".join(headers) + " |")
    lines.append("|" + "|".join("---" for _ in headers) + "|")
    for key, label in STAGES:
        cells = [label]
        cells += [
            f"{r.stages[key].mean_ms:.2f}" + (" *" if r.device == "cpu" and key in COPY_STAGES else "") for r in results
        ]
        cells += [f"{r.stages[key].median_ms:.2f}" for r in results]
        ref = orin.stages_ms.get(key), orin_trt.stages_ms.get(key)
        cells += [f"{v:.1f}" if v is not None else "—" for v in ref]
        lines.append("| " + " | ".join(cells) + " |")
    totals = ["Total"] + [f"{r.total_mean_ms:.2f}" for r in results]
    totals += [f"{sum(t.median_ms for t in r.stages.values()):.2f}" for r in results]
    totals += [f"{orin.total_ms:.1f}", f"{orin_trt.total_ms:.1f}"]
    lines.append("| " + " | ".join(totals) + " |")
    fps = ["(fps)"] + [f"{r.fps:.1f}" for r in results] + ["" for _ in results]
    fps += [f"{1000 / orin.total_ms:.1f}", f"{1000 / orin_trt.total_ms:.1f}"]
    lines.append("| " + " | ".join(fps) + " |")
    lines.append("")
    lines.append("Baseline for the scaffolding stage (VI-Depth's scipy griddata at every pixel, same frame):")
    for r in results:
        ours = r.stages["scaffolding"].mean_ms
        lines.append(
            f"  {r.device}: griddata {r.baseline_scaffolding_ms:.2f} ms vs ours {ours:.2f} ms "
            f"({r.baseline_scaffolding_ms / ours:.1f}x faster)"
            if ours > 0
            else ""
        )
    lines.append("")
    lines.append("* on the CPU there is no device copy; the row times the host-side tensor conversion only.")
    lines.append(
        f"Paper: {RUNTIME_TABLE}; our SML runs in plain PyTorch (fp32), not TensorRT. Our 'SML input "
        "channels' row is work the paper's table does not list separately."
    )
    return "\n".join(lines)


def run_bench(config: BenchConfig, devices: list[str] | None = None) -> list[DeviceTimings]:
    return [bench_device(device, config) for device in (devices or default_devices())]

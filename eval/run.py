"""`visynth eval`: GA only and GA+SML on one dataset, scored on the same pixels, as Markdown / CSV / JSON tables
with the paper's numbers beside ours where the setting matches, and figures in the paper's row layout.

Per frame (the reference pipeline, VI-Depth ``pipeline.py``): monocular relative inverse depth (training.mono) ->
GA against the sparse points that lie inside the protocol's valid range, clamped to its prediction range ->
scale-map scaffolding -> SML (its inputs normalised with the statistics stored in the checkpoint) -> metrics of
GA depth and SML depth against the ground truth on the protocol's pixels (eval.protocols, eval.metrics).

Frames whose GA cannot be fitted (fewer than 3 valid sparse points, or a singular fit) are degenerate: both
methods leave them out, so GA and GA+SML are always averaged over the same images; they are counted and listed.

``--sparse`` per dataset kind, and the split read when ``--split`` is not given, are training.sources'
(``resolve_sparse``, ``default_split``), which the studies and train-mono's sources share.

Frames come from training.sources and the SML runs through training.inputs.SmlPredictor, the reader, seeds and
prediction path training and `visynth infer` use: the same recipe and seed give the same points as in training,
and the SML runs at the checkpoint's training scale unless ``--network-size`` says otherwise (the notes say which).
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from visynth.base.config import flag_values
from visynth.base.devices import torch_device
from visynth.base.errors import InputError
from visynth.base.io import atomic_path, claim_output
from visynth.eval.figures import FigureFrame, pipeline_figure, save_figure
from visynth.eval.metrics import METRIC_KEYS, MetricsSummary, average_metrics
from visynth.eval.protocols import EvalProtocol, protocol_for
from visynth.eval.reference_numbers import Setting, canonical_depth_model, matching_rows
from visynth.eval.tables import Column, Table, metric_columns, write_text
from visynth.eval.temporal import TemporalAccumulator, TemporalFrame
from visynth.eval.temporal import temporal_table as make_temporal_table
from visynth.sim.sparse.stats import clark_evans, hull_coverage
from visynth.training.align import AlignStatus, DepthRange
from visynth.training.inputs import NetworkSize, NormStats, SmlPredictor, align_and_scaffold
from visynth.training.mono.spec import MonoChoice
from visynth.training.onnx import check_runtime
from visynth.training.previous_scale import PreviousScale
from visynth.training.sources import DatasetArg, FrameSource, SparseChoice, default_split, open_frames, resolve_sparse
from visynth.training.temporal import TemporalGA

METHODS = ("GA only", "GA+SML")
STAND_IN_TAG = "STAND-IN"


# ------------------------------------------------------------------------------------------- arguments


def declared_depth_model(mono: MonoChoice, declared: str | None) -> str | None:
    """The paper's name of the monocular model as ``--depth-model`` declares it (checked), else None."""
    if mono.name == "simulated":
        if declared is not None:
            raise InputError("--depth-model names the network that made the depth maps; the simulated stand-in is none")
        return None
    return canonical_depth_model(declared) if declared is not None else None


def paper_depth_model(estimator, declared: str | None) -> str | None:
    """The paper's name of the monocular model whose rows stand beside ours: the declared one, else what the
    estimator knows it is (the released MiDaS-small weights); None for the stand-in, an undeclared external
    model and a network trained here."""
    return declared if declared is not None else estimator.paper_model


# ------------------------------------------------------------------------------------------- frames


# ------------------------------------------------------------------------------------------- one frame


@dataclass(frozen=True)
class FrameResult:
    """One frame through the pipeline; arrays are H x W at the frame's size."""

    name: str
    n_points: int
    coverage: float
    clark_evans: float  # nan with fewer than 2 points
    ga_status: str
    scaffold_status: str
    degenerate: bool
    metrics: dict[str, dict[str, float]]  # method -> metrics (empty for a degenerate frame)
    ga_depth_m: np.ndarray
    sml_depth_m: np.ndarray | None
    scales: np.ndarray | None
    scaffold: np.ndarray
    eval_valid: np.ndarray
    ga_scale: float = float("nan")  # the GA applied (temporal GA: the filtered one); nan when degenerate
    ga_shift: float = float("nan")
    size: tuple[int, int] = (0, 0)  # (H, W) at the sensor's resolution: where the metrics are computed


def resolution_record(frames: list[FrameResult], sml: SmlPredictor | None) -> dict:
    """Both sizes a result rests on: the sensor's (metrics) and the network's (the SML ran there and its
    prediction was upsampled to the sensor's size, as VI-Depth's evaluation does)."""
    sensor: dict[tuple[int, int], int] = {}
    for f in frames:
        sensor[f.size] = sensor.get(f.size, 0) + 1
    return {
        "metrics_at": "sensor resolution",
        "sensor_sizes": [[h, w, n] for (h, w), n in sorted(sensor.items())],
        "network_sizes": None if sml is None else [[h, w, n] for (h, w), n in sorted(sml.sizes_used.items())],
    }


def _sizes_text(sizes) -> str:
    return ", ".join(f"{w}x{h}" for h, w, _ in sizes) if sizes else "none"


def resolution_note(record: dict) -> str:
    """One line (width x height) saying where the metrics were computed and where the SML ran."""
    text = f"Metrics at the sensor's resolution, {_sizes_text(record['sensor_sizes'])} (width x height)"
    if record["network_sizes"] is None:
        return text + "."
    return (
        f"{text}; the SML ran at {_sizes_text(record['network_sizes'])} and its prediction was upsampled "
        "(bicubic) to the sensor's size before scoring, as VI-Depth's evaluation does."
    )


def sparse_spread(valid: np.ndarray) -> tuple[float, float]:
    """(convex-hull coverage of the image, Clark-Evans ratio) of the valid sparse points (sim.sparse.stats)."""
    rows, cols = np.nonzero(valid)
    pixels = np.column_stack([cols, rows]).astype(np.float64)
    return hull_coverage(pixels, valid.shape), clark_evans(pixels, valid.shape)


def run_frame(
    sample, mono_inv: np.ndarray, protocol: EvalProtocol, sml: SmlPredictor | None, fit_filter=None, previous=None
) -> FrameResult:
    """GA (+ SML) of one frame and its metrics on the protocol's pixels; ``fit_filter`` replaces the frame's own
    GA fit (temporal GA, training.temporal). ``previous`` (a previous-scale SML): ``(state, sequence, VIO pose)``,
    the training.previous_scale.PreviousScale that gives this frame's channel and records its output."""
    valid_range = DepthRange(protocol.min_depth_m, protocol.max_depth_m)
    prediction_range = DepthRange(protocol.min_pred_m, protocol.max_pred_m)
    aligned = align_and_scaffold(
        mono_inv, sample.sparse_depth_m, sample.sparse_valid, valid_range, prediction_range, fit_filter
    )
    ga_status = AlignStatus(int(aligned.ga.status))
    degenerate = ga_status != AlignStatus.OK
    ga_depth = (1.0 / aligned.ga_inv.astype(np.float64)).astype(np.float32)
    sml_depth = scales = None
    metrics: dict[str, dict[str, float]] = {}
    eval_valid = protocol.valid_mask(sample.depth_gt_m)
    if not degenerate:
        metrics["GA only"] = protocol.evaluate(ga_depth, sample.depth_gt_m)
        if sml is not None:
            channel = None
            if previous is not None:  # causal: the predecessor's map, carried with this frame's GA depth
                state, sequence, vio_pose = previous
                channel = state.channel(sequence, ga_depth, vio_pose, sample.K)
            sml_inv, scales = sml.predict(aligned, sample.rgb, channel)
            sml_depth = (1.0 / sml_inv.astype(np.float64)).astype(np.float32)
            metrics["GA+SML"] = protocol.evaluate(sml_depth, sample.depth_gt_m)
            if previous is not None:
                state.update(sequence, scales, ga_depth, vio_pose)
    coverage, spread = sparse_spread(aligned.sparse_valid)
    return FrameResult(
        name=sample.name,
        n_points=aligned.n_points,
        coverage=coverage,
        clark_evans=spread,
        ga_status=ga_status.name,
        scaffold_status=aligned.scaffold_status.name,
        degenerate=degenerate,
        metrics=metrics,
        ga_depth_m=ga_depth,
        sml_depth_m=sml_depth,
        scales=scales,
        scaffold=aligned.scaffold,
        eval_valid=eval_valid,
        ga_scale=float("nan") if degenerate else float(aligned.ga.scale),
        ga_shift=float("nan") if degenerate else float(aligned.ga.shift),
        size=tuple(int(v) for v in np.shape(sample.depth_gt_m)[:2]),
    )


def frame_position(name: str) -> tuple[str, int]:
    """(sequence, index) of a frame named SEQUENCE/NNNNNN (training.sources.frame_name); other names are frames
    of their own (index -1: never a pair)."""
    head, sep, tail = name.rpartition("/")
    return (head, int(tail)) if sep and tail.isdigit() else (name, -1)


# ------------------------------------------------------------------------------------------- the run


@dataclass(frozen=True)
class EvalConfig:
    dataset: DatasetArg
    protocol: EvalProtocol
    out: Path
    checkpoint: Path | None = None  # None: GA only
    sparse: str | None = None
    mono: str = "simulated"
    depth_model: str | None = None  # the network behind precomputed / hf depth (for the paper's numbers)
    split: str | None = None
    max_frames: int | None = None
    figures: int = 3
    device: str = "auto"
    seed: int = 0
    norm: Any = None  # training.inputs.NormStats overriding the checkpoint's
    save_predictions: bool = False
    network_size: NetworkSize = NetworkSize()  # the SML's scale (default: the checkpoint's training scale)
    temporal: bool = False  # temporal metrics over consecutive frames (eval.temporal)
    temporal_ga: TemporalGA = TemporalGA()  # causal temporal GA (training.temporal); default per-frame GA
    runtime: str = "torch"  # what runs the SML and a learned --mono network: torch | onnx (training.onnx)

    def __post_init__(self) -> None:
        if self.checkpoint is not None and not Path(self.checkpoint).is_file():
            raise InputError(f"--checkpoint {self.checkpoint}: file not found (or 'none' for GA only)")
        if self.max_frames is not None and (not isinstance(self.max_frames, int) or self.max_frames < 1):
            raise InputError(f"--max-frames must be a positive integer, got {self.max_frames!r}")
        if not isinstance(self.figures, int) or self.figures < 0:
            raise InputError(f"--figures must be an integer >= 0, got {self.figures!r}")
        if self.device not in ("auto", "cpu", "cuda"):
            raise InputError(f"--device must be auto, cpu or cuda, got {self.device!r}")

        check_runtime(self.runtime, self.device if self.runtime == "torch" else "cpu")


def resolve_device(device: str, flag: str = "--device") -> str:
    return torch_device(device, flag)


@dataclass
class EvalResult:
    table: Table
    summaries: dict[str, MetricsSummary]
    frames: list[FrameResult]  # arrays dropped (only the figure frames keep theirs while running)
    notes: list[str]
    paths: dict[str, Path]
    stand_in: bool
    sparse: SparseChoice
    temporal: Table | None = None  # eval.temporal's table (--temporal)


def _figure_indices(length: int, count: int) -> set[int]:
    if count <= 0 or length <= 0:
        return set()
    return {int(round(v)) for v in np.linspace(0, length - 1, min(count, length))}


def evaluate_frames(
    stream: FrameSource,
    estimator,
    protocol: EvalProtocol,
    sml: SmlPredictor | None,
    *,
    progress: bool = True,
    desc: str = "eval",
    figure_indices: set[int] = frozenset(),
    predictions_dir: Path | None = None,
    mono_cache: dict | None = None,
    temporal_ga: TemporalGA | None = None,
    temporal=None,
):
    """Every frame of ``stream`` through the pipeline -> (FrameResults without their arrays, FigureFrames of the
    frames in ``figure_indices``). ``mono_cache`` (frame name -> monocular map) lets sweeps run the monocular
    estimator once per frame; ``predictions_dir`` receives NNNNNN.npz (GA, SML, ground-truth depth) per scored frame.
    ``temporal_ga`` aligns each frame with the causal filter of training.temporal; ``temporal`` (an
    eval.temporal.TemporalAccumulator) receives every scored frame in order.
    """
    from tqdm import tqdm

    if predictions_dir is not None:
        Path(predictions_dir).mkdir(parents=True, exist_ok=True)
    figure_frames: list[FigureFrame] = []
    frames: list[FrameResult] = []
    ga_filter = temporal_ga.make() if temporal_ga is not None else None
    previous_state = PreviousScale() if sml is not None and sml.needs_previous else None
    bar = tqdm(total=stream.length, desc=desc, unit="frame", disable=not progress)
    for index, source_frame in enumerate(stream):
        sample = source_frame.sample
        mono_inv = mono_cache.get(sample.name) if mono_cache is not None else None
        if mono_inv is None:
            mono_inv = source_frame.mono_inverse_depth(estimator)
            if mono_cache is not None:
                mono_cache[sample.name] = mono_inv
        sequence, position = frame_position(sample.name)
        time_s = source_frame.time_s if source_frame.time_s is not None else float(position)
        fit_filter = None
        if ga_filter is not None:
            extra = {}
            if temporal_ga.needs_frame:  # window: the frame's map, K and the VIO's pose
                from visynth.training.temporal import WindowFrame

                extra["frame"] = WindowFrame(mono_inv, sample.K, source_frame.vio_pose)
            fit_filter = functools.partial(ga_filter.update, sequence, time_s, **extra)
        previous = None
        if previous_state is not None:
            if source_frame.vio_pose is None or position < 0:
                bar.close()
                raise InputError(sml.previous_scale_message(f"; {sample.name} has no VIO trajectory or sequence"))
            previous = (previous_state, sequence, source_frame.vio_pose)
        result = run_frame(sample, mono_inv, protocol, sml, fit_filter, previous)
        if temporal is not None and (result.degenerate or sample.pose is None):
            temporal.skip()
        elif temporal is not None:
            predictions = {"GA only": protocol.clamp(result.ga_depth_m)}
            if result.sml_depth_m is not None:
                predictions["GA+SML"] = protocol.clamp(result.sml_depth_m)
            temporal.add(
                TemporalFrame(
                    sequence,
                    position,
                    time_s,
                    sample.pose,
                    sample.K,
                    sample.depth_gt_m,
                    result.eval_valid,
                    predictions,
                    result.ga_scale,
                    result.ga_shift,
                )
            )
        if predictions_dir is not None and not result.degenerate:
            arrays = {"ga_depth_m": result.ga_depth_m, "gt_depth_m": sample.depth_gt_m}
            if result.sml_depth_m is not None:
                arrays["sml_depth_m"] = result.sml_depth_m
            with atomic_path(Path(predictions_dir) / f"{index:06d}.npz") as tmp:
                np.savez_compressed(tmp, name=np.array(sample.name), **arrays)
        if index in figure_indices and not result.degenerate:
            figure_frames.append(
                FigureFrame(
                    name=sample.name,
                    rgb=sample.rgb,
                    sparse_depth_m=np.where(sample.sparse_valid, sample.sparse_depth_m, 0),
                    scaffolding=result.scaffold,
                    ga_depth_m=result.ga_depth_m,
                    gt_depth_m=sample.depth_gt_m,
                    eval_valid=result.eval_valid,
                    scales=result.scales,
                    sml_depth_m=result.sml_depth_m,
                    caption=f"{sample.name}\n{result.n_points} points",
                )
            )
        frames.append(
            dataclasses.replace(
                result,
                ga_depth_m=np.empty(0),
                sml_depth_m=None,
                scales=None,
                scaffold=np.empty(0),
                eval_valid=np.empty(0, bool),
            )
        )
        bar.update()
    bar.close()
    return frames, figure_frames


def method_summaries(frames: list[FrameResult], with_sml: bool) -> dict[str, MetricsSummary]:
    """Per-image metrics averaged over the scored (non-degenerate) frames, for each method."""
    methods = ["GA only"] + (["GA+SML"] if with_sml else [])
    scored = [f for f in frames if not f.degenerate]
    return {m: average_metrics([f.metrics[m] for f in scored]) for m in methods}


def run_eval(config: EvalConfig, progress: bool = True, desc: str | None = None) -> EvalResult:
    """Evaluate and write <out>/results.{md,csv,json}, <out>/frames.csv, <out>/figures/frames.png. ``desc`` names
    the progress bar (default: eval and the dataset's folder name, so a run of several sets says which is which)."""
    out = claim_output(config.out, "--out")  # before any work: a file in the way fails at once
    device = resolve_device(config.device)
    protocol = config.protocol
    sparse = resolve_sparse(config.dataset, config.sparse, config.split)
    mono = MonoChoice.parse(config.mono, config.seed)
    depth_model = declared_depth_model(mono, config.depth_model)
    stream = open_frames(config.dataset, sparse, config.split, config.max_frames, config.seed)
    sml = None
    if config.checkpoint is not None:
        sml = SmlPredictor(
            config.checkpoint,
            prediction_range=DepthRange(protocol.min_pred_m, protocol.max_pred_m),
            device="cpu" if config.runtime == "onnx" else device,  # ONNX Runtime runs the SML on the CPU
            norm=config.norm,
            network_size=config.network_size,
            runtime=config.runtime,
        )
    estimator = mono.build(device, config.runtime)
    depth_model = paper_depth_model(estimator, depth_model)
    temporal = None
    if config.temporal:
        temporal = TemporalAccumulator(["GA only"] + (["GA+SML"] if sml is not None else []))
    frames, figure_frames = evaluate_frames(
        stream,
        estimator,
        protocol,
        sml,
        progress=progress,
        desc=desc or f"eval {config.dataset.path.name}",
        figure_indices=_figure_indices(stream.length, config.figures),
        predictions_dir=out / "predictions" if config.save_predictions else None,
        temporal_ga=config.temporal_ga,
        temporal=temporal,
    )

    summaries = method_summaries(frames, sml is not None)
    methods = list(summaries)
    stand_in = bool(estimator.is_stand_in)
    setting = Setting(
        dataset=config.dataset.kind,
        points=sparse.points,
        sparsifier=sparse.sparsifier,
        depth_model=depth_model,
        sml_inputs=tuple(sml.inputs.channels) if sml else ("ga_depth", "scaffolding"),
        regress=("scale", "shift") if sml and sml.model.has_shift_head else ("scale",),
        with_sml=sml is not None,
    )
    resolution = resolution_record(frames, sml)
    notes = [resolution_note(resolution)] + _notes(config, sparse, estimator, sml, frames, stream.notes, setting)
    table = _results_table(config, sparse, estimator, sml, summaries, setting, notes, resolution)
    if config.temporal_ga.enabled:
        notes.append(
            f"Temporal GA ({config.temporal_ga.text}): scale and shift "
            + (
                "fitted over a causal window of frames, earlier points carried by the VIO's poses"
                if config.temporal_ga.needs_frame
                else "filtered online per sequence"
            )
            + " (training.temporal); degenerate frames stay degenerate."
        )
    extra = {}
    temporal_table = None
    if temporal is not None:
        temporal_table = make_temporal_table(temporal, config.temporal_ga.text, stand_in=estimator.is_stand_in)
        extra["temporal"] = {
            "overall": temporal.overall(),
            "sequences": temporal.summaries(),
            "temporal_ga": config.temporal_ga.to_dict(),
        }
    paths = table.write(
        out,
        "results",
        config=_config_dict(config, sparse, mono, estimator, sml, device),
        resolution=resolution,
        summaries={
            m: {"means": s.means, "n_images": s.n_images, "n_empty": s.n_empty, "n_scored": s.n_scored}
            for m, s in summaries.items()
        },
        frames=[_frame_row(f) for f in frames],
        **extra,
    )
    if temporal_table is not None:
        # beside the accuracy table: one results.md, and temporal.csv
        write_text(paths["markdown"], table.to_markdown() + "\n" + temporal_table.to_markdown())
        paths["temporal"] = out / "temporal.csv"
        write_text(paths["temporal"], temporal_table.to_csv())
    paths["frames"] = out / "frames.csv"
    write_text(paths["frames"], _frames_table(frames, methods).to_csv())
    if figure_frames:
        title = f"{config.dataset.kind} · {sparse.text} · mono {estimator.label}"
        if stand_in:
            title += f" [{STAND_IN_TAG}]"
        paths["figure"] = save_figure(pipeline_figure(figure_frames, title), out / "figures" / "frames.png")
    return EvalResult(table, summaries, frames, notes, paths, stand_in, sparse, temporal_table)


def _notes(config, sparse, estimator, sml, frames, source_notes, setting) -> list[str]:
    notes = []
    if estimator.is_stand_in:
        notes.append(
            f"{STAND_IN_TAG}: the monocular depth is {estimator.label}; these numbers measure the pipeline on "
            "a simulated monocular map, not a monocular network, and are not comparable with the paper's."
        )
    else:
        notes.append(f"Monocular depth: {estimator.label}.")
    degenerate = [f for f in frames if f.degenerate]
    notes.append(
        f"{len(frames) - len(degenerate)} of {len(frames)} frames scored; GA only and GA+SML are averaged over "
        "the same frames and the same pixels (per image, then over images)."
    )
    if degenerate:
        kinds = {}
        for f in degenerate:
            kinds[f.ga_status] = kinds.get(f.ga_status, 0) + 1
        shown = ", ".join(f.name for f in degenerate[:5]) + (
            f" (+{len(degenerate) - 5} more)" if len(degenerate) > 5 else ""
        )
        notes.append(
            f"{len(degenerate)} degenerate frame(s) left out of both methods (GA could not be fitted: "
            f"{', '.join(f'{k.lower()} {v}' for k, v in kinds.items())}): {shown}."
        )
    collinear = sum(1 for f in frames if not f.degenerate and f.scaffold_status != "OK")
    if collinear:
        notes.append(f"{collinear} scored frame(s) had a degenerate scaffolding (collinear points: all ones).")
    points = [f.n_points for f in frames]
    if points:
        notes.append(
            f"Sparse points in the valid range per frame: mean {np.mean(points):.1f}, "
            f"min {min(points)}, max {max(points)}."
        )
    if sml is not None:
        notes.append(
            f"SML: {sml.label}; input channels {', '.join(sml.inputs.channels)}; normalisation statistics from "
            f"the {sml.stats_source}."
        )
        if sml.needs_previous:
            notes.append(
                "previous_scale: each frame's third input is the previous evaluated frame's SML scale map, warped in "
                "causally with the frame's own GA depth and the VIO's relative pose (training.previous_scale); 1 "
                "where nothing warps in (a sequence's first frame, disocclusions, outside the previous view)."
            )
        notes.append(sml.scale_note() + ".")
        notes.append(sml.training_note() + ".")
        if sml.trained_with.get("mono_is_stand_in"):
            notes.append(f"{STAND_IN_TAG}: the SML was trained on a simulated stand-in monocular depth.")
    else:
        notes.append("No SML checkpoint (--checkpoint none): GA only.")
    if not _has_reference(setting):
        notes.append("Paper rows: none shown — " + _why_no_reference(config, sparse, setting))
    notes.extend(source_notes)
    return notes


def _has_reference(setting: Setting) -> bool:
    return bool(matching_rows(setting))


def _why_no_reference(config, sparse, setting) -> str:
    if setting.depth_model is None:
        if config.mono.startswith("simulated"):
            return "the monocular depth is a simulated stand-in."
        return "the monocular model is not declared (--depth-model, e.g. dpt_hybrid)."
    if config.dataset.kind == "visynth":
        return "the paper has no numbers on visynth data."
    return (
        f"the paper reports no row for {config.dataset.kind} with {sparse.points} points ({sparse.sparsifier}) "
        f"and {setting.depth_model}."
    )


def _ours_setting(config, sparse, estimator) -> str:
    parts = [
        f"{config.dataset.kind} {config.split or default_split(config.dataset.kind, 'test') or 'all'}",
        f"protocol {config.protocol.name}",
        f"sparse {sparse.text}",
    ]
    parts.append(f"mono {estimator.label}" + (f" [{STAND_IN_TAG}]" if estimator.is_stand_in else ""))
    return "; ".join(parts)


def _results_table(config, sparse, estimator, sml, summaries, setting, notes, resolution) -> Table:
    columns = [
        Column("source", "source"),
        Column("method", "method"),
        Column("trained_on", "SML trained on"),
        Column("setting", "setting"),
        Column("images", "images"),
    ] + metric_columns()
    sizes = f"sensor {_sizes_text(resolution['sensor_sizes'])}"
    if resolution["network_sizes"] is not None:
        sizes += f", network {_sizes_text(resolution['network_sizes'])}"
    title = f"Evaluation: {config.dataset} (protocol {config.protocol.name}, sparse {sparse.text}; {sizes})"
    if estimator.is_stand_in:
        title += f" [{STAND_IN_TAG} monocular depth]"
    table = Table(title, columns, notes=notes)
    ours_setting = _ours_setting(config, sparse, estimator)
    for method, summary in summaries.items():
        table.add(
            source="ours",
            method=method,
            trained_on=sml.label if method == "GA+SML" else "",
            setting=ours_setting,
            images=summary.n_scored,
            **summary.means,
        )
    for row in matching_rows(setting):
        table.add(
            source=row.source(),
            method=row.method,
            trained_on=row.training_set,
            setting=row.setting(),
            images=row.samples,
            **row.metrics,
        )
    return table


def _frames_table(frames: list[FrameResult], methods: list[str]) -> Table:
    columns = [
        Column("name", "name"),
        Column("points", "points"),
        Column("coverage", "coverage"),
        Column("clark_evans", "Clark-Evans"),
        Column("ga_status", "GA status"),
        Column("scaffold_status", "scaffold status"),
        Column("scored", "scored"),
        Column("ga_scale", "GA scale"),
        Column("ga_shift", "GA shift"),
    ]
    for method in methods:
        prefix = "ga" if method == "GA only" else "sml"
        columns += [Column(f"{prefix}_{k}", f"{method} {k}") for k in METRIC_KEYS]
    table = Table("per-frame metrics", columns)
    for f in frames:
        table.add(**_frame_row(f))
    return table


def _frame_row(f: FrameResult) -> dict:
    row = {
        "name": f.name,
        "points": f.n_points,
        "coverage": f.coverage,
        "clark_evans": f.clark_evans,
        "ga_status": f.ga_status,
        "scaffold_status": f.scaffold_status,
        "scored": not f.degenerate,
        "ga_scale": f.ga_scale,
        "ga_shift": f.ga_shift,
    }
    for method, values in f.metrics.items():
        prefix = "ga" if method == "GA only" else "sml"
        row.update({f"{prefix}_{k}": v for k, v in values.items()})
    return row


def _config_dict(config, sparse, mono, estimator, sml, device) -> dict:
    p = config.protocol
    return {
        "dataset": str(config.dataset),
        "split": config.split,
        "protocol": dataclasses.asdict(p),
        "sparse": dataclasses.asdict(sparse),
        "mono": {"choice": mono.text, "label": estimator.label, "stand_in": bool(estimator.is_stand_in)},
        "depth_model": paper_depth_model(estimator, declared_depth_model(mono, config.depth_model)),
        "checkpoint": str(config.checkpoint) if config.checkpoint else None,
        "sml": None
        if sml is None
        else {
            "inputs": list(sml.inputs.channels),
            "scale_base": sml.model.scale_base,
            "stats": sml.stats.to_dict(),
            "stats_source": sml.stats_source,
            "trained_with": sml.trained_with,
            **sml.scale_record(),
        },
        "max_frames": config.max_frames,
        "seed": config.seed,
        "device": device,
        "temporal": config.temporal,
        "temporal_ga": config.temporal_ga.to_dict(),
    }


def eval_config_from_args(args, dataset: DatasetArg) -> EvalConfig:
    """argparse Namespace of `visynth eval` (its ``--dataset`` already parsed) -> EvalConfig (every argument
    checked, errors as InputError): the arguments named like EvalConfig's fields pass as they are, the rest
    are parsed first; without ``--protocol``, the dataset's own."""
    passed = flag_values(EvalConfig, args)
    return EvalConfig(
        **{
            **passed,
            "dataset": dataset,
            "protocol": protocol_for(dataset.kind, args.protocol),
            "out": Path(args.out),
            "checkpoint": None if str(args.checkpoint).lower() == "none" else Path(args.checkpoint).expanduser(),
            "norm": NormStats.parse(args.norm) if args.norm else None,
            "network_size": NetworkSize.parse(args.network_size),
            "temporal_ga": TemporalGA.parse(getattr(args, "temporal_ga", None)),
        }
    )

"""Studies: `visynth study sparsity` (patterns x densities x sparse depth sources, GA and GA+SML each); its
StudyResult is also what `visynth study transfer` (eval.transfer) returns. Both read a YAML config.

Sparsity config::

    dataset: visynth:runs/data          # KIND:PATH as in `visynth eval`
    out: runs/sparsity
    checkpoint: none                    # or an SML checkpoint (GA+SML rows)
    protocol: synthetic                 # default: the dataset's own
    mono: simulated                     # as `visynth eval --mono`
    patterns: [uniform, grid, vins]     # sim.sparse patterns, or harris_kmeans (KBNet's protocol, per frame)
    densities: [50, 150, 500]           # points per frame (a tracker's feature cap)
    sources: [gt]                       # sparse depth sources: gt | triangulated | vio (trackers only; vio needs
                                        # visynth sequences with an IMU, and runs the GTSAM VIO on each)
    pattern_params: {vins: {min_distance: 20}}   # optional, per pattern
    metric: irmse                       # the plots' metric
    max_frames: 100                     # optional; also split, seed, device, norm, depth_model

Sparse points are made in memory (sim.sparse.iter_sparsify along each sequence); the monocular map of each frame is
computed once and reused for every combination. Combinations that cannot exist (a sampled pattern with the
triangulated source) are skipped and listed.

`visynth study transfer` lives in eval.transfer (one SML per training source, several seeds, a matrix).
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from visynth.base.config import dataclass_from_mapping
from visynth.base.errors import InputError
from visynth.base.io import claim_output, read_yaml_mapping
from visynth.eval.figures import coverage_vs_error_figure, error_vs_density_figure, save_figure
from visynth.eval.metrics import METRIC_KEYS, METRIC_UNITS
from visynth.eval.protocols import protocol_for
from visynth.eval.run import (
    STAND_IN_TAG,
    declared_depth_model,
    evaluate_frames,
    method_summaries,
    resolve_device,
)
from visynth.eval.tables import METRIC_HEADERS, Column, Table, metric_columns
from visynth.sim.sparse.depth import DEPTH_SOURCES
from visynth.sim.sparse.sparsify import PATTERNS, SAMPLED_PATTERNS, SparsifySpec
from visynth.training.align import DepthRange
from visynth.training.datasets.sparse_protocols import PROTOCOLS
from visynth.training.inputs import NetworkSize, NormStats, SmlPredictor
from visynth.training.mono.spec import MonoChoice
from visynth.training.sources import DatasetArg, default_split, frame_groups, with_sparse
from visynth.training.temporal import TemporalGA

PROTOCOL_PATTERNS = ("harris_kmeans",)  # training.datasets.sparse_protocols, drawn per frame


def _read_yaml(path: str | os.PathLike) -> dict:
    return read_yaml_mapping(path, "study config")


def _from_mapping(cls, mapping: Mapping, where: str):
    return dataclass_from_mapping(cls, mapping, where)


def config_list(value: Any, what: str, kind=str) -> tuple:
    """A study config's list setting (a single value is a list of one), each item converted by ``kind``."""
    if isinstance(value, (str, int)):
        value = [value]
    if not isinstance(value, (list, tuple)) or not value:
        raise InputError(f"{what}: expected a non-empty list, got {value!r}")
    try:
        return tuple(kind(v) for v in value)
    except (TypeError, ValueError):
        raise InputError(f"{what}: expected a list of {kind.__name__}, got {value!r}") from None


def _checkpoint(value: Any, where: str) -> Path | None:
    if value is None or str(value).lower() == "none":
        return None
    path = Path(str(value)).expanduser()
    if not path.is_file():
        raise InputError(f"{where}: checkpoint {path} not found (or 'none' for GA only)")
    return path


# ------------------------------------------------------------------------------------------- sparsity


def check_temporal_ga(text: str, where: str) -> None:
    try:
        TemporalGA.parse(text)
    except InputError as error:
        raise InputError(f"{where}: temporal_ga: {error}") from None


@dataclass(frozen=True)
class SparsityConfig:
    dataset: str
    out: str
    patterns: tuple[str, ...]
    densities: tuple[int, ...]
    sources: tuple[str, ...] = ("gt",)
    checkpoint: str | None = None
    protocol: str | None = None
    mono: str = "simulated"
    depth_model: str | None = None
    pattern_params: dict = field(default_factory=dict)
    metric: str = "irmse"
    split: str | None = None
    max_frames: int | None = None
    seed: int = 0
    device: str = "auto"
    norm: Any = None  # [GA_MEAN, GA_STD, SCAFFOLD_MEAN, SCAFFOLD_STD] or "a,b,c,d", for checkpoints without them
    network_size: str = "train"  # the SML's scale, as `visynth eval --network-size`
    temporal_ga: str = "none"  # causal temporal GA, as `visynth eval --temporal-ga` (training.temporal)
    source: str = "config"

    def __post_init__(self) -> None:
        where = self.source
        check_temporal_ga(self.temporal_ga, where)
        object.__setattr__(self, "patterns", config_list(self.patterns, f"{where}: patterns"))
        object.__setattr__(self, "densities", config_list(self.densities, f"{where}: densities", int))
        object.__setattr__(self, "sources", config_list(self.sources, f"{where}: sources"))
        unknown = [p for p in self.patterns if p not in PATTERNS + PROTOCOL_PATTERNS]
        if unknown:
            raise InputError(f"{where}: unknown pattern(s) {unknown}; choose from {list(PATTERNS + PROTOCOL_PATTERNS)}")
        bad = [d for d in self.densities if d < 1]
        if bad:
            raise InputError(f"{where}: densities must be positive point counts, got {bad}")
        unknown = [s for s in self.sources if s not in DEPTH_SOURCES]
        if unknown:
            raise InputError(f"{where}: unknown sparse depth source(s) {unknown}; choose from {sorted(DEPTH_SOURCES)}")
        if self.metric not in METRIC_KEYS:
            raise InputError(f"{where}: metric {self.metric!r} is unknown; choose from {list(METRIC_KEYS)}")
        if not isinstance(self.pattern_params, Mapping) or any(k not in self.patterns for k in self.pattern_params):
            raise InputError(
                f"{where}: pattern_params must map swept pattern names to settings, got {self.pattern_params!r}"
            )
        if self.max_frames is not None and (not isinstance(self.max_frames, int) or self.max_frames < 1):
            raise InputError(f"{where}: max_frames must be a positive integer, got {self.max_frames!r}")
        NetworkSize.parse(self.network_size)


def load_sparsity_config(path: str | os.PathLike, out: str | None = None) -> SparsityConfig:
    mapping = _read_yaml(path)
    if out is not None:
        mapping["out"] = out
    for key in ("dataset", "out", "patterns", "densities"):
        if key not in mapping:
            raise InputError(f"{path}: '{key}' is required")
    return _from_mapping(SparsityConfig, {**mapping, "source": str(path)}, str(path))


@dataclass(frozen=True)
class Combination:
    pattern: str
    points: int
    source: str

    @property
    def label(self) -> str:
        return f"{self.pattern}:{self.points}:{self.source}"


@dataclass
class StudyResult:
    table: Table
    paths: dict[str, Path]
    notes: list[str]
    rows: list[dict]


def _sparse_spec(config: SparsityConfig, combo: Combination):
    if combo.pattern in PROTOCOL_PATTERNS:
        return PROTOCOLS[combo.pattern](n_points=combo.points)
    return SparsifySpec(
        combo.pattern, combo.points, combo.source, pattern_params=config.pattern_params.get(combo.pattern)
    )


def combinations(config: SparsityConfig) -> tuple[list[Combination], list[str]]:
    """Every (pattern, density, source) that can exist, and a note for each one skipped."""
    kept, skipped = [], []
    for pattern in config.patterns:
        for source in config.sources:
            if source != "gt" and (pattern in SAMPLED_PATTERNS or pattern in PROTOCOL_PATTERNS):
                skipped.append(
                    f"{pattern} with source {source}: a sampled pattern has no tracks to triangulate (skipped)"
                )
                continue
            kept += [Combination(pattern, points, source) for points in config.densities]
    if not kept:
        raise InputError(f"{config.source}: no pattern / source combination can be made ({'; '.join(skipped)})")
    return kept, skipped


def run_sparsity_study(config: SparsityConfig, progress: bool = True) -> StudyResult:
    """Sweep; writes <out>/sparsity.{md,csv,json} and <out>/plots/{error_vs_density,coverage_vs_error}.png."""
    out = claim_output(config.out, "out")
    dataset = DatasetArg.parse(config.dataset)
    protocol = protocol_for(dataset.kind, config.protocol)
    mono = MonoChoice.parse(config.mono, config.seed)
    declared_depth_model(mono, config.depth_model)  # validates the declared model
    combos, skipped = combinations(config)
    split = config.split or default_split(dataset.kind, "test")
    groups = frame_groups(dataset.kind, dataset.path, split)
    for combo in combos:  # fail before any work: every pattern must be possible on these frames
        with_sparse(groups, _sparse_spec(config, combo), config.seed, config.max_frames)
    checkpoint = _checkpoint(config.checkpoint, config.source)
    device = resolve_device(config.device)
    sml = None
    if checkpoint is not None:
        norm = None
        if isinstance(config.norm, str):
            norm = NormStats.parse(config.norm)
        elif config.norm is not None:
            values = config_list(config.norm, f"{config.source}: norm", float)
            if len(values) != 4:
                raise InputError(f"{config.source}: norm must be [GA_MEAN, GA_STD, SCAFFOLD_MEAN, SCAFFOLD_STD]")
            norm = NormStats(*values)
        sml = SmlPredictor(
            checkpoint,
            prediction_range=DepthRange(protocol.min_pred_m, protocol.max_pred_m),
            device=device,
            norm=norm,
            network_size=NetworkSize.parse(config.network_size),
        )
    estimator = mono.build(device)
    out = Path(config.out)
    out.mkdir(parents=True, exist_ok=True)

    mono_cache: dict = {}
    metric = config.metric
    columns = [
        Column("pattern", "pattern"),
        Column("points", "points"),
        Column("source", "source"),
        Column("method", "method"),
        Column("mean_points", "points/frame", 1),
        Column("coverage", "coverage", 3),
        Column("clark_evans", "Clark-Evans", 2),
        Column("scored", "frames"),
        Column("degenerate", "degenerate"),
    ]
    columns += metric_columns()
    title = f"Sparsity study: {dataset} (protocol {protocol.name}, mono {estimator.label})"
    if estimator.is_stand_in:
        title += f" [{STAND_IN_TAG} monocular depth]"
    table = Table(title, columns)
    by_density: dict[str, dict[str, list[tuple[float, float]]]] = {}
    by_coverage: dict[str, dict[str, list[tuple[float, float]]]] = {}
    for combo in combos:
        stream = with_sparse(groups, _sparse_spec(config, combo), config.seed, config.max_frames)
        frames, _ = evaluate_frames(
            stream,
            estimator,
            protocol,
            sml,
            progress=progress,
            desc=combo.label,
            mono_cache=mono_cache,
            temporal_ga=TemporalGA.parse(config.temporal_ga),
        )
        summaries = method_summaries(frames, sml is not None)
        points = [f.n_points for f in frames]
        coverage = [f.coverage for f in frames]
        spread = [f.clark_evans for f in frames]
        series = combo.pattern if len(config.sources) == 1 else f"{combo.pattern} ({combo.source})"
        for method, summary in summaries.items():
            table.add(
                pattern=combo.pattern,
                points=combo.points,
                source=combo.source,
                method=method,
                mean_points=float(np.mean(points)),
                coverage=float(np.mean(coverage)),
                clark_evans=_nanmean(spread),
                scored=summary.n_scored,
                degenerate=sum(f.degenerate for f in frames),
                **summary.means,
            )
            by_density.setdefault(series, {}).setdefault(method, []).append(
                (float(np.mean(points)), summary.means[metric])
            )
            by_coverage.setdefault(series, {}).setdefault(method, []).extend(
                (f.coverage, f.metrics[method][metric]) for f in frames if not f.degenerate
            )

    notes = [
        f"Per combination, metrics are averaged over its scored frames (frames with fewer than 3 valid sparse "
        f"points cannot be aligned and are left out of both methods; see 'degenerate'). Frames per combination: "
        f"{len(frames)}."
    ]
    if estimator.is_stand_in:
        notes.insert(0, f"{STAND_IN_TAG}: the monocular depth is {estimator.label}.")
    notes.append("GA+SML rows need an SML checkpoint." if sml is None else f"SML: {sml.label}; {sml.scale_note()}.")
    notes += skipped
    table.notes = notes
    label = f"{METRIC_HEADERS[metric]}" + (
        f" [{METRIC_UNITS[metric]}]" if METRIC_UNITS[metric] not in ("", "fraction") else ""
    )
    paths = table.write(out, "sparsity", config=_plain_config(config))
    suffix = f" [{STAND_IN_TAG}]" if estimator.is_stand_in else ""
    paths["error_vs_density"] = save_figure(
        error_vs_density_figure(by_density, label, f"{label} against density{suffix}"),
        out / "plots" / "error_vs_density.png",
    )
    paths["coverage_vs_error"] = save_figure(
        coverage_vs_error_figure(by_coverage, label, f"coverage against {label} (per frame){suffix}"),
        out / "plots" / "coverage_vs_error.png",
    )
    return StudyResult(table, paths, notes, table.rows)


def _nanmean(values) -> float:
    values = [v for v in values if np.isfinite(v)]
    return float(np.mean(values)) if values else float("nan")


def _plain_config(config) -> dict:
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in dataclasses.asdict(config).items()}

"""`visynth study transfer`: one SML per training source (a domain, or a weighted mix of domains that share their
frames), each trained with several seeds and evaluated on every test source; a matrix of iRMSE changes against GA
with mean +- sd over the seeds, a heat map, and the paper's ordering checked (issue 28 §4).

Config::

    out: runs/transfer
    mono: simulated                     # as `visynth eval --mono`
    domains:                            # name, dataset, sparse (as `visynth eval --sparse`), optional protocol,
      - {name: vins-gt,  dataset: "visynth:data/small", sparse: "vins:150:gt",  train_split: train, eval_split: test}
      - {name: xivo-vio, dataset: "visynth:data/small", sparse: "xivo:150:vio", train_split: train, eval_split: test}
      - {name: vins-vio, dataset: "visynth:data/small", sparse: "vins:150:vio", train_split: train, eval_split: test}
    mixes:                              # optional: one SML on several domains' points (same dataset and split),
      - {name: mix, of: [vins-gt, xivo-vio, vins-vio]}          # one source drawn per sample (data.train.sparse)
    train_on: [vins-gt, xivo-vio, vins-vio, mix]                 # default: the first domain
    seeds: [0, 1, 2]                    # training seeds per cell (network init, sampling); the data's seed is `seed`
    training:                           # a `visynth train` config without data.train / data.mono (they come from
      trainer: {max_epochs: 20}         # the domain), e.g. model, optim, trainer, checkpoint, data.robust
    max_frames: 200                     # per evaluated domain; also seed, device
    temporal_ga: none                   # causal temporal GA for GA and GA+SML, as `visynth eval --temporal-ga`

Training runs through training.trainer.run_training on the frames of training.sources, the reader `visynth eval`
uses, so a recipe gives the same points, from the same seeds, in training and in evaluation. Every seed of a
training source shares one precompute cache (``data_seed``). Each test set's frames and sparse points are made
once and held in memory (a VIO source runs once per test sequence), then GA and every checkpoint are scored on
them: ``max_frames`` bounds the memory.

A test set where GA itself fails (iAbsRel above ``GA_FAILS_IABSREL`` or under ``GA_FAILS_SCORED`` of its frames
scored) is reported as degenerate: its changes are listed but never called a gain or a loss.

Outputs: transfer.{md,csv,json} (one row per trained-on x tested-on x method, means over seeds),
transfer_matrix.{md,csv,json} (the matrix, printed), plots/transfer_heatmap.png, and train/<name>/seed<k>/.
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
from visynth.base.parallel import run_jobs
from visynth.base.threads import available_cpus
from visynth.eval.figures import save_figure, transfer_heatmap_figure
from visynth.eval.protocols import protocol_for
from visynth.eval.run import (
    STAND_IN_TAG,
    evaluate_frames,
    method_summaries,
    resolution_note,
    resolution_record,
    resolve_device,
)
from visynth.eval.studies import StudyResult, check_temporal_ga, config_list
from visynth.eval.tables import Column, Table, metric_columns
from visynth.training.align import DepthRange
from visynth.training.cli import quiet_lightning
from visynth.training.inputs import SmlPredictor
from visynth.training.mono.spec import MonoChoice
from visynth.training.sources import DatasetArg, FrameSource, dataset_source, default_split, open_frames, resolve_sparse
from visynth.training.temporal import TemporalGA
from visynth.training.trainer import CHECKPOINT_DIR, TrainConfig, run_training

GA_FAILS_IABSREL = 0.5  # GA's own iAbsRel above this: the sparse source is unusable, not a test of the SML
GA_FAILS_SCORED = 0.9  # under this share of frames scored: the same
# The paper's Table III (DPT-Hybrid, iRMSE change of GA+SML against GA): VOID's clustered XIVO points and
# TartanAir's spread VINS points.
PAPER_ORDERING = "clustered, VOID-like points gain more than VINS's spread points (the paper: -30 % against -17 %)"


# ------------------------------------------------------------------------------------------- config


@dataclass(frozen=True)
class Domain:
    name: str
    dataset: str
    sparse: str | None = None
    protocol: str | None = None
    train_split: str | None = None  # void / nyuv2 default train; visynth: DIR/<split>/ (default: the whole folder)
    eval_split: str | None = None  # void / nyuv2 default test

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name or "/" in self.name:
            raise InputError(f"transfer domain name {self.name!r}: use a plain non-empty name")


@dataclass(frozen=True)
class Mix:
    """One SML trained on several domains' points: the domains share dataset and train split (the same frames),
    and each training sample draws one domain's points by weight (training.data's ``data.train.sparse`` list)."""

    name: str
    of: tuple[str, ...]
    weights: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name or "/" in self.name:
            raise InputError(f"transfer mix name {self.name!r}: use a plain non-empty name")
        object.__setattr__(self, "of", config_list(self.of, f"mix {self.name}: of"))
        if len(self.of) < 2 or len(set(self.of)) != len(self.of):
            raise InputError(f"mix {self.name}: 'of' must name at least two distinct domains, got {list(self.of)}")
        if self.weights is not None:
            weights = config_list(self.weights, f"mix {self.name}: weights", float)
            if len(weights) != len(self.of) or not all(w > 0 for w in weights):
                raise InputError(
                    f"mix {self.name}: weights must be {len(self.of)} numbers > 0 (one per domain), got "
                    f"{list(self.weights)}"
                )
            object.__setattr__(self, "weights", weights)


@dataclass(frozen=True)
class TransferConfig:
    out: str
    domains: tuple[Domain, ...]
    train_on: tuple[str, ...] = ()
    mixes: tuple[Mix, ...] = ()
    seeds: tuple[int, ...] = ()
    mono: str = "simulated"
    training: dict = field(default_factory=dict)
    max_frames: int | None = None
    seed: int = 0
    device: str = "auto"
    temporal_ga: str = "none"  # causal temporal GA (training.temporal), as `visynth eval --temporal-ga`
    processes: int | None = None  # trainings side by side, one thread each (None: every CPU; base.parallel)
    source: str = "config"

    def __post_init__(self) -> None:
        where = self.source
        check_temporal_ga(self.temporal_ga, where)
        names = [d.name for d in self.domains] + [m.name for m in self.mixes]
        if len(set(names)) != len(names):
            raise InputError(f"{where}: domain and mix names must be distinct, got {names}")
        train_on = config_list(self.train_on, f"{where}: train_on") if self.train_on else names[:1]
        unknown = [n for n in train_on if n not in names]
        if unknown:
            raise InputError(f"{where}: train_on names unknown domain(s) or mix(es) {unknown}; known: {names}")
        object.__setattr__(self, "train_on", tuple(train_on))
        for mix in self.mixes:
            missing = [n for n in mix.of if n not in [d.name for d in self.domains]]
            if missing:
                raise InputError(f"{where}: mix {mix.name} names unknown domain(s) {missing}")
            members = [self.domain(n) for n in mix.of]
            if len({(d.dataset, d.train_split) for d in members}) != 1:
                raise InputError(
                    f"{where}: mix {mix.name}: its domains must share dataset and train_split (the same frames "
                    f"with other points), got {[(d.name, d.dataset, d.train_split) for d in members]}"
                )
        seeds = config_list(self.seeds, f"{where}: seeds", int) if self.seeds else (self.seed,)
        if len(set(seeds)) != len(seeds) or any(s < 0 for s in seeds):
            raise InputError(f"{where}: seeds must be distinct integers >= 0, got {list(seeds)}")
        object.__setattr__(self, "seeds", seeds)
        if not isinstance(self.training, Mapping):
            raise InputError(f"{where}: training must be a mapping (a `visynth train` config without data.train)")
        data = self.training.get("data", {}) or {}
        if not isinstance(data, Mapping) or {"train", "val", "mono"} & set(data):
            raise InputError(
                f"{where}: training.data must not set train, val or mono (they come from the domains and "
                "the study's mono)"
            )
        if "seed" in self.training or "data_seed" in self.training:
            raise InputError(f"{where}: training must not set seed or data_seed (the study's seeds and seed do)")
        if self.processes is not None and (
            isinstance(self.processes, bool) or not isinstance(self.processes, int) or self.processes < 1
        ):
            raise InputError(f"{where}: processes must be a positive integer, got {self.processes!r}")
        if self.max_frames is not None and (not isinstance(self.max_frames, int) or self.max_frames < 1):
            raise InputError(f"{where}: max_frames must be a positive integer, got {self.max_frames!r}")

    def domain(self, name: str) -> Domain:
        return next(d for d in self.domains if d.name == name)

    def mix(self, name: str) -> Mix | None:
        return next((m for m in self.mixes if m.name == name), None)


def load_transfer_config(path: str | os.PathLike, out: str | None = None) -> TransferConfig:

    mapping = read_yaml_mapping(path, "study config")
    if out is not None:
        mapping["out"] = out
    for key in ("out", "domains"):
        if key not in mapping:
            raise InputError(f"{path}: '{key}' is required")
    domains = mapping.get("domains")
    if not isinstance(domains, list) or not domains:
        raise InputError(f"{path}: domains must be a non-empty list of {{name, dataset, sparse, ...}}")
    mapping["domains"] = tuple(
        dataclass_from_mapping(Domain, d, f"{path}: domains[{i}]") for i, d in enumerate(domains)
    )
    mixes = mapping.get("mixes") or []
    if not isinstance(mixes, list):
        raise InputError(f"{path}: mixes must be a list of {{name, of, weights}}")
    mapping["mixes"] = tuple(dataclass_from_mapping(Mix, m, f"{path}: mixes[{i}]") for i, m in enumerate(mixes))
    return dataclass_from_mapping(TransferConfig, {**mapping, "source": str(path)}, str(path))


# ------------------------------------------------------------------------------------------- training


def training_source(domain: Domain):
    """A training.sources.SourceConfig for a domain: the frames and sparse points `visynth eval` scores it on (a
    recipe runs in memory with the same seeds, so nothing is written into the dataset)."""

    dataset = DatasetArg.parse(domain.dataset)
    split = domain.train_split or default_split(dataset.kind, "train")
    return dataset_source(dataset, resolve_sparse(dataset, domain.sparse, split), split)


def train_config(config: TransferConfig, name: str, seed: int, progress: bool):
    """The `visynth train` config of one training source (a domain or a mix) and one training seed."""

    mix = config.mix(name)
    members = [config.domain(n) for n in mix.of] if mix else [config.domain(name)]
    first = members[0]
    protocol = protocol_for(DatasetArg.parse(first.dataset).kind, first.protocol)
    mono = MonoChoice.parse(config.mono, config.seed)
    training = {k: dict(v) if isinstance(v, Mapping) else v for k, v in config.training.items()}
    data = dict(training.get("data", {}) or {})
    sources = [training_source(d) for d in members]
    train = dataclasses.asdict(sources[0])
    if mix:
        weights = mix.weights or (1.0,) * len(sources)
        train["sparse"] = [{"source": s.sparse, "weight": w} for s, w in zip(sources, weights)]
    data["train"] = train
    data["mono"] = {"name": mono.name, "options": mono.options}
    data.setdefault("cache_dir", str(Path(config.out) / "cache"))
    data.setdefault("valid_range", [protocol.min_depth_m, protocol.max_depth_m])
    training["data"] = data
    model = dict(training.get("model", {}) or {})
    model.setdefault("depth_range", [protocol.min_pred_m, protocol.max_pred_m])
    training["model"] = model
    trainer = dict(training.get("trainer", {}) or {})
    trainer["out_dir"] = str(Path(config.out) / "train" / name / f"seed{seed}")
    trainer.setdefault("progress_bar", progress)
    training["trainer"] = trainer
    training["seed"], training["data_seed"] = seed, config.seed
    return TrainConfig.from_mapping(training, f"{config.source}: training ({name}, seed {seed})")


def _precompute(config: TransferConfig, name: str) -> None:
    """One training source's cache (a worker's job), shared by its seeds."""
    run_training(train_config(config, name, config.seeds[0], False), precompute_only=True, progress=False)


def _train(config: TransferConfig, name: str, seed: int, progress: bool) -> tuple[Path, str]:
    """One (source, seed) training (a worker's job): its newest checkpoint and a line for the notes."""
    train = train_config(config, name, seed, progress)
    result = run_training(train, progress=progress, report=False)  # _precompute printed the cache's report
    # The newest checkpoint the run kept (ModelCheckpoint without a monitor may report none of its files).
    kept = list(result.checkpoints) if result is not None else []
    kept = kept or list((Path(train.trainer.out_dir) / CHECKPOINT_DIR).glob("*.ckpt"))
    if not kept:
        raise InputError(f"{config.source}: training {name} (seed {seed}) produced no checkpoint")
    checkpoint = max(kept, key=lambda p: p.stat().st_mtime)
    return checkpoint, f"{name} seed {seed}: {checkpoint} (epoch {result.epoch}, step {result.global_step})"


# ------------------------------------------------------------------------------------------- test sets


@dataclass
class HeldOutSet:
    """One test source's frames (held in memory), its GA results and what describes its points."""

    domain: Domain
    protocol: Any
    sparse_text: str
    frames: list  # training.sources.SourceFrame
    notes: list[str]
    mono_cache: dict
    ga: list  # eval.run.FrameResult without arrays
    summary: Any  # eval.metrics.MetricsSummary of GA

    @property
    def total(self) -> int:
        return len(self.ga)

    @property
    def scored(self) -> int:
        return sum(not f.degenerate for f in self.ga)

    @property
    def ga_iabsrel(self) -> float:
        return float(self.summary.means.get("iabsrel", float("nan")))

    def median(self, key: str) -> float:
        values = [getattr(f, key) for f in self.ga if np.isfinite(getattr(f, key))]
        return float(np.median(values)) if values else float("nan")

    @property
    def failure(self) -> str | None:
        """Why GA itself fails on this set (it is then degenerate), or None."""
        why = []
        if not self.scored or not self.ga_iabsrel <= GA_FAILS_IABSREL:
            why.append(f"GA iAbsRel {self.ga_iabsrel:.3f} > {GA_FAILS_IABSREL}")
        if self.scored < GA_FAILS_SCORED * self.total:
            why.append(f"{self.scored} of {self.total} frames scored (< {GA_FAILS_SCORED:.0%})")
        return "; ".join(why) or None

    def stream(self):
        return FrameSource.held(self.frames, self.notes)


def prepare_test_set(config: TransferConfig, domain: Domain, estimator, progress: bool) -> HeldOutSet:

    dataset = DatasetArg.parse(domain.dataset)
    protocol = protocol_for(dataset.kind, domain.protocol)
    sparse = resolve_sparse(dataset, domain.sparse, domain.eval_split)
    stream = open_frames(dataset, sparse, domain.eval_split, config.max_frames, config.seed)
    frames = list(stream)
    test = HeldOutSet(domain, protocol, sparse.text, frames, list(stream.notes), {}, [], None)
    test.ga, _ = evaluate_frames(
        test.stream(),
        estimator,
        protocol,
        None,
        progress=progress,
        desc=f"GA on {domain.name}",
        mono_cache=test.mono_cache,
        temporal_ga=TemporalGA.parse(config.temporal_ga),
    )
    test.summary = method_summaries(test.ga, False)["GA only"]
    return test


# ------------------------------------------------------------------------------------------- the study


@dataclass(frozen=True)
class Cell:
    """One SML (a training source, one seed) on one test set."""

    trained_on: str
    seed: int
    tested_on: str
    ga: dict  # GA metrics over the scored frames
    sml: dict  # GA+SML metrics over the same frames
    scored: int

    @property
    def change(self) -> float:
        """iRMSE change against GA, percent (negative: the SML helps)."""
        return 100.0 * (self.sml["irmse"] - self.ga["irmse"]) / self.ga["irmse"] if self.ga else float("nan")


def _mean_sd(values: list[float]) -> tuple[float, float]:
    values = [v for v in values if np.isfinite(v)]
    if not values:
        return float("nan"), float("nan")
    return float(np.mean(values)), float(np.std(values, ddof=1)) if len(values) > 1 else float("nan")


def _pm(mean: float, sd: float, unit: str = " %") -> str:
    if not np.isfinite(mean):
        return "—"
    return f"{mean:+.1f}" + (f" ± {sd:.1f}" if np.isfinite(sd) else "") + unit


def ordering_finding(config: TransferConfig, tests: list[HeldOutSet], change: dict) -> str:
    """Whether the paper's ordering is reproduced: the SML's gain on the most clustered test set's points (lowest
    median Clark-Evans) against the most spread one's, each scored by the SML trained on it (else the mix)."""
    usable = [t for t in tests if t.failure is None and np.isfinite(t.median("clark_evans"))]
    if len(usable) < 2:
        return f"The paper's ordering ({PAPER_ORDERING}) cannot be judged: fewer than two test sets where GA works."
    clustered = min(usable, key=lambda t: t.median("clark_evans"))
    spread = max(usable, key=lambda t: t.median("clark_evans"))
    if clustered is spread or clustered.median("clark_evans") == spread.median("clark_evans"):
        return f"The paper's ordering ({PAPER_ORDERING}) cannot be judged: the test sets' points are alike."
    mixes = [m.name for m in config.mixes if m.name in config.train_on]

    def gain(test: HeldOutSet) -> tuple[str, float, float]:
        for name in [test.domain.name] + mixes + list(config.train_on):
            if (name, test.domain.name) in change:
                return name, *change[(name, test.domain.name)]
        return "—", float("nan"), float("nan")

    (c_by, c_mean, c_sd), (s_by, s_mean, s_sd) = gain(clustered), gain(spread)
    if not (np.isfinite(c_mean) and np.isfinite(s_mean)):
        return f"The paper's ordering ({PAPER_ORDERING}) cannot be judged: a cell has no result."
    margin = float(np.hypot(c_sd, s_sd)) if np.isfinite(c_sd) and np.isfinite(s_sd) else 0.0
    if abs(c_mean - s_mean) <= margin:
        verdict = "is NOT decided here (the difference is within one combined sd)"
    elif c_mean < s_mean:
        verdict = "IS reproduced"
    else:
        verdict = "is NOT reproduced (the ordering is reversed)"

    def describe(test, by, mean, sd):
        return (
            f"{test.domain.name} (Clark-Evans {test.median('clark_evans'):.2f}, hull coverage "
            f"{test.median('coverage'):.2f}; SML trained on {by}) {_pm(mean, sd)}"
        )

    return (
        f"The paper's ordering, {PAPER_ORDERING}, {verdict}: "
        f"{describe(clustered, c_by, c_mean, c_sd)} against {describe(spread, s_by, s_mean, s_sd)}."
    )


def run_transfer_study(config: TransferConfig, progress: bool = True):
    """Train every ``train_on`` source with every seed, evaluate each on every domain; write the tables and the
    heat map (module docstring). Returns an eval.studies.StudyResult whose table is the matrix."""

    out = claim_output(config.out, "out")
    for domain in config.domains:  # every domain's data and settings are checked before any work
        protocol_for(DatasetArg.parse(domain.dataset).kind, domain.protocol)
    for name in config.train_on:
        train_config(config, name, config.seeds[0], progress)
    device = resolve_device(config.device, f"{config.source}: device")
    estimator = MonoChoice.parse(config.mono, config.seed).build(device)
    tests = [prepare_test_set(config, domain, estimator, progress) for domain in config.domains]

    cells: list[Cell] = []
    notes: list[str] = []
    trained: list[str] = []
    network_sizes: dict = {}
    training_notes: dict[str, str] = {}
    # Each source's seeds share one cache: the caches are made first, side by side (a mix's, the largest, first),
    # then every (source, seed) trains side by side.
    processes = config.processes or available_cpus()
    quiet = None if progress else quiet_lightning
    by_size = sorted(config.train_on, key=lambda name: config.mix(name) is None)
    run_jobs(_precompute, [(config, name) for name in by_size], processes, desc="cache", progress=progress)
    jobs = [(config, name, seed, False) for name in config.train_on for seed in config.seeds]
    runs = run_jobs(_train, jobs, processes, desc="train", progress=progress, setup=quiet)
    for (_, name, seed, _), (checkpoint, line) in zip(jobs, runs):
        trained.append(line)
        predictors: dict[DepthRange, SmlPredictor] = {}  # one load of the checkpoint per prediction range
        for test in tests:
            prediction_range = DepthRange(test.protocol.min_pred_m, test.protocol.max_pred_m)
            if prediction_range not in predictors:
                predictors[prediction_range] = SmlPredictor(
                    checkpoint, prediction_range=prediction_range, device=device
                )
            sml = predictors[prediction_range]
            training_notes[name] = sml.training_note()
            used_before = dict(sml.sizes_used)
            frames, _ = evaluate_frames(
                test.stream(),
                estimator,
                test.protocol,
                sml,
                progress=progress,
                desc=f"eval {name} seed {seed} on {test.domain.name}",
                mono_cache=test.mono_cache,
                temporal_ga=TemporalGA.parse(config.temporal_ga),
            )
            for size, n in sml.sizes_used.items():  # this evaluation's frames only (the predictor is shared)
                network_sizes[size] = network_sizes.get(size, 0) + n - used_before.get(size, 0)
            summaries = method_summaries(frames, True)
            scored = summaries["GA only"].n_scored
            cells.append(
                Cell(
                    name,
                    seed,
                    test.domain.name,
                    summaries["GA only"].means if scored else {},
                    summaries["GA+SML"].means if scored else {},
                    scored,
                )
            )

    change = {}
    for name in config.train_on:
        for test in tests:
            values = [c.change for c in cells if c.trained_on == name and c.tested_on == test.domain.name]
            change[(name, test.domain.name)] = _mean_sd(values)

    # ---- the long table: GA once per test set, GA+SML per (trained on, tested on), means over seeds
    columns = [
        Column("trained_on", "trained on"),
        Column("evaluated_on", "evaluated on"),
        Column("transfer", "transfer"),
        Column("method", "method"),
        Column("protocol", "protocol"),
        Column("sparse", "sparse"),
        Column("images", "images"),
        Column("frames", "frames scored"),
        Column("seeds", "seeds"),
        Column("irmse_change", "iRMSE change [%]", 1),
        Column("irmse_change_sd", "sd [%]", 1),
        Column("ga_iabsrel", "GA iAbsRel", 3),
        Column("coverage", "hull coverage", 2),
        Column("clark_evans", "Clark-Evans", 2),
        Column("status", "status"),
    ] + metric_columns()
    table = Table("Transfer study", columns)
    for test in tests:
        common = {
            "evaluated_on": test.domain.name,
            "protocol": test.protocol.name,
            "sparse": test.sparse_text,
            "frames": f"{test.scored} of {test.total}",
            "ga_iabsrel": test.ga_iabsrel,
            "coverage": test.median("coverage"),
            "clark_evans": test.median("clark_evans"),
            "status": "degenerate: " + test.failure if test.failure else "ok",
        }
        table.add(
            trained_on="—", transfer="no training", method="GA only", images=test.scored, **common, **test.summary.means
        )
        for name in config.train_on:
            mine = [c for c in cells if c.trained_on == name and c.tested_on == test.domain.name and c.sml]
            means = {k: float(np.mean([c.sml[k] for c in mine])) for k in (mine[0].sml if mine else {})}
            mean, sd = change[(name, test.domain.name)]
            in_domain = name == test.domain.name or (
                config.mix(name) is not None and test.domain.name in config.mix(name).of
            )
            table.add(
                trained_on=name,
                transfer="in-domain" if name == test.domain.name else ("in the mix" if in_domain else "zero-shot"),
                method="GA+SML",
                images=mine[0].scored if mine else 0,
                seeds=len(mine),
                irmse_change=mean,
                irmse_change_sd=sd,
                **common,
                **means,
            )

    # ---- the matrix: rows = training sources, columns = test sets; then what describes each test set
    matrix_columns = [Column("row", "trained on \\ tested on")] + [
        Column(t.domain.name, f"{t.domain.name} ({t.sparse_text})") for t in tests
    ]
    matrix = Table(
        f"Transfer matrix: iRMSE change of GA+SML against GA, mean ± sd over {len(config.seeds)} training seed(s)",
        matrix_columns,
    )
    for name in config.train_on:
        row = {"row": name}
        for test in tests:
            mean, sd = change[(name, test.domain.name)]
            row[test.domain.name] = f"degenerate ({_pm(mean, sd)})" if test.failure else _pm(mean, sd)
        matrix.add(**row)
    for label, value in (
        ("frames scored", lambda t: f"{t.scored} of {t.total}"),
        ("GA iRMSE [1/km]", lambda t: f"{t.summary.means.get('irmse', float('nan')):.2f}"),
        ("GA iAbsRel", lambda t: f"{t.ga_iabsrel:.3f}"),
        ("points per frame (median)", lambda t: f"{t.median('n_points'):.0f}"),
        ("hull coverage (median)", lambda t: f"{t.median('coverage'):.2f}"),
        ("Clark-Evans (median)", lambda t: f"{t.median('clark_evans'):.2f}"),
    ):
        matrix.add(row=f"*{label}*", **{t.domain.name: value(t) for t in tests})

    # ---- notes
    if estimator.is_stand_in:
        notes.append(f"{STAND_IN_TAG}: the monocular depth ({estimator.label}) is a simulated stand-in.")
    notes.append(ordering_finding(config, tests, change))
    for test in tests:
        if test.failure:
            notes.append(
                f"{test.domain.name} is degenerate: GA itself fails ({test.failure}); its changes are listed "
                "but are neither a gain nor a loss."
            )
    for mix in config.mixes:
        if mix.name not in config.train_on:
            continue
        gaps = []
        for test in tests:
            own = change.get((test.domain.name, test.domain.name))
            if own is None or test.failure:
                continue
            gaps.append(f"{test.domain.name} {change[(mix.name, test.domain.name)][0] - own[0]:+.1f}")
        if gaps:
            notes.append(
                f"The mix ({mix.name}) against the in-domain SML, points of iRMSE change (positive: the mix gains "
                f"less): {', '.join(gaps)}."
            )
    sensor = resolution_record([f for t in tests for f in t.ga], None)
    record = {**sensor, "network_sizes": [[h, w, n] for (h, w), n in sorted(network_sizes.items())]}
    notes.append(resolution_note(record))
    notes.append(
        f"Each cell: {len(config.seeds)} training seed(s) {list(config.seeds)} (network initialisation and "
        f"sampling); the data's seed is {config.seed} for every cell. GA and GA+SML are scored on the same frames "
        "and pixels."
    )
    for name in config.train_on:
        if name in training_notes:
            notes.append(f"{name}: {training_notes[name]}.")
    notes += [f"Trained {line}." for line in trained]
    for test in tests:
        notes += [f"{test.domain.name}: {n}" for n in test.notes]
    table.notes = notes
    matrix.notes = notes
    plain = _plain_config(config)
    temporal_ga = TemporalGA.parse(config.temporal_ga)
    if temporal_ga.enabled:
        notes.append(f"Temporal GA ({temporal_ga.text}, training.temporal) for GA and GA+SML alike.")
    paths = table.write(out, "transfer", config=plain, resolution=record, temporal_ga=temporal_ga.to_dict())
    matrix_paths = matrix.write(
        out,
        "transfer_matrix",
        config=plain,
        temporal_ga=temporal_ga.to_dict(),
        cells=[{**dataclasses.asdict(c), "irmse_change": c.change} for c in cells],
    )
    paths.update({f"matrix_{k}": v for k, v in matrix_paths.items()})
    means = np.array([[change[(n, t.domain.name)][0] for t in tests] for n in config.train_on])
    sds = np.array([[change[(n, t.domain.name)][1] for t in tests] for n in config.train_on])
    labels = [
        f"{t.domain.name}\n{t.scored} of {t.total} scored\nGA iAbsRel {t.ga_iabsrel:.2f}\n"
        f"coverage {t.median('coverage'):.2f}, CE {t.median('clark_evans'):.2f}"
        for t in tests
    ]
    title = f"iRMSE change against GA, mean ± sd over {len(config.seeds)} seed(s)" + (
        f" [{STAND_IN_TAG}]" if estimator.is_stand_in else ""
    )
    paths["heatmap"] = save_figure(
        transfer_heatmap_figure(list(config.train_on), labels, means, sds, [bool(t.failure) for t in tests], title),
        out / "plots" / "transfer_heatmap.png",
    )
    return StudyResult(matrix, paths, notes, table.rows)


def _plain_config(config) -> dict:
    def plain(value):
        if dataclasses.is_dataclass(value):
            return {k: plain(v) for k, v in dataclasses.asdict(value).items()}
        if isinstance(value, tuple):
            return [plain(v) for v in value]
        return value

    return plain(config)

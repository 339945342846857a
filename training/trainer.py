"""SML training with PyTorch Lightning (the paper, §IV "Setup"; docs/design.md §5).

    loss        L1 + 0.5 x multiscale gradient matching (K = 3) on inverse depth over valid pixels (training.losses);
                with optim.temporal_weight > 0, + that weight x the temporal-consistency term on pairs of
                consecutive frames warped with ground-truth poses (training.losses.temporal_consistency)
    optimiser   AdamW (beta 0.9 / 0.999, weight decay 1e-3), lr 5e-4 (TartanAir) / 3e-4 (VOID)
    schedule    StepLR: x0.5 every 5 (TartanAir) / 8 (VOID) epochs, 20 epochs
    precision   "16-mixed" on a GPU (``precision: auto``), 32-bit on the CPU
    parallel    Lightning DDP (``strategy: ddp``; devices and num_nodes from the config)

A YAML config (training/configs/*.yaml) maps onto ``TrainConfig``; every key is checked. ``run_training`` runs
the precompute (training.cache), then fits; checkpoints (ModelCheckpoint) hold the network under ``model.`` in
the official VI-Depth layout, so ``training.sml.load_checkpoint`` reads them strictly, plus the normalisation
statistics in ``hyper_parameters["normalization"]`` for inference. CSV and TensorBoard logs go to
``trainer.out_dir``.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import lightning as L
import torch
from lightning.fabric.utilities.exceptions import MisconfigurationException
from lightning.pytorch.callbacks import LearningRateMonitor, ModelCheckpoint, TQDMProgressBar
from lightning.pytorch.loggers import CSVLogger, TensorBoardLogger
from lightning.pytorch.strategies import DDPStrategy

from visynth.base.checks import positive_int, positive_number
from visynth.base.config import dataclass_from_mapping
from visynth.base.errors import InputError
from visynth.base.io import claim_output, read_yaml_mapping
from visynth.training import sml
from visynth.training.cache import (
    CachedFrames,
    CachedPairs,
    PrecomputeSpec,
    cache_path,
    precompute,
    read_cache_report,
)
from visynth.training.data import DataConfig, load_sections
from visynth.training.losses import GRADIENT_SCALES, GRADIENT_WEIGHT, LossTerms, sml_loss, temporal_consistency
from visynth.training.previous_scale import sample as sample_previous
from visynth.training.scaffold import ScaffoldOptions

CHECKPOINT_DIR = "checkpoints"
SCHEDULES = ("step", "onecycle")


# ------------------------------------------------------------------------------------------- config


@dataclass(frozen=True)
class ModelConfig:
    inputs: tuple[str, ...] = ("ga_depth", "scaffolding")  # the paper's choice; see training.sml.CHANNEL_WIDTHS
    shift_head: bool = False
    depth_range: tuple[float, float] = (0.1, 80.0)  # prediction clamp, metres (TartanAir; VOID 0.1 .. 8)
    encoder_weights: str | None = None  # a local timm tf_efficientnet_lite3 ImageNet state dict
    init_checkpoint: str | None = None  # start from an SML checkpoint's weights (e.g. TartanAir -> VOID fine-tune)
    # what the network's scales ReLU(1 + r) multiply (training.sml): "ga" (VI-Depth) or "scaffolding"
    scale_base: str = "ga"
    # how far (image widths) an anchor's scale reaches beyond the scaffolding's hull (training.scaffold); 0: paper
    scaffold_reach: float = 0.0
    # each anchor's scale: the median over its N nearest anchors (training.scaffold.robust_knots); 1: the paper's
    scaffold_neighbours: int = 1

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "scaffold_reach", positive_number(self.scaffold_reach, "model.scaffold_reach", allow_zero=True)
        )
        positive_int(self.scaffold_neighbours, "model.scaffold_neighbours")
        object.__setattr__(self, "inputs", tuple(self.inputs))
        if self.scale_base not in sml.SCALE_BASES:
            raise InputError(
                f"model.scale_base: unknown {self.scale_base!r}; expected one of {', '.join(sml.SCALE_BASES)}"
            )
        sml.InputSpec(self.inputs)
        near, far = sml._check_depth_range(self.depth_range)
        object.__setattr__(self, "depth_range", (near, far))
        for name in ("encoder_weights", "init_checkpoint"):
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, str(Path(value).expanduser().resolve()))

    @property
    def scaffold(self) -> ScaffoldOptions:
        """How the SML's scaffolding input is built (training.inputs.sml_scaffold)."""
        return ScaffoldOptions(self.scaffold_reach, self.scaffold_neighbours)

    @property
    def spec(self) -> sml.InputSpec:
        return sml.InputSpec(self.inputs)


@dataclass(frozen=True)
class OptimConfig:
    lr: float = 5e-4
    betas: tuple[float, float] = (0.9, 0.999)
    weight_decay: float = 1e-3
    schedule: str = "step"  # step (StepLR) | onecycle (linear warm-up to lr, cosine down; for short runs)
    step_epochs: int = 5  # StepLR step: the learning rate is multiplied by gamma every step_epochs epochs
    gamma: float = 0.5
    warmup: float = 0.1  # onecycle: the share of the steps spent warming up
    gradient_weight: float = GRADIENT_WEIGHT
    gradient_scales: int = GRADIENT_SCALES
    # The temporal-consistency term on consecutive frames of one sequence (training.losses.temporal_consistency);
    # > 0 trains on pairs (training.cache.CachedPairs), ``data.batch_size`` of them per step.
    temporal_weight: float = 0.0

    def __post_init__(self) -> None:
        positive_number(self.lr, "optim.lr")
        positive_number(self.temporal_weight, "optim.temporal_weight", allow_zero=True)
        if self.schedule not in SCHEDULES:
            raise InputError(f"optim.schedule: expected one of {list(SCHEDULES)}, got {self.schedule!r}")
        if isinstance(self.warmup, bool) or not isinstance(self.warmup, (int, float)) or not 0 < self.warmup < 1:
            raise InputError(f"optim.warmup: expected a fraction 0 < warmup < 1, got {self.warmup!r}")
        positive_number(self.weight_decay, "optim.weight_decay", allow_zero=True)
        positive_number(self.gradient_weight, "optim.gradient_weight", allow_zero=True)
        positive_int(self.step_epochs, "optim.step_epochs")
        positive_int(self.gradient_scales, "optim.gradient_scales")
        if not 0 < positive_number(self.gamma, "optim.gamma") <= 1:
            raise InputError(f"optim.gamma: expected 0 < gamma <= 1, got {self.gamma!r}")
        try:
            b1, b2 = (float(b) for b in self.betas)
        except (TypeError, ValueError):
            raise InputError(f"optim.betas: expected two numbers, got {self.betas!r}") from None
        if not (0 <= b1 < 1 and 0 <= b2 < 1):
            raise InputError(f"optim.betas: expected numbers in [0, 1), got {self.betas!r}")
        object.__setattr__(self, "betas", (b1, b2))


@dataclass(frozen=True)
class CheckpointConfig:
    every_n_epochs: int | None = 1
    every_n_train_steps: int | None = None
    save_top_k: int = 1  # with monitor null: keep the newest one only
    monitor: str | None = None  # e.g. val/loss (needs data.val)
    mode: str = "min"
    save_last: bool = False  # also keep last.ckpt
    # The network, its record and the loop counters only, no optimiser state: 86 MB instead of 219 MB for the
    # MiDaS-small SML. Such a checkpoint evaluates and starts a fine-tuning (model.init_checkpoint), but --resume
    # refuses it.
    save_weights_only: bool = False

    def __post_init__(self) -> None:
        if self.every_n_epochs is not None:
            positive_int(self.every_n_epochs, "checkpoint.every_n_epochs", 0)
        if self.every_n_train_steps is not None:
            positive_int(self.every_n_train_steps, "checkpoint.every_n_train_steps", 0)
        positive_int(self.save_top_k, "checkpoint.save_top_k", -1)
        if self.mode not in ("min", "max"):
            raise InputError(f"checkpoint.mode: expected min or max, got {self.mode!r}")
        for name in ("save_last", "save_weights_only"):
            if not isinstance(getattr(self, name), bool):
                raise InputError(f"checkpoint.{name}: expected true or false, got {getattr(self, name)!r}")


@dataclass(frozen=True)
class TrainerConfig:
    out_dir: str = "runs/sml"
    max_epochs: int = 20
    max_steps: int = -1
    accelerator: str = "auto"
    devices: Any = "auto"  # "auto", a count, or a list of device ids
    num_nodes: int = 1
    strategy: str = "auto"  # auto | ddp (multi-GPU / multi-node) | any Lightning strategy name
    ddp_backend: str | None = None  # gloo | nccl; default: nccl on GPUs, gloo on CPUs
    precision: str = "auto"  # auto: 16-mixed when CUDA is available, else 32-true
    log_every_n_steps: int = 50
    num_sanity_val_steps: int = 2
    progress_bar: bool = True
    gradient_clip_val: float | None = None
    max_time: str | None = None  # stop after this wall time of fitting, "DD:HH:MM:SS" (Lightning's max_time)

    def __post_init__(self) -> None:
        positive_int(self.max_epochs, "trainer.max_epochs", -1)
        positive_int(self.max_steps, "trainer.max_steps", -1)
        positive_int(self.num_nodes, "trainer.num_nodes")
        positive_int(self.log_every_n_steps, "trainer.log_every_n_steps")
        positive_int(self.num_sanity_val_steps, "trainer.num_sanity_val_steps", -1)
        if self.ddp_backend not in (None, "gloo", "nccl", "mpi"):
            raise InputError(f"trainer.ddp_backend: expected gloo, nccl or mpi, got {self.ddp_backend!r}")
        object.__setattr__(self, "out_dir", str(Path(self.out_dir).expanduser().resolve()))


@dataclass(frozen=True)
class TrainConfig:
    data: DataConfig
    model: ModelConfig = field(default_factory=ModelConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)
    trainer: TrainerConfig = field(default_factory=TrainerConfig)
    checkpoint: CheckpointConfig = field(default_factory=CheckpointConfig)
    seed: int = 0
    # The seed of the data (sparse points, the stand-in's errors: the cache); None: ``seed``. A study keeps it
    # fixed while ``seed`` varies the network's initialisation and the sampling, so its seeds share one cache.
    data_seed: int | None = None
    source: str = "config"  # where the settings came from, for messages

    def __post_init__(self) -> None:
        positive_int(self.seed, "seed", 0)
        if self.data_seed is not None:
            positive_int(self.data_seed, "data_seed", 0)
        if self.checkpoint.monitor and self.checkpoint.monitor.startswith("val") and self.data.val is None:
            raise InputError(f"{self.source}: checkpoint.monitor {self.checkpoint.monitor!r} needs a data.val source")

    @classmethod
    def from_mapping(cls, mapping: Any, source: str) -> "TrainConfig":
        if not isinstance(mapping, dict) or "data" not in mapping:
            raise InputError(f"{source}: expected a mapping with at least a 'data:' section")

        def load(section, kind):
            return lambda v: dataclass_from_mapping(kind, v, f"{source}: {section}")

        values = load_sections(
            {**mapping, "source": source},
            source,
            data=lambda v: DataConfig.from_mapping(v, source),
            model=load("model", ModelConfig),
            optim=load("optim", OptimConfig),
            trainer=load("trainer", TrainerConfig),
            checkpoint=load("checkpoint", CheckpointConfig),
        )
        return dataclass_from_mapping(cls, values, source)

    def precompute_spec(self) -> PrecomputeSpec:
        seed = self.seed if self.data_seed is None else self.data_seed
        return PrecomputeSpec.from_config(self.data, self.model.depth_range, seed)


def read_config_file(path: str | os.PathLike, what: str, from_mapping):
    """A YAML config file -> ``from_mapping(mapping, str(path))``, every error message starting with the path."""
    path = Path(path)
    mapping = read_yaml_mapping(path, what)
    try:
        return from_mapping(mapping, str(path))
    except InputError as error:
        message = str(error)
        raise InputError(message if message.startswith(str(path)) else f"{path}: {message}") from None


def load_config(path: str | os.PathLike) -> TrainConfig:
    """A training config YAML file -> TrainConfig (relative paths are taken from the working directory)."""
    return read_config_file(path, "training config file", TrainConfig.from_mapping)


# ------------------------------------------------------------------------------------------- Lightning parts


class SMLDataModule(L.LightningDataModule):
    """Precompute in ``prepare_data`` (once per node, before any process reads), Datasets over the cache."""

    def __init__(self, config: TrainConfig, progress: bool = True, report: bool = True) -> None:
        super().__init__()
        self.config = config
        self.print_report = report
        self.spec = config.precompute_spec()
        self.path = cache_path(config.data.cache_dir, self.spec)
        self.progress = progress
        self.report = None
        self.train_set = self.val_set = None
        self._prepared = False

    def prepare_data(self) -> None:
        if self._prepared:  # already done in this process (run_training prepares before fit)
            return
        report = precompute(self.spec, self.config.data.cache_dir, progress=self.progress)
        for line in report.lines() if self.print_report else ():
            print(line, flush=True)
        self._prepared = True

    def setup(self, stage: str | None = None) -> None:
        self.report = read_cache_report(self.path)
        data = self.config.data
        spec = self.config.model.spec
        mix = tuple((name, weight) for name, _, weight in data.train_sources())
        # pairs for the temporal loss and for the previous_scale input (frame a's scale map feeds b)
        kind = CachedPairs if self.config.optim.temporal_weight > 0 or spec.previous_scale else CachedFrames
        scaffold = self.config.model.scaffold
        self.train_set = kind(
            self.path,
            "train",
            spec,
            data.train_size,
            augment=data.augment,
            mix=mix,
            robust=data.robust,
            scaffold=scaffold,
            mono_draws=data.mono_draws,
            scene_scale=data.scene_scale,
        )
        if data.val is not None:
            self.val_set = CachedFrames(self.path, "val", spec, data.train_size, augment=False, scaffold=scaffold)

    def train_dataloader(self):
        return data_loader(self.train_set, self.config.data.batch_size, self.config.data.num_workers, shuffle=True)

    def val_dataloader(self):
        if self.val_set is None:
            return []
        return data_loader(self.val_set, self.config.data.batch_size, self.config.data.num_workers)


def data_loader(
    dataset,
    batch_size: int,
    num_workers: int,
    *,
    shuffle: bool = False,
    sampler=None,
    new_workers_each_epoch: bool = False,
) -> torch.utils.data.DataLoader:
    """The one DataLoader of `train` and `train-mono`. A ``sampler`` draws a fixed count per epoch, so the last
    short batch is dropped. Workers persist across epochs unless ``new_workers_each_epoch``: a worker copies the
    dataset when the epoch's iteration starts, so a dataset whose draws depend on the epoch (train-mono's
    augmentation) needs fresh ones to see it."""
    return torch.utils.data.DataLoader(
        dataset,
        batch_size=batch_size,
        shuffle=shuffle,
        sampler=sampler,
        num_workers=num_workers,
        persistent_workers=num_workers > 0 and not new_workers_each_epoch,
        drop_last=sampler is not None,
        pin_memory=torch.cuda.is_available(),
    )


def build_network(config: ModelConfig) -> sml.ScaleMapLearner:
    if config.init_checkpoint is not None:
        network = sml.load_checkpoint(config.init_checkpoint, depth_range=config.depth_range)
        wanted = sml.ScaleMapLearner.for_inputs(
            config.spec, shift_head=config.shift_head, depth_range=config.depth_range
        ).config()
        if (
            network.in_channels != wanted["in_channels"]
            or network.has_shift_head != config.shift_head
            or network.scale_base != config.scale_base
        ):
            raise InputError(
                f"{config.init_checkpoint}: the checkpoint has {network.in_channels} input channel(s), "
                f"shift head {network.has_shift_head} and scale base {network.scale_base}; the config asks for "
                f"{list(config.inputs)} ({wanted['in_channels']}), shift head {config.shift_head} and scale base "
                f"{config.scale_base}"
            )
        network.inputs = config.spec
        # input settings, not weights: a fine-tune may change them
        network.scaffold_reach, network.scaffold_neighbours = config.scaffold_reach, config.scaffold_neighbours
        return network.train()
    return sml.ScaleMapLearner.for_inputs(
        config.spec,
        shift_head=config.shift_head,
        depth_range=config.depth_range,
        encoder_weights=config.encoder_weights,
        scale_base=config.scale_base,
        scaffold_reach=config.scaffold_reach,
        scaffold_neighbours=config.scaffold_neighbours,
    )


class LossModule(L.LightningModule):
    """The Lightning steps `visynth train` and `visynth train-mono` share: ``self.model`` (the only parameters),
    ``self.optim`` (OptimConfig), and ``_losses(batch) -> (prediction, training.losses.LossTerms)``; the
    training step logs the terms (the data term as ``train/<depth_term>``), ``log_validation`` the validation
    loss beside a subclass's metrics, and the optimiser is AdamW with the configured schedule."""

    depth_term = "depth"

    def _losses(self, batch):
        raise NotImplementedError

    def training_step(self, batch, batch_idx):
        _, terms = self._losses(batch)
        n = batch["x"].shape[0]
        self.log("train/loss", terms.total, prog_bar=True, on_step=True, on_epoch=True, batch_size=n)
        self.log(f"train/{self.depth_term}", terms.depth, on_step=True, on_epoch=True, batch_size=n)
        self.log("train/gradient", terms.gradient, on_step=True, on_epoch=True, batch_size=n)
        if terms.temporal is not None:
            self.log("train/temporal", terms.temporal, on_step=True, on_epoch=True, batch_size=n)
        return terms.total

    def log_validation(self, terms, n: int, metrics: dict, prog_bar: tuple[str, ...] = ()) -> None:
        self.log("val/loss", terms.total, prog_bar=True, on_epoch=True, sync_dist=True, batch_size=n)
        for name, value in metrics.items():
            self.log(name, value, prog_bar=name in prog_bar, on_epoch=True, sync_dist=True, batch_size=n)

    def configure_optimizers(self):
        # The fused kernel is several times faster than the per-tensor loop on the CPU and is CUDA's fast path.
        fused = self.device.type in ("cpu", "cuda")
        optimizer = torch.optim.AdamW(
            self.model.parameters(),
            lr=self.optim.lr,
            betas=self.optim.betas,
            weight_decay=self.optim.weight_decay,
            fused=fused,
        )
        if self.optim.schedule == "onecycle":
            total = self.trainer.estimated_stepping_batches
            if total == float("inf"):
                raise InputError("optim.schedule onecycle needs a finite run: set trainer.max_steps or max_epochs")
            scheduler = torch.optim.lr_scheduler.OneCycleLR(
                optimizer, max_lr=self.optim.lr, total_steps=max(2, int(total)), pct_start=self.optim.warmup
            )
            return {"optimizer": optimizer, "lr_scheduler": {"scheduler": scheduler, "interval": "step"}}
        scheduler = torch.optim.lr_scheduler.StepLR(optimizer, step_size=self.optim.step_epochs, gamma=self.optim.gamma)
        return {"optimizer": optimizer, "lr_scheduler": {"scheduler": scheduler, "interval": "epoch"}}


class SMLModule(LossModule):
    """The ScaleMapLearner (``self.model``: the only parameters, hence the official ``model.`` keys) + loss."""

    depth_term = "l1"

    def __init__(self, model: ModelConfig, optim: OptimConfig) -> None:
        super().__init__()
        self.model = build_network(model)
        self.optim = optim
        self.save_hyperparameters({"sml": self.model.config(), "optim": dataclasses.asdict(optim)})

    def forward(self, x: torch.Tensor, ga_inv: torch.Tensor, scaffold: torch.Tensor | None = None):
        return self.model(x, ga_inv, scaffold)

    def _losses(self, batch):
        pair = batch.get("next")
        if pair is None:
            pred, _ = self.model(batch["x"], batch["ga_inv"], batch["scaffold"])
            terms = sml_loss(
                pred, batch["target_inv"], batch["target_valid"], self.optim.gradient_weight, self.optim.gradient_scales
            )
            return pred, terms
        # a pair (training.cache.CachedPairs): the data terms over both frames, and the temporal term between them
        keys = ("x", "ga_inv", "scaffold", "target_inv", "target_valid")
        both = {key: torch.cat([batch[key], pair[key]]) for key in keys}
        if self.model.inputs is not None and self.model.inputs.previous_scale:
            # a's scale map (its previous_scale the identity) without gradient (detached: at inference the previous
            # map is a given input), warped into b by the ground truth (training.previous_scale); then both frames
            # in one forward pass as below, so BatchNorm sees the same batch as the other pair runs (two passes
            # of half the batch each trained a much worse network: docs/results/2026-12-24-previous-scale.md)
            with torch.no_grad():
                _, scales_a = self.model(batch["x"], batch["ga_inv"], batch["scaffold"])
            warped = sample_previous(scales_a, batch["back_u"], batch["back_v"], batch["back_valid"])
            x_b = pair["x"].clone()
            channel = self.model.inputs.offset(sml.PREVIOUS_SCALE)
            x_b[:, channel : channel + 1] = warped - 1.0  # the channel's encoding (training.sml.stack_inputs)
            both["x"] = torch.cat([batch["x"], x_b])
        pred, _ = self.model(both["x"], both["ga_inv"], both["scaffold"])
        terms = sml_loss(
            pred, both["target_inv"], both["target_valid"], self.optim.gradient_weight, self.optim.gradient_scales
        )
        pred_a, pred_b = pred.chunk(2)
        temporal = temporal_consistency(
            pred_a,
            pred_b,
            batch["warp_u"],
            batch["warp_v"],
            batch["warp_ray_z"],
            batch["warp_t_z"],
            batch["warp_valid"],
        )
        total = terms.total + self.optim.temporal_weight * temporal
        return pred_a, LossTerms(total=total, depth=terms.depth, gradient=terms.gradient, temporal=temporal)

    def validation_step(self, batch, batch_idx):
        pred, terms = self._losses(batch)
        valid = batch["target_valid"]
        count = valid.sum().clamp_min(1)
        # Pixel-averaged iMAE in 1/km, for the SML and for its GA input (the baseline it has to beat).
        sml_imae = torch.where(valid, (pred.float() - batch["target_inv"]).abs(), 0).sum() / count * 1000
        ga_imae = torch.where(valid, (batch["ga_inv"] - batch["target_inv"]).abs(), 0).sum() / count * 1000
        self.log_validation(terms, batch["x"].shape[0], {"val/imae_per_km": sml_imae, "val/ga_imae_per_km": ga_imae})

    def on_save_checkpoint(self, checkpoint: dict) -> None:
        datamodule = getattr(self.trainer, "datamodule", None)
        report = getattr(datamodule, "report", None)
        if report is None:
            return
        hyper = checkpoint.setdefault("hyper_parameters", {})
        hyper["normalization"] = report.stats.to_dict()
        spec = datamodule.spec
        hyper["data"] = {
            "mono": report.mono_label,
            "mono_is_stand_in": report.stand_in,
            "cache": str(report.path),
            "valid_range": [spec.valid_range.min_depth, spec.valid_range.max_depth],
            # The scale the network learned at (training.inputs.NetworkSize): eval and infer run at it by default.
            "train_size": list(datamodule.config.data.train_size),
            "cache_size": list(spec.cache_size) if spec.cache_size else None,
            "degenerate_frames": {name: split.too_few_points for name, split in report.splits.items()},
            # What the SML was trained on, for robustness to a change of source (`visynth eval` prints it).
            "train_sparse": datamodule.config.data.sparse_record(),
            "robust": datamodule.config.data.robust.to_dict(),
            "mono_draws": datamodule.config.data.mono_draws,  # the stand-in's draws each sample chose from
            "scene_scale": list(datamodule.config.data.scene_scale),  # the factors each sample's depths were drawn in
        }
        # the temporal loss it trained with (0: per-frame training); also in hyper_parameters["optim"]
        hyper["temporal"] = {
            "weight": float(self.optim.temporal_weight),
            "pairs": len(datamodule.train_set) if isinstance(datamodule.train_set, CachedPairs) else 0,
            # the previous_scale input (also in hyper_parameters["sml"]["inputs"]): how it was warped in training
            "previous_scale": {"warp": "ground truth depth and poses", "detached": True}
            if datamodule.config.model.spec.previous_scale
            else None,
        }


def resolve_precision(trainer: TrainerConfig, where: str) -> str:
    cuda = torch.cuda.is_available() and trainer.accelerator in ("auto", "gpu", "cuda")
    if trainer.precision == "auto":
        return "16-mixed" if cuda else "32-true"
    if trainer.precision in ("16-mixed", "16", 16) and not cuda:
        raise InputError(f"{where}: trainer.precision {trainer.precision!r} needs a CUDA GPU; use auto or 32-true")
    return str(trainer.precision)


def resolve_strategy(trainer: TrainerConfig):
    if trainer.strategy == "ddp":
        # refinenet4.resConfUnit1 is in the official layout but never used (no skip input at the deepest level).
        return DDPStrategy(find_unused_parameters=True, process_group_backend=trainer.ddp_backend)
    return trainer.strategy


def build_trainer(config, filename: str = "sml-{epoch:03d}-{step:07d}") -> L.Trainer:
    """A Lightning Trainer from a config's ``trainer`` / ``checkpoint`` sections (`visynth train` and
    `visynth train-mono` both; ``config.data.val`` says whether validation runs)."""
    t, c = config.trainer, config.checkpoint
    out = Path(t.out_dir)
    # CheckpointConfig's keys are ModelCheckpoint's own arguments.
    checkpoint = ModelCheckpoint(dirpath=out / CHECKPOINT_DIR, filename=filename, **dataclasses.asdict(c))
    callbacks = [checkpoint, LearningRateMonitor(logging_interval="epoch")]
    if t.progress_bar:
        callbacks.append(TQDMProgressBar())
    loggers = [CSVLogger(out, name="csv"), TensorBoardLogger(out, name="tensorboard", default_hp_metric=False)]
    try:
        return L.Trainer(
            accelerator=t.accelerator,
            devices=t.devices,
            num_nodes=t.num_nodes,
            strategy=resolve_strategy(t),
            precision=resolve_precision(t, config.source),
            max_epochs=t.max_epochs,
            max_steps=t.max_steps,
            max_time=t.max_time,
            log_every_n_steps=t.log_every_n_steps,
            num_sanity_val_steps=t.num_sanity_val_steps,
            limit_val_batches=None if config.data.val is not None else 0,
            gradient_clip_val=t.gradient_clip_val,
            enable_progress_bar=t.progress_bar,
            enable_model_summary=t.progress_bar,
            callbacks=callbacks,
            logger=loggers,
            default_root_dir=out,
        )
    except (MisconfigurationException, ValueError) as error:
        raise InputError(f"{config.source}: trainer settings: {error}") from None


def end_process_group() -> None:
    """After a successful fit: every rank waits for the others, then tears its DDP process group down. Lightning
    destroys the group at exit only for NCCL; a gloo group (CPU DDP) was left to the interpreter's exit with its
    C++ threads running (seen in /proc after a 2-rank fit: pt_gloo_runloop x2 and gloo_tcp_loop in each rank,
    rank 0's TCPStore server pt_tcpstore_uv). Static destruction then meets a std::thread still joinable and
    calls std::terminate: SIGABRT (-6), "terminate called without an active exception", now and then, more often
    under load: the flake of test_two_process_cpu_ddp_trains_and_saves_one_checkpoint. With the group destroyed
    here, none of these threads is left (test_a_ddp_fit_leaves_no_process_group_or_gloo_thread_behind), and the
    DataLoader's workers are already shut down by Lightning's fit teardown. Not on failure: a rank still in a
    collective would hang the others' barrier."""
    if torch.distributed.is_available() and torch.distributed.is_initialized():
        torch.distributed.barrier()
        torch.distributed.destroy_process_group()


def read_training_checkpoint(path: Path, weights_setting: str) -> dict:
    """A checkpoint to resume from: a Lightning training checkpoint (optimiser and loop state included), else one
    message naming the setting that starts from its weights instead."""
    checkpoint = sml.read_checkpoint(path)
    missing = [k for k in ("state_dict", "optimizer_states", "loops", "epoch", "global_step") if k not in checkpoint]
    if missing:
        raise InputError(
            f"{path}: not a Lightning training checkpoint (no {', '.join(missing)}), so training cannot "
            f"resume from it; to start from its weights set {weights_setting} instead"
        )
    return checkpoint


def check_resume_checkpoint(path: str | os.PathLike, config: ModelConfig) -> Path:
    """A checkpoint to resume from must be a Lightning training checkpoint of the configured network."""
    path = Path(path)
    read_training_checkpoint(path, "model.init_checkpoint")
    network = sml.load_checkpoint(path)  # strict key check, with foreign / missing keys named
    wanted = config.spec.count
    if network.in_channels != wanted or network.has_shift_head != config.shift_head:
        raise InputError(
            f"{path}: the checkpoint's network has {network.in_channels} input channel(s) and shift head "
            f"{network.has_shift_head}; the config asks for {wanted} and {config.shift_head}"
        )
    return path


@dataclass(frozen=True)
class TrainResult:
    checkpoints: tuple[Path, ...]
    epoch: int
    global_step: int
    log_dir: Path | None
    is_global_zero: bool = True


def spawned_by_launcher() -> bool:
    """True in processes Lightning's launchers (or torchrun / SLURM) started; they must not precompute eagerly."""
    return any(key in os.environ for key in ("LOCAL_RANK", "RANK", "SLURM_PROCID"))


def run_training(
    config: TrainConfig,
    resume: str | os.PathLike | None = None,
    precompute_only: bool = False,
    progress: bool | None = None,
    report: bool = True,
) -> TrainResult | None:
    """Precompute (or reuse) the cache, then fit. Returns None with ``precompute_only``. ``report``: print the
    cache's report; False where the caller made the cache and printed it (the demo's and the study's seeds)."""
    progress = config.trainer.progress_bar if progress is None else progress
    L.seed_everything(config.seed, workers=True, verbose=False)
    if resume is not None:
        check_resume_checkpoint(resume, config.model)
    # The output folders, checked before the precompute (which can take hours), not after it.
    claim_output(config.data.cache_dir, f"{config.source}: data.cache_dir")
    claim_output(config.trainer.out_dir, f"{config.source}: trainer.out_dir")
    datamodule = SMLDataModule(config, progress=progress, report=report)
    if not spawned_by_launcher():
        # Here, before any process group exists, errors end cleanly and a long precompute cannot time out a
        # DDP barrier; Lightning's own prepare_data call then finds the finished cache.
        datamodule.prepare_data()
    if precompute_only:
        return None
    module = SMLModule(config.model, config.optim)
    trainer = build_trainer(config)
    trainer.fit(module, datamodule=datamodule, ckpt_path=str(resume) if resume is not None else None, weights_only=True)
    kept = sorted(Path(config.trainer.out_dir, CHECKPOINT_DIR).glob("*.ckpt"))
    result = TrainResult(
        tuple(kept),
        trainer.current_epoch,
        trainer.global_step,
        Path(trainer.log_dir) if trainer.log_dir else None,  # a collective under DDP: before the group ends
        trainer.is_global_zero,
    )
    end_process_group()
    return result

"""`visynth train-mono`'s run: the DataModule and LightningModule on `visynth train`'s trainer, resume checks, and
the official-layout export of a MiDaS-small network."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import lightning as L

from visynth.base.errors import InputError
from visynth.base.io import claim_output
from visynth.training.mono.checkpoint import load_visynth_mono, save_midas_small
from visynth.training.mono.config import MonoModelConfig, MonoTrainConfig
from visynth.training.mono.datamodule import MonoDataModule
from visynth.training.mono.module import MonoModule
from visynth.training.trainer import build_trainer, end_process_group, read_training_checkpoint, spawned_by_launcher

CHECKPOINT_NAME = "mono-{epoch:03d}-{step:07d}"


@dataclass(frozen=True)
class MonoTrainResult:
    checkpoints: tuple[Path, ...]
    exported: Path | None  # midas_small.pt (official layout) when the architecture is MiDaS-small's
    epoch: int
    global_step: int
    log_dir: Path | None
    is_global_zero: bool = True


def check_mono_resume(path: str | os.PathLike, config: MonoModelConfig) -> Path:
    path = Path(path)
    read_training_checkpoint(path, "model.init_weights")
    network, _ = load_visynth_mono(path)
    if network.config != config.network():
        raise InputError(
            f"{path}: the checkpoint's network is {network.config}; the config asks for {config.network()}"
        )
    return path


def run_mono_training(
    config: MonoTrainConfig, resume: str | os.PathLike | None = None, progress: bool | None = None
) -> MonoTrainResult:
    progress = config.trainer.progress_bar if progress is None else progress
    L.seed_everything(config.seed, workers=True, verbose=False)
    if resume is not None:
        check_mono_resume(resume, config.model)
    # The output folders, checked before the cache is built, not after it.
    claim_output(config.data.cache_dir, f"{config.source}: data.cache_dir")
    claim_output(config.trainer.out_dir, f"{config.source}: trainer.out_dir")
    datamodule = MonoDataModule(config, progress=progress)
    if not spawned_by_launcher():
        datamodule.prepare_data()  # before any process group: errors end cleanly, no DDP barrier times out
    module = MonoModule(config)
    trainer = build_trainer(config, filename=CHECKPOINT_NAME)
    trainer.fit(module, datamodule=datamodule, ckpt_path=str(resume) if resume is not None else None, weights_only=True)
    out = Path(config.trainer.out_dir)
    kept = tuple(sorted((out / "checkpoints").glob("*.ckpt")))
    exported = None
    if trainer.is_global_zero and config.model.network().is_official:
        trained_by = {"command": "visynth train-mono", "seed": config.seed, "global_step": trainer.global_step}
        exported = save_midas_small(module.model, out / "midas_small.pt", trained_by=trained_by)
    result = MonoTrainResult(
        kept,
        exported,
        trainer.current_epoch,
        trainer.global_step,
        Path(trainer.log_dir) if trainer.log_dir else None,
        trainer.is_global_zero,
    )
    end_process_group()  # CPU DDP's gloo group: see training.trainer.end_process_group
    return result

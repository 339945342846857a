"""train-mono's Lightning DataModule: one cache per source (built before any process group), the sources mixed by
their weights (a weighted sampler), and the trivial baseline image of the training set."""

from __future__ import annotations

from pathlib import Path

import lightning as L
import numpy as np
import torch

from visynth.training.mono.cache import build_mono_cache, mono_cache_path
from visynth.training.mono.config import MonoTrainConfig
from visynth.training.mono.dataset import MonoFrames, mean_inverse_depth_image
from visynth.training.trainer import data_loader


class MonoDataModule(L.LightningDataModule):
    def __init__(self, config: MonoTrainConfig, progress: bool = True) -> None:
        super().__init__()
        self.config = config
        self.progress = progress
        self.train_paths: list[Path] = []
        self.val_path: Path | None = None
        self.baseline: np.ndarray | None = None
        self.train_set = self.val_set = None

    def prepare_data(self) -> None:
        d = self.config.data
        build = lambda s: build_mono_cache(s, d.cache_dir, d.cache_size, d.valid_range, self.config.seed, self.progress)  # noqa: E731
        self.train_paths = [build(s) for s in d.sources]
        self.val_path = build(d.val) if d.val is not None else None

    def setup(self, stage: str | None = None) -> None:
        if not self.train_paths:
            d = self.config.data
            self.train_paths = [
                mono_cache_path(d.cache_dir, s, d.cache_size, d.valid_range, self.config.seed) for s in d.sources
            ]
            if d.val is not None:
                self.val_path = mono_cache_path(d.cache_dir, d.val, d.cache_size, d.valid_range, self.config.seed)
        d = self.config.data
        self.train_set = MonoFrames(self.train_paths, d.train_size, d.augment, self.config.seed, d.in_memory)
        if self.val_path is not None:
            self.val_set = MonoFrames([self.val_path], d.train_size, augment=None, in_memory=d.in_memory)
        if self.baseline is None:
            self.baseline = mean_inverse_depth_image(self.train_set, self.progress)

    def sampler(self):
        weights = []
        for source, length in zip(self.config.data.sources, self.train_set.lengths):
            weights += [source.weight / length] * length
        count = self.config.data.samples_per_epoch or len(self.train_set)
        generator = torch.Generator().manual_seed(self.config.seed)
        return torch.utils.data.WeightedRandomSampler(weights, count, replacement=True, generator=generator)

    def train_dataloader(self):
        self.train_set.epoch = self.trainer.current_epoch if self.trainer is not None else 0
        d = self.config.data
        return data_loader(
            self.train_set, d.batch_size, d.num_workers, sampler=self.sampler(), new_workers_each_epoch=True
        )

    def val_dataloader(self):
        d = self.config.data
        return data_loader(self.val_set, d.batch_size, d.num_workers) if self.val_set is not None else []

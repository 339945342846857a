"""train-mono's LightningModule: MidasNet_small (``model.``) with the scale-and-shift-invariant loss, validated by
aligned AbsRel; checkpoints carry the trivial baseline image."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import torch
from torch import nn

from visynth.training.align import DepthRange
from visynth.training.losses import ssi_loss
from visynth.training.mono.checkpoint import BASELINE_KEY, init_from
from visynth.training.mono.config import MonoTrainConfig
from visynth.training.mono.metrics import aligned_absrel
from visynth.training.mono.network import MidasSmall
from visynth.training.trainer import LossModule


class MonoModule(LossModule):
    """MidasNet_small (``self.model``, the only parameters: the official layout under ``model.``) + SSI loss."""

    depth_term = "ssi"

    def __init__(self, config: MonoTrainConfig) -> None:
        super().__init__()
        m = config.model
        self.model = MidasSmall(m.network(), encoder_weights=m.encoder_weights)
        if m.init_weights is not None:
            init_from(self.model, Path(m.init_weights))
        else:
            # From scratch, the head's final ReLU sees a near-constant negative input and every pixel starts dead
            # (zero output, zero gradient); a positive bias starts it in the live range.
            nn.init.constant_(self.model.scratch.output_conv[4].bias, 1.0)
        self.loss = config.loss
        self.optim = config.optim
        self.depth_range = DepthRange(*config.data.valid_range)  # eval-mono's prediction range is its protocol's
        self.save_hyperparameters(
            {
                "mono": {
                    "network": m.network().to_dict(),
                    "input_bound": max(config.data.train_size),
                    "train_size": list(config.data.train_size),
                    "valid_range": list(config.data.valid_range),
                },
                "loss": dataclasses.asdict(config.loss),
                "optim": dataclasses.asdict(config.optim),
            }
        )

    def forward(self, x):
        return self.model(x)

    def _losses(self, batch):
        pred = self.model(batch["x"])
        terms = ssi_loss(
            pred,
            batch["target_inv"][:, 0],
            batch["target_valid"][:, 0],
            self.loss.alignment,
            self.loss.gradient_weight,
            self.loss.gradient_scales,
            self.loss.trim,
        )
        return pred, terms

    def validation_step(self, batch, batch_idx):
        pred, terms = self._losses(batch)
        self.log_validation(terms, batch["x"].shape[0], {})
        absrel, fitted = self.validation_absrel(pred, batch)
        scored = int(fitted.sum())
        # The mean over the images that could be aligned, weighted by their count: over an epoch, the mean per image
        # that eval-mono reports for the same frames.
        value = absrel[fitted].sum() / max(scored, 1)
        self.log("val/absrel", value.float(), prog_bar=True, on_epoch=True, sync_dist=True, batch_size=max(scored, 1))

    def validation_absrel(self, pred: torch.Tensor, batch: dict) -> tuple[torch.Tensor, torch.Tensor]:
        """Per image: (aligned AbsRel, could be aligned), training.mono.metrics' score as eval-mono computes it."""
        absrel, fitted, _ = aligned_absrel(
            pred, batch["target_inv"][:, 0], batch["target_valid"][:, 0], self.depth_range
        )
        return absrel, fitted

    def on_train_epoch_start(self) -> None:
        # The augmentation draws from stream(seed, epoch, index): a new epoch must reach the dataset before this
        # epoch's loader iterator (and its workers, which are not persistent) is made, or every epoch would
        # repeat the first one's crops and noise.
        train_set = getattr(getattr(self.trainer, "datamodule", None), "train_set", None)
        if train_set is not None:
            train_set.epoch = self.current_epoch

    def on_save_checkpoint(self, checkpoint: dict) -> None:
        baseline = getattr(getattr(self.trainer, "datamodule", None), "baseline", None)
        if baseline is not None:
            checkpoint[BASELINE_KEY] = torch.from_numpy(np.asarray(baseline, np.float32))

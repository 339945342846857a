"""``visynth``: a network `visynth train-mono` trained, of any encoder, run at its training resolution bound."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from visynth.training.mono.checkpoint import load_visynth_mono
from visynth.training.mono.estimator import MonoEstimator
from visynth.training.mono.network import MIDAS_SMALL_SIZE, predict_inverse_depth


class VisynthMonoEstimator(MonoEstimator):
    """A network `visynth train-mono` trained (any encoder), run at its training resolution bound."""

    def __init__(self, weights: str | Path, device: str = "cpu") -> None:
        network, saved = load_visynth_mono(weights)
        self.network = network.to(device)
        self.device = device
        self.bound = int(saved.get("input_bound", MIDAS_SMALL_SIZE))
        self.label = f"visynth mono ({network.config.encoder}: {Path(weights).name})"

    def predict(self, rgb, *, name=None, depth=None, instances=None) -> np.ndarray:
        return predict_inverse_depth(self.network, rgb, self.bound, self.device)

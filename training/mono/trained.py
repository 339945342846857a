"""``visynth``: a network `visynth train-mono` trained, of any encoder, run at its training resolution bound; on
torch, or on ONNX Runtime (``runtime="onnx"``, or a ``.onnx`` file `visynth export-model` wrote)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from visynth.training.mono.estimator import MonoEstimator
from visynth.training.mono.network import MIDAS_SMALL_SIZE, predict_inverse_depth


class VisynthMonoEstimator(MonoEstimator):
    """A network `visynth train-mono` trained (any encoder), run at its training resolution bound."""

    def __init__(self, weights: str | Path, device: str = "cpu", runtime: str = "torch") -> None:
        from visynth.training.onnx import OnnxMono, check_runtime

        weights = Path(weights)
        if weights.suffix == ".onnx":  # an exported network runs where it can: ONNX Runtime, on the CPU
            runtime, device = "onnx", "cpu"
        self.runtime = check_runtime(runtime, device)
        if weights.suffix == ".onnx":
            self.network, meta = OnnxMono.from_file(weights)
            saved, encoder = meta.get("mono") or {}, "exported"
        else:
            from visynth.training.mono.checkpoint import load_visynth_mono

            network, saved = load_visynth_mono(weights)
            encoder = network.config.encoder
            self.network = OnnxMono(network) if runtime == "onnx" else network.to(device)
        self.device = "cpu" if runtime == "onnx" else device
        self.bound = int(saved.get("input_bound", MIDAS_SMALL_SIZE))
        on = "; ONNX Runtime" if runtime == "onnx" else ""
        self.label = f"visynth mono ({encoder}: {weights.name}{on})"

    def predict(self, rgb, *, name=None, depth=None, instances=None) -> np.ndarray:
        return predict_inverse_depth(self.network, rgb, self.bound, self.device)

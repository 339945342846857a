"""``midas_small``: MiDaS v2.1 small, from the released ``midas_v21_small_256.pt`` or a `visynth train-mono`
checkpoint of that architecture, run as MiDaS runs it (input bound 256)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from visynth.training.mono.checkpoint import load_midas_small_and_origin
from visynth.training.mono.estimator import MonoEstimator
from visynth.training.mono.network import MIDAS_SMALL_SIZE, predict_inverse_depth


class MidasSmallEstimator(MonoEstimator):
    """MiDaS v2.1 small (the official file, or a train-mono checkpoint of the official architecture)."""

    def __init__(self, weights: str | Path, device: str = "cpu", runtime: str = "torch") -> None:
        from visynth.training.onnx import OnnxMono, check_runtime

        self.runtime = check_runtime(runtime, device)
        network, trained_here = load_midas_small_and_origin(weights)
        self.network = OnnxMono(network) if runtime == "onnx" else network.to(device)
        self.device = "cpu" if runtime == "onnx" else device
        self.label = f"midas_small ({Path(weights).name}" + (", trained by visynth train-mono" if trained_here else "")
        self.label += "; ONNX Runtime)" if runtime == "onnx" else ")"
        # The paper's MiDaS-small rows are the released weights' baseline, not that of a network trained here.
        self.paper_model = None if trained_here else "MiDaS-small"

    def predict(self, rgb, *, name=None, depth=None, instances=None) -> np.ndarray:
        return predict_inverse_depth(self.network, rgb, MIDAS_SMALL_SIZE, self.device)

"""``hf``: a local Hugging Face transformers depth model folder (an optional extra; transformers is imported
only when one is built)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from torch.nn import functional as F

from visynth.base.errors import InputError
from visynth.training.mono.estimator import MonoEstimator, check_output_kind, check_rgb, to_inverse_depth


class HFEstimator(MonoEstimator):
    """A local transformers depth model folder (AutoModelForDepthEstimation + AutoImageProcessor, offline).

    kind: what the model predicts: 'inverse_depth' (DPT / MiDaS / Depth Anything relative) or 'depth' (metric
    models such as ZoeDepth or Depth Anything metric; inverted here).
    """

    def __init__(self, folder: str | Path, device: str = "cpu", kind: str = "inverse_depth") -> None:
        folder = Path(folder)
        self.kind = check_output_kind(kind, "hf estimator")
        try:
            import transformers
        except ImportError:
            raise InputError(
                "the 'hf' monocular estimator needs Hugging Face transformers: pip install transformers"
            ) from None
        if not (folder / "config.json").is_file():
            raise InputError(f"{folder}: not a Hugging Face model folder (no config.json)")
        try:
            self.processor = transformers.AutoImageProcessor.from_pretrained(folder, local_files_only=True)
            self.network = transformers.AutoModelForDepthEstimation.from_pretrained(folder, local_files_only=True)
        except (OSError, ValueError, KeyError) as error:
            raise InputError(f"{folder}: could not load a transformers depth model: {error}") from None
        self.network = self.network.to(device).eval()
        self.device = device
        self.label = f"hf ({self.network.config.model_type}: {folder.name})"

    def predict(self, rgb, *, name=None, depth=None, instances=None) -> np.ndarray:
        rgb = check_rgb(rgb)
        inputs = self.processor(images=rgb, return_tensors="pt")
        with torch.inference_mode():
            predicted = self.network(pixel_values=inputs["pixel_values"].to(self.device)).predicted_depth
            predicted = F.interpolate(predicted[:, None], size=rgb.shape[:2], mode="bicubic", align_corners=False)
        return to_inverse_depth(predicted[0, 0].float().cpu().numpy(), self.kind)

"""MidasNet_small: MiDaS v2.1 small as released (timm tf_efficientnet_lite3, 64 features, the official key
layout), or the same decoder on any timm encoder; and MiDaS's inference transform (``predict_inverse_depth``)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from visynth.base.errors import InputError
from visynth.training import sml
from visynth.training.mono.estimator import check_rgb

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
MIDAS_SMALL_SIZE = 256  # MiDaS small's network input bound (resize "upper_bound", multiple of 32)
MIDAS_SMALL_FILE = "midas_v21_small_256.pt"


class TimmFeatureEncoder(nn.Module):
    """Any timm model as a MiDaS encoder: its feature maps at strides 4 / 8 / 16 / 32 (timm features_only)."""

    def __init__(self, name: str, weights: str | Path | None = None) -> None:
        super().__init__()
        import timm  # as sml.build_encoder: timm's ~3 s of imports only where a network is built

        try:
            probe = timm.create_model(name, pretrained=False, features_only=True)
        except (RuntimeError, ValueError, TypeError) as error:  # an unknown name, or no features_only support
            raise InputError(f"encoder {name!r}: not a timm model with feature maps ({error})") from None
        reductions = list(probe.feature_info.reduction())
        if not all(r in reductions for r in sml.ENCODER_STRIDES):
            raise InputError(f"encoder {name!r}: needs feature maps at strides {sml.ENCODER_STRIDES}, has {reductions}")
        indices = tuple(len(reductions) - 1 - reductions[::-1].index(r) for r in sml.ENCODER_STRIDES)  # the deepest
        self.body = timm.create_model(name, pretrained=False, features_only=True, out_indices=indices)
        self.channels = tuple(self.body.feature_info.channels())
        if weights is not None:
            state = sml.read_weights_file(Path(weights), f"a timm {name} state dict")
            missing, _ = self.body.load_state_dict(state, strict=False)
            if missing:
                raise InputError(f"{weights}: not a timm {name} state dict; missing {sml._describe_keys(missing)}")

    def forward(self, x: torch.Tensor) -> list[torch.Tensor]:
        return self.body(x)


@dataclass(frozen=True)
class MidasNetConfig:
    """Which MidasNet_small to build: the official one by default (tf_efficientnet_lite3, 64 features)."""

    encoder: str = sml.ENCODER_NAME
    features: int = sml.FEATURES

    def __post_init__(self) -> None:
        if not isinstance(self.encoder, str) or not self.encoder:
            raise InputError(f"model.encoder: expected a timm model name, got {self.encoder!r}")
        features = self.features
        if not isinstance(features, int) or isinstance(features, bool) or features < 8 or features % 2:
            raise InputError(f"model.features: expected an even integer >= 8, got {self.features!r}")

    @property
    def is_official(self) -> bool:
        """The layout of midas_v21_small_256.pt."""
        return self.encoder == sml.ENCODER_NAME and self.features == sml.FEATURES

    def to_dict(self) -> dict:
        return {"encoder": self.encoder, "features": self.features}


class MidasSmall(nn.Module):
    """MiDaS v2.1 small (MidasNet_small) with the official key layout (`pretrained.*`, `scratch.*`,
    `scratch.output_conv.N.*`); with another `config.encoder` the same decoder on that timm encoder."""

    def __init__(self, config: MidasNetConfig | None = None, encoder_weights: str | Path | None = None) -> None:
        super().__init__()
        self.config = config or MidasNetConfig()
        if self.config.encoder == sml.ENCODER_NAME:
            self.pretrained = sml.build_encoder(encoder_weights)
            channels = sml.ENCODER_CHANNELS
        else:
            self.pretrained = TimmFeatureEncoder(self.config.encoder, encoder_weights)
            channels = self.pretrained.channels
        self.scratch = sml.build_scratch(channels, self.config.features)
        self.scratch.output_conv = sml.output_head(non_negative=True, features=self.config.features)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """B x 3 x H x W ImageNet-normalised RGB -> B x H x W relative inverse depth."""
        sml.check_input_size(x, 3, "MiDaS small input")
        return self.scratch.output_conv(sml.decode(self.pretrained, self.scratch, x)).squeeze(1)


def midas_small_network(config: MidasNetConfig | None = None) -> MidasSmall:
    return MidasSmall(config)


def _multiple_of_32(x: float, max_val: int) -> int:
    # MiDaS Resize.constrain_to_multiple_of with an upper bound: round, and floor when rounding overshoots.
    y = int(np.round(x / 32) * 32)
    if y > max_val:
        y = int(np.floor(x / 32) * 32)
    return max(y, 32)


def midas_small_input_size(height: int, width: int, bound: int = MIDAS_SMALL_SIZE) -> tuple[int, int]:
    """(height, width) MiDaS small runs at: aspect kept, both sides <= bound, multiples of 32."""
    scale = min(bound / height, bound / width)
    return _multiple_of_32(scale * height, bound), _multiple_of_32(scale * width, bound)


def network_input(rgb: np.ndarray) -> torch.Tensor:
    """H x W x 3 RGB, uint8 or float in [0, 1] -> 3 x H x W float32, ImageNet-normalised: MiDaS's input, for
    inference and for train-mono's crops alike."""
    rgb = np.asarray(rgb)
    image = rgb.astype(np.float32) / np.float32(255.0) if rgb.dtype == np.uint8 else rgb.astype(np.float32)
    image = (image - np.float32(IMAGENET_MEAN)) / np.float32(IMAGENET_STD)
    return torch.from_numpy(np.ascontiguousarray(image.transpose(2, 0, 1), dtype=np.float32))


def predict_inverse_depth(network: nn.Module, rgb: np.ndarray, bound: int, device: str = "cpu") -> np.ndarray:
    """MiDaS's inference transform: resize to <= bound keeping aspect (multiples of 32, bicubic), ImageNet
    normalisation, the network, and its output resized back to the image (bicubic)."""
    rgb = check_rgb(rgb)
    height, width = rgb.shape[:2]
    net_h, net_w = midas_small_input_size(height, width, bound)
    image = cv2.resize(rgb.astype(np.float32) / 255.0, (net_w, net_h), interpolation=cv2.INTER_CUBIC)
    x = network_input(image)[None].to(device)
    with torch.inference_mode():
        out = network(x)[:, None]
        out = F.interpolate(out, size=(height, width), mode="bicubic", align_corners=False)
    return out[0, 0].float().cpu().numpy()

"""The ScaleMapLearner (SML) of VI-Depth (Wofk et al., ICRA 2023), built as MiDaS-small (docs/design.md §5).

Layout, with the state-dict key prefixes of the official checkpoints:

    first                    3x3 conv + BN + ReLU: C input channels -> 3
    pretrained.layer1..4     timm tf_efficientnet_lite3: (conv_stem, bn1, act1, blocks[0:2]),
                             blocks[2:3], blocks[3:5], blocks[5:7]; 32/48/136/384 channels at strides 4/8/16/32
    scratch.layerN_rn        3x3 "reassemble" convs to 64/128/256/512 channels
    scratch.refinenetN       FeatureFusion blocks (ResidualConvUnits, x2 bilinear align_corners=True, 1x1 out-conv)
    scratch.output_conv      OutputConv head; its Sequential is `output_conv.output_conv`
    scratch.output_conv_shift  (visynth only, optional) a second, identical head regressing a dense shift

Output: scales = ReLU(1 + r) * base; inverse depth = scales * GA inverse depth (+ shift), clamped to the depth
range. ``scale_base`` names the base: ``ga`` (1, VI-Depth's own head and its checkpoints) or ``scaffolding`` (the
scaffolding itself, the head's last convolution starting at zero): the network regresses a correction of the
paper's "initial guess at the dense scale map" instead of learning to reproduce it (docs/training.md).

This module also owns the MiDaS-small building blocks (`training.mono` builds the monocular MiDaS-small network
from them) and the official checkpoint layout (PyTorch Lightning files with `model.`-prefixed keys).
"""

from __future__ import annotations

import argparse
import copy
import importlib.metadata
import pickle
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import cv2
import numpy as np
import torch
from safetensors.torch import load_file
from torch import nn
from torch.nn import functional as F
from torch.nn.utils.fusion import fuse_conv_bn_eval

from visynth.base.checks import positive_int, positive_number
from visynth.base.errors import InputError
from visynth.base.io import atomic_path

ENCODER_NAME = "tf_efficientnet_lite3"
ENCODER_CHANNELS = (32, 48, 136, 384)  # layer1..4 outputs, strides 4 / 8 / 16 / 32
ENCODER_STRIDES = (4, 8, 16, 32)
FEATURES = 64  # MiDaS-small decoder width; reassembled to 64 / 128 / 256 / 512 ("expand")
STRIDE = 32  # input height and width must be multiples of the encoder's total stride
SCALE_BASES = ("ga", "scaffolding")  # what ReLU(1 + r) multiplies (module doc)
VOID_DEPTH_RANGE = (0.1, 8.0)  # metres; the prediction clamp of VOID / KBNet and the paper
CHECKPOINT_PREFIX = "model."  # the LightningModule attribute holding the network in official checkpoints
# Classifier parts of a timm ImageNet state dict that the MiDaS encoder does not use.
_ENCODER_HEAD_PREFIXES = ("conv_head.", "bn2.", "classifier.")


# --------------------------------------------------------------------------------------------------------
# Input channels (the paper's ablations, Table "Experiments with input and regressed modalities")

CHANNEL_WIDTHS = {
    "ga_depth": 1,  # globally aligned inverse depth
    "scaffolding": 1,  # scale map scaffolding (1.0 outside the convex hull)
    "confidence": 1,  # sparse locations dilated by a 7x7 disc, blurred 5x5 Gaussian
    "gradients": 1,  # Scharr gradient magnitude of the grayscale image, scaled to [0, 1]
    "grayscale": 1,  # grayscale image in [0, 1]
    "rgb": 3,  # RGB image in [0, 1]
    # the previous evaluated frame's SML scale map warped into this frame, fed as scale - 1 (so 0 where nothing
    # warps in: the identity scale 1); along a sequence only (training.previous_scale)
    "previous_scale": 1,
}
PREVIOUS_SCALE = "previous_scale"


@dataclass(frozen=True)
class InputSpec:
    """Which named channels the SML eats, in the order they are stacked."""

    channels: tuple[str, ...] = ("ga_depth", "scaffolding")

    def __post_init__(self) -> None:
        channels = tuple(self.channels)
        object.__setattr__(self, "channels", channels)
        if not channels:
            raise InputError("SML inputs: at least one channel is needed, e.g. ga_depth,scaffolding")
        unknown = [c for c in channels if c not in CHANNEL_WIDTHS]
        if unknown:
            raise InputError(f"SML inputs: unknown channel(s) {unknown}; choose from {sorted(CHANNEL_WIDTHS)}")
        if len(set(channels)) != len(channels):
            raise InputError(f"SML inputs: a channel is listed twice in {list(channels)}")

    @classmethod
    def parse(cls, text: str) -> "InputSpec":
        """'ga_depth,scaffolding,confidence' -> InputSpec."""
        return cls(tuple(part.strip() for part in text.split(",") if part.strip()))

    @property
    def count(self) -> int:
        return sum(CHANNEL_WIDTHS[c] for c in self.channels)

    @property
    def previous_scale(self) -> bool:
        """Whether the SML also eats the previous frame's warped scale map (runs along sequences only)."""
        return PREVIOUS_SCALE in self.channels

    def offset(self, name: str) -> int:
        """The index of channel ``name``'s first plane in the stacked input."""
        if name not in self.channels:
            raise InputError(f"SML inputs: no channel {name!r} in {list(self.channels)}")
        return sum(CHANNEL_WIDTHS[c] for c in self.channels[: self.channels.index(name)])


def confidence_map(valid: np.ndarray) -> np.ndarray:
    """Binary sparse locations -> dilated with a 7x7 disc, blurred with a 5x5 Gaussian (the paper's recipe)."""
    mask = np.asarray(valid).astype(np.float32)
    disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (7, 7))
    return cv2.GaussianBlur(cv2.dilate(mask, disc), (5, 5), 0).astype(np.float32)


def _grayscale(rgb: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2GRAY).astype(np.float32) / 255.0


def gradient_map(rgb: np.ndarray) -> np.ndarray:
    """Scharr gradient magnitude of the grayscale image, divided by its maximum (0 for a flat image)."""
    gray = _grayscale(rgb)
    magnitude = np.hypot(cv2.Scharr(gray, cv2.CV_32F, 1, 0), cv2.Scharr(gray, cv2.CV_32F, 0, 1))
    peak = float(magnitude.max())
    return (magnitude / peak if peak > 0 else magnitude).astype(np.float32)


def stack_inputs(
    spec: InputSpec,
    ga_inv: np.ndarray,
    scaffolding: np.ndarray,
    *,
    rgb: np.ndarray | None = None,
    sparse_valid: np.ndarray | None = None,
    previous_scale: np.ndarray | None = None,
) -> np.ndarray:
    """The named channels of `spec` for one frame as a C x H x W float32 array (before any normalisation).
    ``previous_scale``: the previous frame's warped scale map (None: the identity, a sequence's first frame)."""
    shape = np.shape(ga_inv)
    if np.shape(scaffolding) != shape:
        raise InputError(f"SML inputs: scaffolding is {np.shape(scaffolding)}, GA depth is {shape}")
    needs_rgb = {"gradients", "grayscale", "rgb"} & set(spec.channels)
    if needs_rgb and (rgb is None or np.shape(rgb) != (*shape, 3) or np.asarray(rgb).dtype != np.uint8):
        raise InputError(f"SML inputs {sorted(needs_rgb)} need an H x W x 3 uint8 RGB image of size {shape}")
    if "confidence" in spec.channels and (sparse_valid is None or np.shape(sparse_valid) != shape):
        raise InputError(f"SML input 'confidence' needs the sparse validity mask of size {shape}")
    if previous_scale is not None and np.shape(previous_scale) != shape:
        raise InputError(f"SML input 'previous_scale' is {np.shape(previous_scale)}, GA depth is {shape}")
    makers = {
        "ga_depth": lambda: np.asarray(ga_inv, np.float32)[None],
        "scaffolding": lambda: np.asarray(scaffolding, np.float32)[None],
        "confidence": lambda: confidence_map(sparse_valid)[None],
        "gradients": lambda: gradient_map(rgb)[None],
        "grayscale": lambda: _grayscale(rgb)[None],
        "rgb": lambda: (np.asarray(rgb, np.float32) / 255.0).transpose(2, 0, 1),
        "previous_scale": lambda: (
            np.zeros((1, *shape), np.float32) if previous_scale is None else (previous_scale - 1.0)[None]
        ),
    }
    return np.concatenate([makers[name]() for name in spec.channels], axis=0).astype(np.float32)


# --------------------------------------------------------------------------------------------------------
# MiDaS-small building blocks


def _why(error: Exception) -> str:
    """A load failure in a few words: torch's unpickler explains itself at paragraph length."""
    if isinstance(error, pickle.UnpicklingError):
        return "corrupt or another format"
    text = " ".join(str(error).split())
    return f"{type(error).__name__}: {text[:160]}{'...' if len(text) > 160 else ''}"


def read_weights_file(path: Path, what: str) -> dict:
    path = Path(path)
    if path.is_dir():
        raise InputError(f"{path}: is a folder; expected a file ({what})")
    if not path.is_file():
        raise InputError(f"{path}: file not found (expected {what})")
    try:
        if path.suffix == ".safetensors":
            weights = load_file(str(path))
        else:
            weights = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as error:  # torch.load on arbitrary bytes fails in many ways (KeyError, IndexError, ...)
        raise InputError(f"{path}: not a checkpoint that visynth can read (expected {what}; {_why(error)})") from None
    if not isinstance(weights, dict):
        raise InputError(
            f"{path}: not a checkpoint that visynth can read (expected {what}, got a {type(weights).__name__})"
        )
    return weights


def _describe_keys(keys: Sequence[str], limit: int = 5) -> str:
    keys = sorted(keys)
    shown = ", ".join(keys[:limit])
    return f"{shown} (+{len(keys) - limit} more)" if len(keys) > limit else shown


def _check_keys(path: Path, got: set[str], expected: set[str], what: str, prefix: str = "") -> None:
    foreign, missing = got - expected, expected - got
    if foreign or missing:
        parts = []
        if foreign:
            parts.append(f"{len(foreign)} foreign key(s): {_describe_keys([prefix + k for k in foreign])}")
        if missing:
            parts.append(f"{len(missing)} missing key(s): {_describe_keys([prefix + k for k in missing])}")
        raise InputError(f"{path}: does not match the {what} layout; " + "; ".join(parts))


def load_state_strict(module: nn.Module, state: dict, path: Path, what: str) -> None:
    """load_state_dict(strict=True), with key and shape mismatches reported as InputError."""
    _check_keys(path, set(state), set(module.state_dict()), what)
    try:
        module.load_state_dict(state, strict=True)
    except RuntimeError as error:  # same keys, different shapes
        raise InputError(f"{path}: tensor shapes do not match the {what}: {error}") from None


class EfficientNetLite3Encoder(nn.Module):
    """timm tf_efficientnet_lite3 regrouped as MiDaS's `_make_efficientnet_backbone`: layer1..4 -> 4 feature maps."""

    def __init__(self, effnet: nn.Module) -> None:
        super().__init__()
        # timm folds act1 into bn1 (BatchNormAct2d); an Identity keeps the official index of every later layer.
        self.layer1 = nn.Sequential(effnet.conv_stem, effnet.bn1, nn.Identity(), *effnet.blocks[0:2])
        self.layer2 = nn.Sequential(*effnet.blocks[2:3])
        self.layer3 = nn.Sequential(*effnet.blocks[3:5])
        self.layer4 = nn.Sequential(*effnet.blocks[5:7])

    def forward(self, x: torch.Tensor) -> list[torch.Tensor]:
        layer1 = self.layer1(x)
        layer2 = self.layer2(layer1)
        layer3 = self.layer3(layer2)
        return [layer1, layer2, layer3, self.layer4(layer3)]


def build_encoder(weights: str | Path | None = None) -> EfficientNetLite3Encoder:
    """The MiDaS-small encoder `pretrained.layer1..4` from timm's tf_efficientnet_lite3.

    `weights`: an optional local ImageNet state dict of timm's tf_efficientnet_lite3 (.pth / .bin / .safetensors);
    nothing is ever downloaded.
    """
    import timm  # here, not at the top: its model registry costs ~3 s of imports that reading a checkpoint never needs

    effnet = timm.create_model(ENCODER_NAME, pretrained=False)
    if weights is not None:
        state = read_weights_file(Path(weights), f"a timm {ENCODER_NAME} state dict")
        state = {k: v for k, v in state.items() if not k.startswith(_ENCODER_HEAD_PREFIXES)}
        used = {k: v for k, v in effnet.state_dict().items() if not k.startswith(_ENCODER_HEAD_PREFIXES)}
        _check_keys(Path(weights), set(state), set(used), f"timm {ENCODER_NAME}")
        try:
            effnet.load_state_dict(state, strict=False)
        except RuntimeError as error:
            raise InputError(f"{weights}: tensor shapes do not match timm {ENCODER_NAME}: {error}") from None
    return EfficientNetLite3Encoder(effnet)


class ResidualConvUnit(nn.Module):
    """ReLU, conv3x3, ReLU, conv3x3, plus the input (MiDaS ResidualConvUnit_custom without BN)."""

    def __init__(self, features: int) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(features, features, kernel_size=3, padding=1, bias=True)
        self.conv2 = nn.Conv2d(features, features, kernel_size=3, padding=1, bias=True)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out = self.conv2(F.relu(self.conv1(F.relu(x))))
        return out + x


class FeatureFusionBlock(nn.Module):
    """Adds the skip input through one RCU, refines with another, upsamples x2, and projects with a 1x1 conv."""

    def __init__(self, features: int, out_features: int) -> None:
        super().__init__()
        self.out_conv = nn.Conv2d(features, out_features, kernel_size=1, bias=True)
        self.resConfUnit1 = ResidualConvUnit(features)  # the official key names, typo included
        self.resConfUnit2 = ResidualConvUnit(features)

    def forward(self, x: torch.Tensor, skip: torch.Tensor | None = None) -> torch.Tensor:
        if skip is not None:
            x = x + self.resConfUnit1(skip)
        x = self.resConfUnit2(x)
        x = F.interpolate(x, scale_factor=2, mode="bilinear", align_corners=True)
        return self.out_conv(x)


class Upsample2x(nn.Module):
    """x2 bilinear upsampling (MiDaS `Interpolate` with its default align_corners=False)."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.interpolate(x, scale_factor=2, mode="bilinear", align_corners=False)


def output_head(non_negative: bool, features: int = FEATURES) -> nn.Sequential:
    """conv3x3 64->32, x2 bilinear, conv3x3 32->32, ReLU, conv1x1 32->1 (+ ReLU for MiDaS), Identity.

    Module indices (0, 2, 4 hold weights) follow the official MiDaS / VI-Depth `output_conv` Sequential.
    """
    return nn.Sequential(
        nn.Conv2d(features, features // 2, kernel_size=3, padding=1),
        Upsample2x(),
        nn.Conv2d(features // 2, 32, kernel_size=3, padding=1),
        nn.ReLU(),
        nn.Conv2d(32, 1, kernel_size=1),
        nn.ReLU() if non_negative else nn.Identity(),
        nn.Identity(),
    )


def build_scratch(encoder_channels: Sequence[int] = ENCODER_CHANNELS, features: int = FEATURES) -> nn.Module:
    """Reassemble convs `layerN_rn` and fusion blocks `refinenetN` (heads are attached by the caller).

    MiDaS's `_make_scratch` with expand=True: the encoder's four widths go to features x 1 / 2 / 4 / 8."""
    widths = (features, features * 2, features * 4, features * 8)  # 64 / 128 / 256 / 512
    scratch = nn.Module()
    for n, (cin, cout) in enumerate(zip(encoder_channels, widths), start=1):
        setattr(scratch, f"layer{n}_rn", nn.Conv2d(cin, cout, kernel_size=3, padding=1, bias=False))
    scratch.refinenet4 = FeatureFusionBlock(widths[3], widths[2])
    scratch.refinenet3 = FeatureFusionBlock(widths[2], widths[1])
    scratch.refinenet2 = FeatureFusionBlock(widths[1], widths[0])
    scratch.refinenet1 = FeatureFusionBlock(widths[0], widths[0])
    return scratch


def check_input_size(x: torch.Tensor, channels: int, what: str) -> None:
    if x.ndim != 4 or x.shape[1] != channels:
        raise InputError(f"{what}: expected a B x {channels} x H x W tensor, got shape {tuple(x.shape)}")
    height, width = x.shape[-2:]
    if height % STRIDE or width % STRIDE or height == 0 or width == 0:
        raise InputError(f"{what}: height and width must be positive multiples of {STRIDE}, got {height}x{width}")


def decode(pretrained: nn.Module, scratch: nn.Module, x: torch.Tensor) -> torch.Tensor:
    """Encoder + fusion decoder: B x 3 x H x W -> B x 64 x H/2 x W/2 features (`path_1` of MiDaS).

    `pretrained(x)` gives the four feature maps at strides 4 / 8 / 16 / 32."""
    layer1, layer2, layer3, layer4 = pretrained(x)
    path = scratch.refinenet4(scratch.layer4_rn(layer4))
    path = scratch.refinenet3(path, scratch.layer3_rn(layer3))
    path = scratch.refinenet2(path, scratch.layer2_rn(layer2))
    return scratch.refinenet1(path, scratch.layer1_rn(layer1))


# --------------------------------------------------------------------------------------------------------
# The SML network


class OutputConv(nn.Module):
    """The VI-Depth head module: its Sequential lives at `output_conv` (hence `output_conv.output_conv.*`)."""

    def __init__(self) -> None:
        super().__init__()
        self.output_conv = output_head(non_negative=False)  # residuals may be negative

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.output_conv(x)


def _first_block(in_channels: int) -> nn.Sequential:
    block = nn.Sequential(nn.Conv2d(in_channels, 3, kernel_size=3, padding=1), nn.BatchNorm2d(3), nn.ReLU())
    # He-normal over fan-out, zero bias, unit BN: the reference's initialisation of this block.
    nn.init.kaiming_normal_(block[0].weight, mode="fan_out", nonlinearity="relu")
    nn.init.zeros_(block[0].bias)
    return block


class ScaleMapLearner(nn.Module):
    """SML: (inputs, GA inverse depth) -> (metric inverse depth, dense scale map), both B x 1 x H x W.

    in_channels: number of stacked input channels (2 = GA depth + scaffolding, the paper's choice).
    inputs: optional names of those channels (InputSpec); defaults to ga_depth,scaffolding for 2 channels.
    shift_head: add a second OutputConv regressing a dense shift t: z = ReLU(1 + r) * z_ga + t (paper ablation).
    depth_range: (min, max) metres; the output inverse depth is clamped to [1/max, 1/min]. None: no clamp.
    encoder_weights: optional local timm tf_efficientnet_lite3 ImageNet state dict.
    scale_base: "ga" (VI-Depth: scales = ReLU(1 + r)) or "scaffolding" (scales = ReLU(1 + r) * scaffolding, the
    head's last convolution zeroed so that an untrained network returns GA x scaffolding); module doc.
    scaffold_reach: how far (image widths) an anchor's scale reaches beyond the scaffolding's hull in this
    network's input (training.scaffold.reach_beyond_hull; 0, the paper's: 1 outside the hull). The network does
    not use it; the code that builds its inputs does (training.inputs.sml_scaffold), from this record.
    scaffold_neighbours: each anchor's scale is the median over its N nearest anchors in this network's input
    (training.scaffold.robust_knots; 1, the paper's: its own). Recorded like scaffold_reach.
    """

    def __init__(
        self,
        in_channels: int = 2,
        *,
        inputs: InputSpec | Sequence[str] | None = None,
        shift_head: bool = False,
        depth_range: tuple[float, float] | None = VOID_DEPTH_RANGE,
        encoder_weights: str | Path | None = None,
        scale_base: str = "ga",
        scaffold_reach: float = 0.0,
        scaffold_neighbours: int = 1,
    ) -> None:
        super().__init__()
        if scale_base not in SCALE_BASES:
            raise InputError(f"SML scale_base: unknown {scale_base!r}; expected one of {', '.join(SCALE_BASES)}")
        self.scale_base = scale_base
        self.scaffold_reach = positive_number(scaffold_reach, "SML scaffold_reach", allow_zero=True)
        self.scaffold_neighbours = positive_int(scaffold_neighbours, "SML scaffold_neighbours")
        if not isinstance(in_channels, int) or in_channels < 1:
            raise InputError(f"SML in_channels must be a positive integer, got {in_channels!r}")
        if inputs is not None and not isinstance(inputs, InputSpec):
            inputs = InputSpec(tuple(inputs))
        if inputs is None and in_channels == 2:
            inputs = InputSpec()
        if inputs is not None and inputs.count != in_channels:
            raise InputError(f"SML inputs {list(inputs.channels)} make {inputs.count} channels, not {in_channels}")
        self.inputs = inputs
        self.in_channels = in_channels
        self.depth_range = _check_depth_range(depth_range)

        self.first = _first_block(in_channels)
        self.pretrained = build_encoder(encoder_weights)
        self.scratch = build_scratch()
        self.scratch.output_conv = OutputConv()
        if shift_head:
            self.scratch.output_conv_shift = OutputConv()
        if scale_base == "scaffolding":
            last = self.scratch.output_conv.output_conv[4]  # the 1x1 conv to one channel (output_head)
            nn.init.zeros_(last.weight)
            nn.init.zeros_(last.bias)

    @classmethod
    def for_inputs(cls, inputs: InputSpec | Sequence[str], **options) -> "ScaleMapLearner":
        spec = inputs if isinstance(inputs, InputSpec) else InputSpec(tuple(inputs))
        return cls(spec.count, inputs=spec, **options)

    @property
    def has_shift_head(self) -> bool:
        return hasattr(self.scratch, "output_conv_shift")

    def config(self) -> dict:
        """Plain-typed settings that rebuild this network (stored as a checkpoint's hyper_parameters)."""
        return {
            "in_channels": self.in_channels,
            "inputs": list(self.inputs.channels) if self.inputs else None,
            "shift_head": self.has_shift_head,
            "depth_range": list(self.depth_range) if self.depth_range else None,
            "scale_base": self.scale_base,
            "scaffold_reach": self.scaffold_reach,
            "scaffold_neighbours": self.scaffold_neighbours,
        }

    def heads(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None]:
        """Scale map ReLU(1 + r) and, with a shift head, the dense shift t (else None)."""
        check_input_size(x, self.in_channels, "SML input")
        features = decode(self.pretrained, self.scratch, self.first(x))
        scales = F.relu(1.0 + self.scratch.output_conv(features))
        shift = self.scratch.output_conv_shift(features) if self.has_shift_head else None
        return scales, shift

    def forward(
        self, x: torch.Tensor, ga_inv: torch.Tensor, scaffold: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """``scaffold``: the raw scale-map scaffolding (1 outside the hull), B x 1 x H x W; needed (and used) only
        with scale_base "scaffolding"."""
        maps = {"GA inverse depth": ga_inv} | ({"scaffolding": scaffold} if self.scale_base == "scaffolding" else {})
        for what, value in maps.items():
            if (
                value is None
                or value.ndim != 4
                or value.shape[1] != 1
                or value.shape[0] != x.shape[0]
                or (value.shape[-2:] != x.shape[-2:])
            ):
                got = None if value is None else tuple(value.shape)
                raise InputError(f"SML: {what} must be B x 1 x H x W matching the input {tuple(x.shape)}, got {got}")
        scales, shift = self.heads(x)
        if self.scale_base == "scaffolding":
            scales = scales * scaffold
        inverse_depth = scales * ga_inv
        if shift is not None:
            inverse_depth = inverse_depth + shift
        if self.depth_range is not None:
            near, far = self.depth_range
            inverse_depth = inverse_depth.clamp(1.0 / far, 1.0 / near)
        return inverse_depth, scales


def fold_batch_norm(model: nn.Module) -> nn.Module:
    """An inference copy of ``model`` with every BatchNorm folded into the convolution before it (eval-mode
    statistics; torch.nn.utils.fusion.fuse_conv_bn_eval), so a forward skips one pass over each feature map.
    timm's BatchNormAct2d keeps its activation. Outputs equal the original's up to float rounding."""
    from timm.layers import BatchNormAct2d  # as build_encoder: timm only where a network is built or changed

    folded = copy.deepcopy(model).eval()
    for module in folded.modules():
        # In the encoder's blocks, the Sequentials and `first`, a BatchNorm follows its convolution in registration
        # order (the test checks the folded network against the original).
        names = list(module._modules)
        for conv_name, bn_name in zip(names, names[1:]):
            conv, bn = module._modules[conv_name], module._modules[bn_name]
            if isinstance(conv, nn.Conv2d) and type(bn) in (nn.BatchNorm2d, BatchNormAct2d):
                module._modules[conv_name] = fuse_conv_bn_eval(conv, bn)
                keep = nn.Sequential(bn.drop, bn.act) if isinstance(bn, BatchNormAct2d) else nn.Identity()
                module._modules[bn_name] = keep
    return folded


def _check_depth_range(depth_range) -> tuple[float, float] | None:
    if depth_range is None:
        return None
    try:
        near, far = (float(v) for v in depth_range)
    except (TypeError, ValueError):
        raise InputError(f"SML depth_range must be (min, max) metres, got {depth_range!r}") from None
    if not (0 < near < far < np.inf):
        raise InputError(f"SML depth_range must satisfy 0 < min < max < inf, got {depth_range!r}")
    return near, far


def parameter_count(module: nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())


# --------------------------------------------------------------------------------------------------------
# Checkpoints (the official VI-Depth layout: a Lightning checkpoint whose state_dict keys start with `model.`)


def _lightning_allowlist() -> list:
    """Harmless classes found in Lightning checkpoints' hyper_parameters (argparse arguments), for weights-only
    loading. (Lightning stores hyper_parameters as a plain dict; its AttributeDict cannot be weights-only loaded.)"""
    return [argparse.Namespace]


def read_checkpoint(path: str | Path, *, trusted: bool = False) -> dict:
    """The raw checkpoint dict. Weights-only unpickling unless `trusted` (only for files you trust)."""
    path = Path(path)
    if path.is_dir():
        raise InputError(f"{path}: is a folder; expected a checkpoint file")
    if not path.is_file():
        raise InputError(f"{path}: checkpoint not found")
    if path.suffix == ".onnx":  # `visynth export-model`'s output, or another ONNX file: torch.load reads neither
        raise InputError(
            f"{path}: an ONNX model, not a checkpoint; give the .ckpt (--runtime onnx runs it on ONNX Runtime; "
            "an exported mono network is --mono visynth:FILE.onnx)"
        )
    try:
        if trusted:
            checkpoint = torch.load(path, map_location="cpu", weights_only=False)
        else:
            with torch.serialization.safe_globals(_lightning_allowlist()):
                checkpoint = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as error:
        found = re.search(r"Unsupported global: GLOBAL (\S+)", str(error))
        if found is None:
            raise InputError(f"{path}: not a checkpoint that visynth can read (corrupt or another format)") from None
        raise InputError(
            f"{path}: the checkpoint holds a Python object of type {found.group(1)} besides tensors, which "
            "weights-only loading refuses; if you trust the file, load it with trusted=True"
        ) from None
    except Exception as error:  # torch.load on arbitrary bytes fails in many ways (KeyError, IndexError, ...)
        raise InputError(f"{path}: not a checkpoint that visynth can read ({_why(error)})") from None
    if not isinstance(checkpoint, dict):
        raise InputError(f"{path}: not a checkpoint that visynth can read (a {type(checkpoint).__name__}, not a dict)")
    return checkpoint


def _network_state(checkpoint: dict, path: Path) -> dict:
    state = checkpoint.get("state_dict", checkpoint)
    if not isinstance(state, dict) or not all(torch.is_tensor(v) for v in state.values()):
        raise InputError(f"{path}: expected a Lightning checkpoint with a 'state_dict' of tensors")
    foreign = [k for k in state if not k.startswith(CHECKPOINT_PREFIX)]
    if foreign:
        raise InputError(
            f"{path}: {len(foreign)} key(s) outside '{CHECKPOINT_PREFIX}*', e.g. {_describe_keys(foreign)}; "
            "an SML checkpoint holds only the network under 'model.'"
        )
    return {k[len(CHECKPOINT_PREFIX) :]: v for k, v in state.items()}


def load_checkpoint(
    path: str | Path,
    *,
    depth_range: tuple[float, float] | None = None,
    trusted: bool = False,
) -> ScaleMapLearner:
    """An official VI-Depth SML checkpoint (or one this module saved) -> ScaleMapLearner in eval mode.

    Keys must match exactly (strict): any foreign or missing key is an InputError naming a few of them.
    The input channel count comes from `first.0.weight`; a shift head from `scratch.output_conv_shift.*`.
    depth_range: the clamp in metres; default: the file's own setting, else VOID's (0.1, 8.0).
    """
    path = Path(path)
    return model_from_checkpoint(read_checkpoint(path, trusted=trusted), path, depth_range=depth_range)


def model_from_checkpoint(
    checkpoint: dict, path: str | Path, *, depth_range: tuple[float, float] | None = None
) -> ScaleMapLearner:
    """``load_checkpoint`` on a checkpoint dict already read (``read_checkpoint``), so a caller that also wants
    its hyper-parameters reads a large Lightning file once; ``path`` names it in messages."""
    path = Path(path)
    state = _network_state(checkpoint, path)
    first = state.get("first.0.weight")
    if first is None or first.ndim != 4 or first.shape[0] != 3:
        raise InputError(f"{path}: no 'model.first.0.weight' of shape 3 x C x 3 x 3; not an SML checkpoint")
    saved = checkpoint.get("hyper_parameters") or {}
    saved = saved.get("sml", {}) if isinstance(saved, dict) else {}
    inputs = saved.get("inputs") if isinstance(saved.get("inputs"), (list, tuple)) else None
    if inputs is not None and InputSpec(tuple(inputs)).count != first.shape[1]:
        inputs = None  # a stale description; the weights decide
    if depth_range is None:
        depth_range = tuple(saved["depth_range"]) if saved.get("depth_range") else VOID_DEPTH_RANGE
    model = ScaleMapLearner(
        int(first.shape[1]),
        inputs=inputs,
        shift_head=any(k.startswith("scratch.output_conv_shift.") for k in state),
        depth_range=depth_range,
        scale_base=saved.get("scale_base", "ga"),  # official checkpoints record none: VI-Depth's head
        scaffold_reach=saved.get("scaffold_reach", 0.0),  # and the paper's scaffolding
        scaffold_neighbours=saved.get("scaffold_neighbours", 1),
    )
    _check_keys(path, set(state), set(model.state_dict()), "VI-Depth SML checkpoint", CHECKPOINT_PREFIX)
    load_state_strict(model, state, path, "VI-Depth SML network")
    return model.eval()


def save_checkpoint(model: ScaleMapLearner, path: str | Path, *, epoch: int = 0, global_step: int = 0) -> Path:
    """Write `model` as a Lightning-style checkpoint in the official layout (`model.`-prefixed state_dict)."""
    path = Path(path)
    checkpoint = {
        "epoch": int(epoch),
        "global_step": int(global_step),
        # From the installed distribution's metadata: importing Lightning (about 3 s: torchmetrics, torchvision)
        # only to name its version would make every reader of checkpoints (eval, infer) pay for it.
        "pytorch-lightning_version": importlib.metadata.version("lightning"),
        "state_dict": {CHECKPOINT_PREFIX + k: v.detach().cpu() for k, v in model.state_dict().items()},
        "hyper_parameters": {"sml": model.config()},
    }
    with atomic_path(path) as tmp:
        torch.save(checkpoint, tmp)
    return path

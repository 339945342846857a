"""Monocular depth estimators behind one interface: RGB (H x W x 3 uint8) -> relative inverse depth (H x W float32).

    midas_small   MiDaS v2.1 small (timm tf_efficientnet_lite3) from a local `midas_v21_small_256.pt`, or a
                  `visynth train-mono` checkpoint of that architecture
    visynth       a `visynth train-mono` checkpoint of any encoder (MidasNet_small's decoder on a timm model)
    hf            a local Hugging Face transformers depth model folder (DPT, Depth Anything); optional extra
    precomputed   a folder of depth maps from any external model (.npy / .pfm / .png), matched by frame name
    simulated     an offline stand-in made from ground truth depth + instance ids (labelled as a stand-in)

Every estimator has `label` (what made the depth, for every output that carries it) and `is_stand_in`
(True only for `simulated`). `make_estimator(name, **options)` builds one by name.

The `--mono` grammar NAME[:VALUE] (`visynth eval`, `visynth infer`, the studies) and a config's
`mono: {name, options}` both become a ``MonoChoice``; ``MONO_KINDS`` says, per name, which option the value fills.
Adding a kind is one entry there and one in ``ESTIMATORS``.
"""

from __future__ import annotations

import os
import re
from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import timm
import torch
from torch import nn
from torch.nn import functional as F

from visynth.base.errors import InputError
from visynth.base.io import atomic_path
from visynth.base.seeding import stream
from visynth.training import sml

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
MIDAS_SMALL_SIZE = 256  # MiDaS small's network input bound (resize "upper_bound", multiple of 32)
MIDAS_SMALL_FILE = "midas_v21_small_256.pt"


def check_rgb(rgb: np.ndarray) -> np.ndarray:
    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8 or 0 in rgb.shape:
        raise InputError(f"a monocular depth estimator takes an H x W x 3 uint8 RGB image, got {rgb.dtype} {rgb.shape}")
    return rgb


class MonoEstimator(ABC):
    """RGB -> relative (affine-invariant) inverse depth, H x W float32 at the image's own size."""

    label: str = ""
    is_stand_in: bool = False
    paper_model: str | None = None  # the paper's name of this model (its rows are this model's baseline), if any

    @abstractmethod
    def predict(
        self,
        rgb: np.ndarray,
        *,
        name: str | None = None,
        depth: np.ndarray | None = None,
        instances: np.ndarray | None = None,
    ) -> np.ndarray:
        """`name` is the frame name (precomputed matches files by it; simulated seeds by it); `depth` (metres,
        0 = none) and `instances` are ground truth, used only by the simulated stand-in."""


# --------------------------------------------------------------------------------------------------------
# MiDaS v2.1 small


class TimmFeatureEncoder(nn.Module):
    """Any timm model as a MiDaS encoder: its feature maps at strides 4 / 8 / 16 / 32 (timm features_only)."""

    def __init__(self, name: str, weights: str | Path | None = None) -> None:
        super().__init__()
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


TRAINED_HERE_KEY = "visynth"  # in a weights file: where the network was trained (not the released weights)


def save_midas_small(network, path: str | Path, trained_by: dict | None = None) -> Path:
    """Write a MiDaS small network as the official .pt file's plain state dict; or, for a network trained here
    (``trained_by``: its provenance), in MiDaS's own training-checkpoint layout ``{"model", "optimizer"}``
    plus ``"visynth": trained_by``, which MiDaS's loader reads the same way and which tells these weights
    apart from the released ones."""
    path = Path(path)
    state = network.state_dict()
    with atomic_path(path) as tmp:
        torch.save(
            state if trained_by is None else {"model": state, "optimizer": {}, TRAINED_HERE_KEY: trained_by}, tmp
        )
    return path


def _train_mono_checkpoint(state: dict) -> dict | None:
    """The network state of a `visynth train-mono` checkpoint (Lightning, `model.`-prefixed), else None."""
    inner = state.get("state_dict") if isinstance(state, dict) else None
    if isinstance(inner, dict) and inner and all(k.startswith(sml.CHECKPOINT_PREFIX) for k in inner):
        return {k[len(sml.CHECKPOINT_PREFIX) :]: v for k, v in inner.items()}
    return None


def load_midas_small(path: str | Path):
    """The official `midas_v21_small_256.pt` (or a file save_midas_small or `visynth train-mono` wrote with the
    official architecture), strictly, in eval mode."""
    return _load_midas_small(path)[0]


def _load_midas_small(path: str | Path):
    """(network in eval mode, trained here): the second is True for a `visynth train-mono` checkpoint or a
    file save_midas_small marked as trained here."""
    path = Path(path)
    if path.suffix == ".ckpt":
        checkpoint = sml.read_checkpoint(path)
    else:
        checkpoint = sml.read_weights_file(path, f"MiDaS v2.1 small weights ({MIDAS_SMALL_FILE})")
    state = _train_mono_checkpoint(checkpoint)
    trained_here = state is not None
    if state is None:
        state = checkpoint
        if isinstance(state, dict) and "optimizer" in state and "model" in state:  # MiDaS training checkpoints
            trained_here = TRAINED_HERE_KEY in state
            state = state["model"]
    network = midas_small_network()
    sml.load_state_strict(network, state, path, "MiDaS v2.1 small network")
    return network.eval(), trained_here


def load_visynth_mono(path: str | Path) -> tuple[MidasSmall, dict]:
    """A `visynth train-mono` checkpoint (any encoder) -> (network in eval mode, its hyper_parameters["mono"])."""
    path = Path(path)
    checkpoint = sml.read_checkpoint(path)
    state = _train_mono_checkpoint(checkpoint)
    saved = (checkpoint.get("hyper_parameters") or {}).get("mono") if isinstance(checkpoint, dict) else None
    if state is None or not isinstance(saved, dict) or not isinstance(saved.get("network"), dict):
        raise InputError(
            f"{path}: not a `visynth train-mono` checkpoint (no 'model.*' state_dict with "
            "hyper_parameters['mono']['network']); for MiDaS weights use midas_small:FILE"
        )
    try:
        config = MidasNetConfig(**saved["network"])
    except TypeError as error:
        raise InputError(f"{path}: bad network settings {saved['network']!r}: {error}") from None
    network = MidasSmall(config)
    sml.load_state_strict(network, state, path, f"MidasNet_small ({config.encoder}, {config.features} features)")
    return network.eval(), saved


def predict_inverse_depth(network: nn.Module, rgb: np.ndarray, bound: int, device: str = "cpu") -> np.ndarray:
    """MiDaS's inference transform: resize to <= bound keeping aspect (multiples of 32, bicubic), ImageNet
    normalisation, the network, and its output resized back to the image (bicubic)."""
    rgb = check_rgb(rgb)
    height, width = rgb.shape[:2]
    net_h, net_w = midas_small_input_size(height, width, bound)
    image = cv2.resize(rgb.astype(np.float32) / 255.0, (net_w, net_h), interpolation=cv2.INTER_CUBIC)
    image = (image - np.float32(IMAGENET_MEAN)) / np.float32(IMAGENET_STD)
    x = torch.from_numpy(np.ascontiguousarray(image.transpose(2, 0, 1), dtype=np.float32))[None].to(device)
    with torch.inference_mode():
        out = network(x)[:, None]
        out = F.interpolate(out, size=(height, width), mode="bicubic", align_corners=False)
    return out[0, 0].float().cpu().numpy()


class MidasSmallEstimator(MonoEstimator):
    """MiDaS v2.1 small (the official file, or a train-mono checkpoint of the official architecture)."""

    def __init__(self, weights: str | Path, device: str = "cpu") -> None:
        network, trained_here = _load_midas_small(weights)
        self.network = network.to(device)
        self.device = device
        self.label = f"midas_small ({Path(weights).name}" + (
            ", trained by visynth train-mono)" if trained_here else ")"
        )
        # The paper's MiDaS-small rows are the released weights' baseline, not that of a network trained here.
        self.paper_model = None if trained_here else "MiDaS-small"

    def predict(self, rgb, *, name=None, depth=None, instances=None) -> np.ndarray:
        return predict_inverse_depth(self.network, rgb, MIDAS_SMALL_SIZE, self.device)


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


# --------------------------------------------------------------------------------------------------------
# Hugging Face transformers (optional extra)

OUTPUT_KINDS = ("inverse_depth", "depth")


def _check_kind(kind: str, what: str) -> str:
    if kind not in OUTPUT_KINDS:
        raise InputError(f"{what}: kind must be one of {list(OUTPUT_KINDS)}, got {kind!r}")
    return kind


def _to_inverse(values: np.ndarray, kind: str) -> np.ndarray:
    if kind == "inverse_depth":
        return values.astype(np.float32)
    # Metric / relative depth -> inverse depth; no value (<= 0) becomes 0, the "infinitely far" of MiDaS.
    out = np.zeros(values.shape, np.float32)
    positive = values > 0
    out[positive] = 1.0 / values[positive]
    return out


class HFEstimator(MonoEstimator):
    """A local transformers depth model folder (AutoModelForDepthEstimation + AutoImageProcessor, offline).

    kind: what the model predicts: 'inverse_depth' (DPT / MiDaS / Depth Anything relative) or 'depth' (metric
    models such as ZoeDepth or Depth Anything metric; inverted here).
    """

    def __init__(self, folder: str | Path, device: str = "cpu", kind: str = "inverse_depth") -> None:
        folder = Path(folder)
        self.kind = _check_kind(kind, "hf estimator")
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
        return _to_inverse(predicted[0, 0].float().cpu().numpy(), self.kind)


# --------------------------------------------------------------------------------------------------------
# PFM (Portable Float Map): "PF" (3 channels) or "Pf" (1), then "W H", then a scale whose sign gives the
# byte order (negative = little-endian); float32 rows follow from the bottom row up.


def write_pfm(path: str | Path, image: np.ndarray) -> Path:
    image = np.asarray(image, dtype=np.float32)
    if image.ndim == 2:
        header = "Pf"
    elif image.ndim == 3 and image.shape[2] == 3:
        header = "PF"
    else:
        raise InputError(f"{path}: PFM holds H x W or H x W x 3 arrays, got {image.shape}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "wb") as f:
        f.write(f"{header}\n{image.shape[1]} {image.shape[0]}\n-1.0\n".encode("ascii"))
        f.write(np.ascontiguousarray(np.flipud(image), dtype="<f4").tobytes())
    os.replace(tmp, path)
    return path


def read_pfm(path: str | Path) -> np.ndarray:
    path = Path(path)
    with open(path, "rb") as f:
        header = f.readline().strip()
        dims = f.readline().decode("ascii", "replace").split()
        scale_line = f.readline().strip()
        data = f.read()
    if header not in (b"PF", b"Pf") or len(dims) != 2:
        raise InputError(f"{path}: not a PFM file (expected 'PF' or 'Pf' then 'width height')")
    try:
        width, height = int(dims[0]), int(dims[1])
        scale = float(scale_line)
    except ValueError:
        raise InputError(f"{path}: PFM header has a bad size or scale line") from None
    channels = 3 if header == b"PF" else 1
    dtype = "<f4" if scale < 0 else ">f4"
    count = width * height * channels
    if width <= 0 or height <= 0 or len(data) < 4 * count:
        raise InputError(f"{path}: PFM data is shorter than {width}x{height}x{channels} floats")
    image = np.frombuffer(data[: 4 * count], dtype=dtype).reshape(height, width, channels)
    image = np.flipud(image).astype(np.float32)
    return image[:, :, 0] if channels == 1 else image


# --------------------------------------------------------------------------------------------------------
# Precomputed maps from any external model

PRECOMPUTED_SUFFIXES = (".npy", ".pfm", ".png")


def read_depth_map(path: str | Path, png_scale: float = 1.0) -> np.ndarray:
    """A single-channel .npy / .pfm / .png (8- or 16-bit; value / png_scale) map as H x W float32."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".npy":
        try:
            values = np.load(path, allow_pickle=False)
        except (ValueError, OSError) as error:
            raise InputError(f"{path}: not a readable .npy array: {error}") from None
    elif suffix == ".pfm":
        values = read_pfm(path)
    elif suffix == ".png":
        values = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if values is None:
            raise InputError(f"{path}: not a readable PNG")
        values = values.astype(np.float32) / np.float32(png_scale)
    else:
        raise InputError(f"{path}: unsupported depth map format (expected one of {list(PRECOMPUTED_SUFFIXES)})")
    values = np.squeeze(np.asarray(values))
    if values.ndim != 2:
        raise InputError(f"{path}: expected a single-channel H x W depth map, got shape {values.shape}")
    if not np.all(np.isfinite(values)):
        raise InputError(f"{path}: the depth map holds {int(np.sum(~np.isfinite(values)))} NaN or inf value(s)")
    return values.astype(np.float32)


class PrecomputedEstimator(MonoEstimator):
    """Maps another model wrote, one per frame: `<folder>/<name>.npy|.pfm|.png`.

    kind: 'inverse_depth' (MiDaS / DPT style disparity) or 'depth' (inverted here; <= 0 = no value).
    A map of another size with the same aspect ratio is resized to the image (bicubic).
    """

    def __init__(
        self, folder: str | Path, kind: str = "inverse_depth", png_scale: float = 1.0, label: str | None = None
    ):
        self.folder = Path(folder)
        if not self.folder.is_dir():
            raise InputError(f"{self.folder}: precomputed depth folder not found")
        if not png_scale > 0:
            raise InputError(f"precomputed estimator: png_scale must be > 0, got {png_scale!r}")
        self.kind = _check_kind(kind, "precomputed estimator")
        self.png_scale = float(png_scale)
        self.label = label or f"precomputed ({self.folder.name})"

    def path_for(self, name: str) -> Path:
        matches = [self.folder / f"{name}{s}" for s in PRECOMPUTED_SUFFIXES if (self.folder / f"{name}{s}").is_file()]
        if len(matches) > 1:
            raise InputError(f"{self.folder}: frame {name!r} has several maps {[m.name for m in matches]}; keep one")
        if not matches:
            present = sorted(p.name for p in self.folder.iterdir() if p.suffix.lower() in PRECOMPUTED_SUFFIXES)[:3]
            raise InputError(
                f"{self.folder}: no {name}.npy / .pfm / .png for frame {name!r} "
                f"(files look like {present or 'nothing'})"
            )
        return matches[0]

    def predict(self, rgb, *, name=None, depth=None, instances=None) -> np.ndarray:
        rgb = check_rgb(rgb)
        if not name:
            raise InputError("the precomputed estimator needs the frame name to find its depth map")
        path = self.path_for(name)
        values = _to_inverse(read_depth_map(path, self.png_scale), self.kind)
        height, width = rgb.shape[:2]
        if values.shape != (height, width):
            if abs(values.shape[1] / values.shape[0] - width / height) > 0.01 * width / height:
                raise InputError(f"{path}: map is {values.shape[1]}x{values.shape[0]}, image is {width}x{height}")
            values = cv2.resize(values, (width, height), interpolation=cv2.INTER_CUBIC)
        return values.astype(np.float32)


# --------------------------------------------------------------------------------------------------------
# Simulated stand-in


@dataclass(frozen=True)
class SimulatedErrors:
    """How the stand-in departs from the truth; every error is drawn from the frame's own seeded stream.

    scale_field: std of the log of a smooth multiplicative field (cubic over a scale_cells x scale_cells grid).
    object_push: std of the log of one multiplicative factor per instance id (pushes and pulls whole objects).
    edge_blur_px: Gaussian sigma (pixels) blurring depth discontinuities as monocular networks do.
    noise: std of per-pixel multiplicative noise.
    affine_scale: range of the random global scale applied after normalising by the median.
    affine_shift: range of the random global shift.
    """

    scale_field: float = 0.08
    scale_cells: int = 3
    object_push: float = 0.08
    edge_blur_px: float = 1.5
    noise: float = 0.01
    affine_scale: tuple[float, float] = (0.5, 2.0)
    affine_shift: tuple[float, float] = (0.0, 0.5)

    def __post_init__(self) -> None:
        for name in ("scale_field", "object_push", "edge_blur_px", "noise"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise InputError(f"simulated estimator: {name} must be a finite number >= 0, got {value!r}")
        if not (isinstance(self.scale_cells, int) and self.scale_cells >= 2):
            raise InputError(f"simulated estimator: scale_cells must be an integer >= 2, got {self.scale_cells!r}")
        low, high = self.affine_scale
        if not 0 < low <= high:
            raise InputError(f"simulated estimator: affine_scale must be 0 < low <= high, got {self.affine_scale!r}")
        low, high = self.affine_shift
        if not low <= high:
            raise InputError(f"simulated estimator: affine_shift must be low <= high, got {self.affine_shift!r}")


class SimulatedEstimator(MonoEstimator):
    """An offline stand-in for a monocular network, made from ground truth (no network is run).

    Output = s * E(1/d) / median + t, where E applies, in order: a low-frequency scale field, per-object
    pushes and pulls (instance ids), edge blur and noise; s and t are a random global affine map, so like a
    real monocular network the output is only affine-related to the true inverse depth. Pixels without
    depth (0) are treated as infinitely far (inverse depth 0). Seeded by (seed, frame name).
    """

    is_stand_in = True

    def __init__(self, seed: int = 0, errors: SimulatedErrors | None = None, **error_options) -> None:
        if errors is not None and error_options:
            raise InputError("simulated estimator: give either errors=SimulatedErrors(...) or its fields, not both")
        try:
            self.errors = errors or SimulatedErrors(**error_options)
        except TypeError as error:
            raise InputError(f"simulated estimator: {error}") from None
        if not isinstance(seed, (int, np.integer)) or seed < 0:
            raise InputError(f"simulated estimator: seed must be a non-negative integer, got {seed!r}")
        self.seed = int(seed)
        self.label = "simulated stand-in (from ground truth depth; not a monocular network)"

    def predict(self, rgb, *, name=None, depth=None, instances=None) -> np.ndarray:
        rgb = check_rgb(rgb)
        if depth is None:
            raise InputError("the simulated stand-in needs the ground truth depth of the frame")
        depth = np.asarray(depth, dtype=np.float64)
        if depth.shape != rgb.shape[:2]:
            raise InputError(f"simulated stand-in: depth is {depth.shape}, image is {rgb.shape[:2]}")
        if not np.all(np.isfinite(depth)) or np.any(depth < 0):
            raise InputError("simulated stand-in: ground truth depth must be finite and >= 0 (0 = no value)")
        if instances is not None and np.shape(instances) != depth.shape:
            raise InputError(f"simulated stand-in: instance ids are {np.shape(instances)}, depth is {depth.shape}")
        if not np.any(depth > 0):
            raise InputError("simulated stand-in: the frame has no valid ground truth depth")
        rng = stream(self.seed, "mono", "simulated", name or "")
        return simulate_inverse_depth(depth, instances, self.errors, rng)


def simulate_inverse_depth(
    depth: np.ndarray, instances: np.ndarray | None, errors: SimulatedErrors, rng: np.random.Generator
) -> np.ndarray:
    height, width = depth.shape
    inverse = np.zeros(depth.shape, np.float64)
    valid = depth > 0
    inverse[valid] = 1.0 / depth[valid]
    # Draw every random quantity in a fixed order, whichever errors are switched off, so one setting never
    # changes the draws of another.
    coarse = rng.standard_normal((errors.scale_cells, errors.scale_cells))
    ids = np.unique(instances) if instances is not None else np.zeros(0, np.int64)
    pushes = rng.standard_normal(len(ids))
    noise = rng.standard_normal(depth.shape)
    scale = rng.uniform(*errors.affine_scale)
    shift = rng.uniform(*errors.affine_shift)

    field = cv2.resize(coarse.astype(np.float32), (width, height), interpolation=cv2.INTER_CUBIC)
    inverse = inverse * np.exp(errors.scale_field * field.astype(np.float64))
    if instances is not None:
        factor = np.exp(errors.object_push * pushes)
        inverse = inverse * factor[np.searchsorted(ids, instances)]
    if errors.edge_blur_px > 0:
        inverse = cv2.GaussianBlur(inverse, (0, 0), errors.edge_blur_px)
    inverse = inverse * (1.0 + errors.noise * noise)
    inverse = np.maximum(inverse, 0.0)
    return (scale * inverse / np.median(inverse[valid]) + shift).astype(np.float32)


# --------------------------------------------------------------------------------------------------------
# Registry

ESTIMATORS = {
    "midas_small": MidasSmallEstimator,
    "visynth": VisynthMonoEstimator,
    "hf": HFEstimator,
    "precomputed": PrecomputedEstimator,
    "simulated": SimulatedEstimator,
}


def make_estimator(name: str, **options) -> MonoEstimator:
    """Build a monocular estimator by name with its options (e.g. weights=..., folder=..., seed=...)."""
    if name not in ESTIMATORS:
        raise InputError(f"unknown monocular estimator {name!r}; choose from {sorted(ESTIMATORS)}")
    try:
        return ESTIMATORS[name](**options)
    except TypeError as error:
        message = re.sub(r"^\w+\.__init__\(\) ", "", str(error))
        raise InputError(f"monocular estimator {name!r}: {message}") from None


# --------------------------------------------------------------------------------------------------------
# The --mono grammar


@dataclass(frozen=True)
class MonoKind:
    """One NAME of the ``--mono NAME[:VALUE]`` grammar: the estimator option VALUE fills, and how it is read."""

    option: str
    what: str  # what VALUE is, for messages
    path: bool = True  # VALUE names a file or folder: it must exist, and is stored absolute
    required: bool = True  # simulated's seed may be left out
    on_device: bool = False  # a network: it runs on the device the SML runs on


MONO_KINDS = {
    "simulated": MonoKind("seed", "an integer seed", path=False, required=False),
    "midas_small": MonoKind("weights", f"a {MIDAS_SMALL_FILE} file", on_device=True),
    "visynth": MonoKind("weights", "a `visynth train-mono` checkpoint", on_device=True),
    "precomputed": MonoKind("folder", "a folder of depth maps"),
    "hf": MonoKind("folder", "a Hugging Face model folder", on_device=True),
}


def mono_grammar() -> str:
    return " | ".join(
        name + ("[:SEED]" if not k.required else f":{k.option.upper()}") for name, k in MONO_KINDS.items()
    )


def _error_settings(text: str, errors_text: str) -> dict:
    """``KEY=NUMBER,...`` -> {KEY: number} (the stand-in's SimulatedErrors fields)."""
    import yaml

    out = {}
    for item in filter(None, errors_text.split(",")):
        key, eq, number = item.partition("=")
        try:
            value = yaml.safe_load(number)
        except yaml.YAMLError:
            value = None
        if not eq or isinstance(value, bool) or not isinstance(value, (int, float)):
            raise InputError(
                f"--mono {text!r}: stand-in errors are KEY=NUMBER pairs, e.g. "
                "simulated:0:scale_field=0.15,object_push=0.15"
            )
        out[key] = value
    return out


@dataclass(frozen=True)
class MonoChoice:
    """A monocular estimator by name with its options: ``parse('midas_small:weights.pt')`` or a config's
    ``{name, options}``; ``build`` makes it."""

    name: str = "simulated"
    options: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.name not in ESTIMATORS:
            raise InputError(f"mono: unknown estimator {self.name!r}; choose from {sorted(ESTIMATORS)}")
        if not isinstance(self.options, Mapping):
            raise InputError(f"mono: options must be a mapping, got {self.options!r}")
        object.__setattr__(self, "options", dict(self.options))

    @classmethod
    def parse(cls, text: str, seed: int | None = None) -> "MonoChoice":
        """``--mono NAME[:VALUE]``; ``seed`` is simulated's seed when the text gives none."""
        name, sep, value = str(text).partition(":")
        kind = MONO_KINDS.get(name)
        if kind is None:
            raise InputError(f"--mono {text!r}: expected {mono_grammar()}")
        if not value:
            if kind.required:
                raise InputError(f"--mono {text!r}: {name} needs {kind.what}: --mono {name}:{kind.option.upper()}")
            return cls(name, {kind.option: seed} if seed is not None else {})
        if not kind.path:
            # simulated:SEED[:KEY=VALUE,...]: the stand-in's error model, SimulatedErrors fields (numbers).
            seed_text, _, errors_text = value.partition(":")
            if seed_text and not seed_text.isdigit():
                raise InputError(f"--mono {text!r}: the value after '{name}:' must be {kind.what}, e.g. {name}:3")
            options = {kind.option: int(seed_text)} if seed_text else ({kind.option: seed} if seed is not None else {})
            options.update(_error_settings(text, errors_text))
            choice = cls(name, options)
            choice.build()  # an unknown or invalid error setting fails here
            return choice
        path = Path(value).expanduser()
        if not path.exists():
            raise InputError(f"--mono {text!r}: {path} does not exist (expected {kind.what})")
        return cls(name, {kind.option: str(path.resolve())})

    @property
    def text(self) -> str:
        kind = MONO_KINDS.get(self.name)
        value = self.options.get(kind.option) if kind else None
        errors = ",".join(f"{k}={v}" for k, v in self.options.items() if kind is None or k != kind.option)
        if self.name == "simulated" and errors:
            return f"{self.name}:{'' if value is None else value}:{errors}"
        return self.name if value is None else f"{self.name}:{value}"

    def resolved(self, seed: int) -> "MonoChoice":
        """Paths made absolute; the stand-in seeded with ``seed`` unless it has its own."""
        options = dict(self.options)
        for key in ("weights", "folder"):
            if options.get(key) is not None:
                options[key] = str(Path(options[key]).expanduser().resolve())
        if self.name == "simulated":
            options.setdefault("seed", seed)
        return MonoChoice(self.name, options)

    def build(self, device: str | None = None) -> MonoEstimator:
        options = dict(self.options)
        kind = MONO_KINDS.get(self.name)
        if device is not None and kind is not None and kind.on_device:
            options.setdefault("device", device)
        return make_estimator(self.name, **options)

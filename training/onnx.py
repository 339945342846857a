"""The SML (and a `visynth train-mono` network) as ONNX, and ONNX Runtime as their second runtime.

``visynth export-model CKPT --out model.onnx`` writes the network with opset :data:`OPSET`, the batch, height
and width dynamic (height and width multiples of 32, the encoder's stride), the checkpoint's settings in the
model's metadata (``visynth.*`` keys), and checks ONNX Runtime against torch at a size other than the one it
was traced at. What is exported is the network rewritten for inference (:func:`export_graph`: BatchNorm
folded, timm's dynamic "same" padding as static Conv pads, each decoder 1x1 projection before its upsampling
and, where it narrows, folded into the 3x3 before it), the same function with fewer operations; height and
width must be multiples of 32. The exporter is torch's TorchScript-based one
(``torch.onnx.export(dynamo=False)``): the network is a plain feed-forward graph, its upsampling is by a fixed
factor, and that exporter writes it in seconds, where the torch.export-based one took minutes on the 2-core
CPUs here.

* SML: inputs ``inputs`` (B x C x H x W, the normalised stacked channels), ``ga_inverse_depth``
  (B x 1 x H x W) and, for a network with scale base ``scaffolding`` (training.sml), ``scaffolding`` (B x 1 x H x
  W, the raw scale-map scaffolding); outputs ``inverse_depth`` and ``scales`` (B x 1 x H x W), the clamp included.
* train-mono network: input ``image`` (B x 3 x H x W, ImageNet-normalised RGB); output ``inverse_depth``
  (B x H x W, relative).

``--runtime onnx`` in ``visynth infer`` and ``visynth eval`` (training.inputs.SmlPredictor for the SML;
training.mono's visynth and midas_small estimators for a learned --mono network) and ``visynth eval-mono``
exports the checkpoint's network the same way in memory and runs it with ONNX Runtime's CPU provider
(:class:`OnnxSml`, :class:`OnnxMono`), with as many intra-op threads as torch has (base.threads); an exported
mono ``.onnx`` runs directly (``--mono visynth:FILE.onnx``; :func:`read_exported` checks it is one).
"""

from __future__ import annotations

import io
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from visynth.base.errors import InputError
from visynth.base.io import atomic_path

OPSET = 17
RUNTIMES = ("torch", "onnx")
PARITY_RTOL = 1e-4  # ONNX Runtime against torch: elementwise relative (SML), relative to the peak (mono)
_CHECK_FLOOR = 1e-6  # denominators below this (a scale clamped to 0) are compared absolutely
SML_NAMES = (("inputs", "ga_inverse_depth"), ("inverse_depth", "scales"))
MONO_NAMES = (("image",), ("inverse_depth",))


def sml_names(scale_base: str) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The exported SML's input and output names: the scaffolding is an input when the scales multiply it."""
    extra = ("scaffolding",) if scale_base == "scaffolding" else ()
    return (SML_NAMES[0] + extra, SML_NAMES[1])


def check_runtime(runtime: str, device: str = "cpu") -> str:
    if runtime not in RUNTIMES:
        raise InputError(f"--runtime {runtime!r} is unknown; expected one of {', '.join(RUNTIMES)}")
    if runtime == "onnx" and device not in ("cpu", "auto"):
        raise InputError(f"--runtime onnx runs on the CPU (ONNX Runtime's CPU provider); got --device {device}")
    return runtime


def _dynamic_axes(names: tuple[tuple[str, ...], tuple[str, ...]], mono: bool) -> dict:
    axes = {n: {0: "batch", 2: "height", 3: "width"} for n in names[0]}
    for n in names[1]:
        axes[n] = {0: "batch", 1: "height", 2: "width"} if mono else {0: "batch", 2: "height", 3: "width"}
    return axes


def _same_pads(conv) -> list[int]:
    """ONNX Conv ``pads`` (begins, then ends) of TensorFlow's "same" padding for an input divisible by the stride:
    then the total, max((k - 1) * d + 1 - s, 0), no longer depends on the input's size (the smaller half first,
    as timm's pad_same does)."""
    totals = [max((k - 1) * d + 1 - s, 0) for k, s, d in zip(conv.kernel_size, conv.stride, conv.dilation)]
    return [t // 2 for t in totals] + [t - t // 2 for t in totals]


def _static_same_conv_class():
    import torch
    from timm.layers.conv2d_same import Conv2dSame
    from torch.nn import functional as F

    class SamePadConv(torch.autograd.Function):
        """timm's dynamic "same" padding as ONNX Conv's own asymmetric ``pads``: the exported graph holds one Conv
        where timm's pad_same writes a shape computation and a Pad (a copy of the feature map that ONNX Runtime
        cannot fuse, and that takes its blocked-layout convolutions out of that layout and back)."""

        @staticmethod
        def forward(ctx, x, weight, bias, stride, pads, dilation, groups):
            half = len(pads) // 2
            torch_pads = [p for i in reversed(range(half)) for p in (pads[i], pads[half + i])]  # last dim first
            return F.conv2d(F.pad(x, torch_pads), weight, bias, stride, 0, dilation, groups)

        @staticmethod
        def symbolic(g, x, weight, bias, stride, pads, dilation, groups):
            args = (x, weight) if bias is None else (x, weight, bias)
            return g.op(
                "Conv", *args, strides_i=list(stride), pads_i=list(pads), dilations_i=list(dilation), group_i=groups
            )

    class StaticSameConv2d(Conv2dSame):
        def forward(self, x):
            if any(size % s for size, s in zip(x.shape[-2:], self.stride)):
                raise InputError(
                    f"exported network: a feature map of {tuple(x.shape[-2:])} is not divisible by its "
                    f"convolution's stride {self.stride}; the input must be a multiple of 32"
                )
            return SamePadConv.apply(
                x, self.weight, self.bias, self.stride, _same_pads(self), self.dilation, self.groups
            )

    return Conv2dSame, StaticSameConv2d


def _project_first_fusion_class():
    import torch
    from torch import nn
    from torch.nn import functional as F

    from visynth.training.sml import FeatureFusionBlock

    class ProjectFirstFusionBlock(FeatureFusionBlock):
        """The fusion block with its 1x1 out-conv before the x2 bilinear upsampling: the two commute exactly (both
        linear; the interpolation weights sum to 1, so the bias passes through), and projecting first runs the
        1x1 conv on a quarter of the pixels and resizes half the channels (out_features = features / 2).

        Where the out-conv narrows (out_features < features), it is also folded into the refining unit's last
        3x3 conv: out_conv(conv2(r) + x) = merged(r) + W_o x, with merged the 3x3 conv of weights W_o W_2 (per
        tap) and bias W_o b_2 + b_o (exact: the 1x1 acts per pixel on conv2's output, after its padding), and
        W_o x the out-conv without its bias on the unit's skip; the 3x3 then writes half the channels."""

        def fold_out_conv(self) -> None:
            out, conv2 = self.out_conv, self.resConfUnit2.conv2
            if out.out_channels >= out.in_channels:
                return
            w_out = out.weight.detach().double()[:, :, 0, 0]
            merged = nn.Conv2d(conv2.in_channels, out.out_channels, conv2.kernel_size, padding=conv2.padding)
            skip = nn.Conv2d(out.in_channels, out.out_channels, 1, bias=False)
            with torch.no_grad():
                merged.weight.copy_(torch.einsum("oc,cikl->oikl", w_out, conv2.weight.double()).float())
                merged.bias.copy_((w_out @ conv2.bias.double() + out.bias.double()).float())
                skip.weight.copy_(out.weight)
            self.merged_conv2, self.skip_out_conv = merged.eval(), skip.eval()

        def forward(self, x, skip=None):
            if skip is not None:
                x = x + self.resConfUnit1(skip)
            if hasattr(self, "merged_conv2"):
                unit = self.resConfUnit2
                x = self.merged_conv2(F.relu(unit.conv1(F.relu(x)))) + self.skip_out_conv(x)
            else:
                x = self.out_conv(self.resConfUnit2(x))
            return F.interpolate(x, scale_factor=2, mode="bilinear", align_corners=True)

    return FeatureFusionBlock, ProjectFirstFusionBlock


def export_graph(network):
    """The copy of ``network`` that is exported: the same function rewritten for inference, so that ONNX Runtime
    runs fewer operations (export_model and OnnxSml check it against ``network`` itself):

    * BatchNorm folded into the convolutions (training.sml.fold_batch_norm);
    * timm's dynamic "same" padding (its stride-2 convolutions) written as each Conv's static ``pads``, which holds
      for inputs whose height and width are multiples of 32 (the network's stride; the sizes it runs at);
    * each decoder fusion block's 1x1 projection moved before its x2 upsampling (they commute), and where it
      halves the channels, folded into the 3x3 conv before it (ProjectFirstFusionBlock)."""
    from visynth.training.sml import fold_batch_norm

    same, static_same = _static_same_conv_class()
    fusion, project_first = _project_first_fusion_class()
    graph = fold_batch_norm(network)
    for module in list(graph.modules()):
        if type(module) is same:
            module.__class__ = static_same
        elif type(module) is fusion:
            module.__class__ = project_first
            module.fold_out_conv()
    return graph


def onnx_bytes(
    network, example: tuple, names: tuple[tuple[str, ...], tuple[str, ...]], opset: int = OPSET, rewrite: bool = True
) -> bytes:
    """``network`` (eval mode) rewritten by :func:`export_graph` (``rewrite``; False: as it is, which bench/sml.py
    times beside it), traced on ``example`` and written as an ONNX model, batch/height/width dynamic."""
    import warnings

    import torch

    if isinstance(opset, bool) or not isinstance(opset, int) or not 11 <= opset <= 20:
        raise InputError(f"--opset {opset!r}: expected an ONNX opset between 11 and 20 (default {OPSET})")
    buffer = io.BytesIO()
    with warnings.catch_warnings(), torch.inference_mode(False), torch.no_grad():
        # The tracer warns about the shape checks it evaluates once; the sizes they guard stay multiples of 32.
        warnings.simplefilter("ignore")
        torch.onnx.export(
            export_graph(network.eval()) if rewrite else network.eval(),
            example,
            buffer,
            dynamo=False,
            opset_version=opset,
            input_names=list(names[0]),
            output_names=list(names[1]),
            dynamic_axes=_dynamic_axes(names, mono=len(names[0]) == 1),
        )
    return buffer.getvalue()


def session(model: bytes | str | Path, threads: int | None = None):
    """An ONNX Runtime CPU session with ``threads`` intra-op threads (default: torch's count, base.threads), one
    inter-op, sequential execution, every graph optimisation (ORT_ENABLE_ALL: its blocked NCHWc layout for the
    convolutions), and torch's wait policy: with ``OMP_WAIT_POLICY=PASSIVE`` (base.threads' default) idle pool
    threads sleep instead of spinning, which on a loaded machine takes the cores the working thread needs."""
    import os

    import onnxruntime as ort
    import torch

    options = ort.SessionOptions()
    options.intra_op_num_threads = int(threads or torch.get_num_threads())
    options.inter_op_num_threads = 1
    options.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    if os.environ.get("OMP_WAIT_POLICY", "").upper() == "PASSIVE":
        options.add_session_config_entry("session.intra_op.allow_spinning", "0")
    source = model if isinstance(model, bytes) else str(model)
    return ort.InferenceSession(source, options, providers=["CPUExecutionProvider"])


class OnnxSml:
    """An SML network run by ONNX Runtime, called like the torch one: ``(x, ga_inv[, scaffold]) -> (inverse,
    scales)``, torch tensors in and out (so training.inputs.SmlPredictor runs either)."""

    def __init__(self, model, opset: int = OPSET, threads: int | None = None, rewrite: bool = True):
        import torch

        self.in_channels = model.in_channels
        self.names = sml_names(model.scale_base)
        example = (torch.zeros(1, model.in_channels, 64, 64),) + (torch.ones(1, 1, 64, 64),) * (len(self.names[0]) - 1)
        self.model_bytes = onnx_bytes(model.eval(), example, self.names, opset, rewrite)
        self.session = session(self.model_bytes, threads)

    def __call__(self, x, ga_inv, scaffold=None):
        import torch

        from visynth.training.sml import check_input_size

        check_input_size(x, self.in_channels, "SML input")  # multiples of 32: the exported graph's pads assume it
        maps = (ga_inv, scaffold)[: len(self.names[0]) - 1]
        feeds = {"inputs": np.ascontiguousarray(x.detach().cpu().float().contiguous().numpy())}
        feeds |= {
            name: np.ascontiguousarray(m.detach().cpu().float().numpy()) for name, m in zip(self.names[0][1:], maps)
        }
        inverse, scales = self.session.run(list(self.names[1]), feeds)
        return torch.from_numpy(inverse), torch.from_numpy(scales)


class OnnxMono:
    """A monocular network (`visynth train-mono`'s, or MiDaS small) run by ONNX Runtime, called like the torch
    one: ``image`` (B x 3 x H x W, torch) -> relative inverse depth (B x H x W, torch); so that
    training.mono.network.predict_inverse_depth runs either. Built from the torch ``network`` (exported in
    memory, as `visynth export-model` does) or, with :meth:`from_file`, from an exported ``.onnx``."""

    def __init__(self, network=None, opset: int = OPSET, threads: int | None = None, *, model_bytes=None):
        import torch

        if model_bytes is None:
            model_bytes = onnx_bytes(network.eval(), (torch.zeros(1, 3, 64, 64),), MONO_NAMES, opset)
        self.model_bytes = model_bytes
        self.session = session(model_bytes, threads)

    @classmethod
    def from_file(cls, path: str | Path, threads: int | None = None) -> tuple["OnnxMono", dict]:
        """(the network, its ``visynth.*`` metadata) of a mono model `visynth export-model` wrote."""
        path = Path(path)
        read_exported(path, "mono")
        return cls(model_bytes=path.read_bytes(), threads=threads), read_metadata(path)

    def __call__(self, x):
        import torch

        from visynth.training.sml import check_input_size

        check_input_size(x, 3, "mono network input")
        (inverse,) = self.session.run(
            list(MONO_NAMES[1]), {"image": np.ascontiguousarray(x.detach().cpu().float().numpy())}
        )
        return torch.from_numpy(inverse)


def read_exported(path: str | Path, kind: str) -> dict:
    """The metadata of ``path``, checked to be a ``kind`` ("sml" | "mono") model `visynth export-model` wrote, with
    that kind's input and output names; else InputError naming the file and what is wrong."""
    import onnx

    path = Path(path)
    what = f"an ONNX {'SML' if kind == 'sml' else 'mono network'} that `visynth export-model` wrote"
    if path.is_dir() or not path.is_file():
        raise InputError(f"{path}: {'is a folder' if path.is_dir() else 'file not found'} (expected {what})")
    try:
        proto = onnx.load(str(path), load_external_data=False)
    except Exception as error:  # protobuf raises its own DecodeError, and others, on foreign bytes
        raise InputError(f"{path}: not an ONNX model ({type(error).__name__}); expected {what}") from None
    meta = read_metadata(proto)
    sml = meta.get("sml") if isinstance(meta.get("sml"), dict) else {}
    names = sml_names(sml.get("scale_base", "ga")) if kind == "sml" else MONO_NAMES
    got = (tuple(i.name for i in proto.graph.input), tuple(o.name for o in proto.graph.output))
    if "kind" not in meta:
        raise InputError(f"{path}: an ONNX model without visynth's metadata (visynth.kind); expected {what}")
    if meta["kind"] != kind or got != names:
        raise InputError(
            f"{path}: a visynth {meta['kind']!r} model with inputs {list(got[0])} and outputs {list(got[1])}; "
            f"expected {what} (inputs {list(names[0])}, outputs {list(names[1])})"
        )
    return meta


def max_relative_error(got: np.ndarray, want: np.ndarray, peak: bool = False) -> float:
    """max |got - want| / max(|want|, 1e-6), elementwise; with ``peak``, max |got - want| / max |want| (for the
    mono network, whose ReLU output is exactly 0 over most of a random network's map, where an elementwise
    ratio measures nothing but float noise over zero)."""
    got, want = np.asarray(got, np.float64), np.asarray(want, np.float64)
    if peak:
        return float(np.max(np.abs(got - want)) / max(float(np.max(np.abs(want))), _CHECK_FLOOR))
    return float(np.max(np.abs(got - want) / np.maximum(np.abs(want), _CHECK_FLOOR)))


@dataclass(frozen=True)
class ExportedModel:
    path: Path
    kind: str  # "sml" | "mono"
    opset: int
    inputs: tuple[str, ...]
    check_size: tuple[int, int]
    max_rel_error: float


def _load_network(checkpoint: Path):
    """(kind, network in eval mode, metadata) of an SML or `visynth train-mono` checkpoint."""
    from visynth.training.sml import load_checkpoint, read_checkpoint

    raw = read_checkpoint(checkpoint)
    hyper = raw.get("hyper_parameters") if isinstance(raw, dict) else None
    hyper = hyper if isinstance(hyper, dict) else {}
    if isinstance(hyper.get("mono"), dict):
        from visynth.training.mono.checkpoint import load_visynth_mono

        network, saved = load_visynth_mono(checkpoint)
        return "mono", network, {"mono": saved}
    model = load_checkpoint(checkpoint)  # an InputError names what is wrong with a file that is neither
    meta = {"sml": model.config()}
    if hyper.get("normalization") is not None:
        meta["normalization"] = hyper["normalization"]
    if isinstance(hyper.get("data"), dict):
        meta["data"] = hyper["data"]
    return "sml", model, meta


def export_model(checkpoint: str | Path, out: str | Path, opset: int = OPSET, check_size=(160, 224)) -> ExportedModel:
    """Write ``checkpoint``'s network to ``out`` as ONNX and check ONNX Runtime against torch (raises
    InputError past :data:`PARITY_RTOL`)."""
    import onnx
    import torch

    from visynth.base.io import claim_output

    checkpoint, out = Path(checkpoint), Path(out)
    kind, network, meta = _load_network(checkpoint)
    out = claim_output(out, "--out", "file", (".onnx",))
    names = sml_names(network.scale_base) if kind == "sml" else MONO_NAMES
    channels = network.in_channels if kind == "sml" else 3
    example = (torch.zeros(1, channels, 64, 64),) + (torch.ones(1, 1, 64, 64),) * (len(names[0]) - 1)
    model_bytes = onnx_bytes(network, example, names, opset)
    proto = onnx.load_from_string(model_bytes)
    for key, value in {"kind": kind, "checkpoint": checkpoint.name, "opset": opset, **meta}.items():
        entry = proto.metadata_props.add()
        entry.key, entry.value = f"visynth.{key}", value if isinstance(value, str) else json.dumps(value)
    onnx.checker.check_model(proto)
    # Parity at a size the trace never saw: the height and width really are dynamic.
    h, w = check_size
    generator = torch.Generator().manual_seed(0)
    feeds = [torch.randn(2, channels, h, w, generator=generator)]
    for _ in names[0][1:]:  # GA inverse depth (1/m) and, for scale base scaffolding, the scaffolding
        feeds.append(0.2 + torch.rand(2, 1, h, w, generator=generator))
    with torch.inference_mode():
        want = network(*feeds)
    want = [t.numpy() for t in (want if isinstance(want, tuple) else (want,))]
    got = session(proto.SerializeToString()).run(list(names[1]), {n: t.numpy() for n, t in zip(names[0], feeds)})
    error = max(max_relative_error(g, wv, peak=kind == "mono") for g, wv in zip(got, want))
    if not error <= PARITY_RTOL:
        raise InputError(f"{checkpoint}: ONNX Runtime differs from torch by {error:.2e} relative (> {PARITY_RTOL})")
    with atomic_path(out) as tmp:
        onnx.save(proto, str(tmp))
    return ExportedModel(out, kind, opset, names[0], (h, w), error)


def read_metadata(path) -> dict:
    """The ``visynth.*`` metadata of an exported model, a path or a loaded ModelProto (JSON values decoded)."""
    import onnx

    proto = path if isinstance(path, onnx.ModelProto) else onnx.load(str(path), load_external_data=False)
    out = {}
    for entry in proto.metadata_props:
        if entry.key.startswith("visynth."):
            try:
                out[entry.key[len("visynth.") :]] = json.loads(entry.value)
            except json.JSONDecodeError:
                out[entry.key[len("visynth.") :]] = entry.value
    return out

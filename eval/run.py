"""`visynth eval`: GA only and GA+SML on one dataset, scored on the same pixels, as Markdown / CSV / JSON tables
with the paper's numbers beside ours where the setting matches, and figures in the paper's row layout.

Per frame (the reference pipeline, VI-Depth ``pipeline.py``): monocular relative inverse depth (training.mono) ->
GA against the sparse points that lie inside the protocol's valid range, clamped to its prediction range ->
scale-map scaffolding -> SML (its inputs normalised with the statistics stored in the checkpoint) -> metrics of
GA depth and SML depth against the ground truth on the protocol's pixels (eval.protocols, eval.metrics).

Frames whose GA cannot be fitted (fewer than 3 valid sparse points, or a singular fit) are degenerate: both
methods leave them out, so GA and GA+SML are always averaged over the same images; they are counted and listed.

``--sparse`` per dataset kind:

    void       150 | 500 | 1500: the release's own points (XIVO) at that density (default 150)
    nyuv2      uniform:N | harris_kmeans:N, drawn from the ground truth per frame (required)
    tartanair  a sim.sparse recipe PATTERN:POINTS[:SOURCE], run along each sequence, e.g. vins:150 (required)
    visynth    NAME of a stored sparse set (sequence/sparse/NAME/; the default when every sequence has the
               same single set), or a recipe PATTERN:POINTS[:SOURCE] computed in memory (sim.sparse.iter_sparsify)
"""

from __future__ import annotations

import dataclasses
import itertools
import json
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from eval.metrics import METRIC_KEYS, MetricsSummary, average_metrics
from eval.protocols import EvalProtocol, get_protocol
from eval.reference_numbers import Setting, canonical_depth_model, matching_rows
from eval.tables import Column, Table, metric_columns, write_text
from base.errors import InputError

DATASET_KINDS = ("void", "nyuv2", "tartanair", "visynth")
VOID_DENSITIES = (150, 500, 1500)
METHODS = ("GA only", "GA+SML")
STAND_IN_TAG = "STAND-IN"


# ------------------------------------------------------------------------------------------- arguments


@dataclass(frozen=True)
class DatasetArg:
    kind: str
    path: Path

    @classmethod
    def parse(cls, text: str) -> "DatasetArg":
        kind, sep, path = str(text).partition(":")
        if kind not in DATASET_KINDS:
            raise InputError(f"--dataset {text!r}: unknown dataset kind {kind!r}; expected KIND:PATH with KIND one of "
                             f"{', '.join(DATASET_KINDS)}")
        if not sep or not path:
            raise InputError(f"--dataset {text!r}: expected KIND:PATH, e.g. void:/data/void_release")
        resolved = Path(path).expanduser()
        if not resolved.exists():
            raise InputError(f"--dataset {text!r}: {resolved} does not exist")
        return cls(kind, resolved.resolve())

    def __str__(self) -> str:
        return f"{self.kind}:{self.path}"


@dataclass(frozen=True)
class SparseChoice:
    """How a dataset's sparse depth is obtained, and what that means for matching the paper's settings."""

    text: str
    kind: str  # release | protocol | recipe | stored
    points: int | None
    sparsifier: str  # void | vins | <pattern> | unstated (NYUv2: the paper does not say)
    density: int = 150

    @property
    def in_memory_recipe(self) -> bool:
        return self.kind == "recipe"


def resolve_sparse(dataset: DatasetArg, text: str | None, split: str | None = None) -> SparseChoice:
    """Interpret ``--sparse`` for a dataset kind (see the module docstring)."""
    kind = dataset.kind
    if kind == "void":
        value = "150" if text is None else str(text)
        if not value.isdigit() or int(value) not in VOID_DENSITIES:
            raise InputError(f"--sparse {value!r}: VOID ships its own sparse depth; choose its density, one of "
                             f"{', '.join(map(str, VOID_DENSITIES))}")
        return SparseChoice(value, "release", int(value), "void", int(value))
    if kind == "nyuv2":
        from training.datasets.sparse_protocols import parse_sparse_protocol

        if text is None:
            raise InputError("--sparse is required for nyuv2 (it has no sparse depth): uniform:N or harris_kmeans:N, "
                             "e.g. uniform:500 (NLSPN) or harris_kmeans:1500 (KBNet)")
        protocol = parse_sparse_protocol(text)
        return SparseChoice(str(text), "protocol", int(protocol.n_points), "unstated")
    if text is not None and ":" in str(text):
        return _recipe(str(text), "recipe")
    if kind == "tartanair":
        raise InputError(f"--sparse {text!r}: TartanAir has no sparse depth; give a recipe PATTERN:POINTS[:SOURCE], e.g. vins:150"
                         if text is not None else
                         "--sparse is required for tartanair: a recipe PATTERN:POINTS[:SOURCE], e.g. vins:150 (the paper's proxy)")
    # visynth: a stored set
    sequences = find_visynth_sequences(dataset.path, split)
    sets = [set(stored_sparse_sets(seq)) for seq in sequences]
    if text is None:
        common = set.intersection(*sets) if sets else set()
        if len(common) != 1 or any(len(s) != 1 for s in sets):
            listed = sorted(set.union(*sets)) if sets else []
            raise InputError(f"{dataset.path}: choose the sparse depth with --sparse NAME (stored sets: "
                             f"{', '.join(listed) or 'none'}) or a recipe PATTERN:POINTS[:SOURCE], e.g. vins:150")
        text = common.pop()
    for seq, names in zip(sequences, sets):
        if text not in names:
            raise InputError(f"{seq}: no stored sparse set {text!r} (has {', '.join(sorted(names)) or 'none'}); make it "
                             "with `visynth sparsify` or use a recipe PATTERN:POINTS[:SOURCE]")
    return _stored_choice(sequences[0], str(text))


def _recipe(text: str, kind: str) -> SparseChoice:
    from sim.sparse.sparsify import SparsifySpec
    from sim.sparse.store import parse_spec

    _, pattern, points, source = parse_spec(text)
    SparsifySpec(pattern, points, source)  # validates the pattern, count and source
    return SparseChoice(text, kind, points, pattern)


def _stored_choice(sequence: Path, name: str) -> SparseChoice:
    settings = sequence / "sparse" / name / "settings.json"
    spec = json.loads(settings.read_text()).get("spec", {}) if settings.is_file() else {}
    return SparseChoice(name, "stored", spec.get("points"), spec.get("pattern", name))


def find_visynth_sequences(root: Path, split: str | None = None) -> list[Path]:
    """Complete visynth sequences under root (or root/<split>): every folder with a complete meta.json."""
    from sim.sequence import read_meta

    base = Path(root) / split if split else Path(root)
    if not base.is_dir():
        raise InputError(f"{base}: not a folder of visynth sequences")
    found = []
    for meta_path in sorted(base.rglob("meta.json")):
        meta = read_meta(meta_path.parent)
        if isinstance(meta, dict) and "intrinsics" in meta and meta.get("status") == "complete":
            found.append(meta_path.parent)
    if not found:
        raise InputError(f"{base}: no complete visynth sequence (no folder with a complete meta.json)")
    return found


def stored_sparse_sets(sequence: Path) -> list[str]:
    folder = Path(sequence) / "sparse"
    return sorted(p.name for p in folder.glob("*") if p.is_dir() and not p.name.startswith(".")) if folder.is_dir() else []


@dataclass(frozen=True)
class MonoChoice:
    """``--mono``: simulated[:SEED][:KEY=VALUE,...] | midas_small:WEIGHTS | precomputed:DIR | hf:FOLDER."""

    name: str
    options: dict
    text: str

    @classmethod
    def parse(cls, text: str, seed: int = 0) -> "MonoChoice":
        name, sep, value = str(text).partition(":")
        if name == "simulated":
            # simulated[:SEED][:KEY=VALUE,...]: error settings are training.mono.SimulatedErrors fields (numbers).
            seed_text, _, errors_text = value.partition(":")
            if sep and seed_text and not seed_text.isdigit():
                raise InputError(f"--mono {text!r}: the simulated stand-in takes an integer seed, e.g. simulated:3")
            import yaml

            options = {"seed": int(seed_text) if seed_text else seed}
            for item in filter(None, errors_text.split(",")):
                key, eq, number = item.partition("=")
                try:
                    options[key] = yaml.safe_load(number)
                except yaml.YAMLError:
                    eq = ""
                if not eq or isinstance(options[key], bool) or not isinstance(options[key], (int, float)):
                    raise InputError(f"--mono {text!r}: stand-in errors are KEY=NUMBER pairs, e.g. "
                                     "simulated:0:scale_field=0.15,object_push=0.15")
            from training.mono import make_estimator

            make_estimator(name, **options)  # an unknown or invalid error setting fails here
            return cls(name, options, str(text))
        keys = {"midas_small": "weights", "precomputed": "folder", "hf": "folder"}
        if name not in keys:
            raise InputError(f"--mono {text!r}: expected simulated[:SEED], midas_small:WEIGHTS, precomputed:DIR or hf:FOLDER")
        if not value:
            raise InputError(f"--mono {text!r}: {name} needs a path after ':'")
        path = Path(value).expanduser()
        if not path.exists():
            raise InputError(f"--mono {text!r}: {path} does not exist")
        return cls(name, {keys[name]: str(path.resolve())}, str(text))

    def build(self, device: str = "cpu"):
        from training.mono import make_estimator

        options = dict(self.options)
        if self.name in ("midas_small", "hf"):
            options["device"] = device  # the networks run where the SML runs
        return make_estimator(self.name, **options)

    def depth_model(self, declared: str | None) -> str | None:
        """The paper's name of the monocular model (None for the stand-in or an undeclared external model)."""
        if self.name == "simulated":
            if declared is not None:
                raise InputError("--depth-model names the network that made the depth maps; the simulated stand-in is none")
            return None
        if declared is not None:
            return canonical_depth_model(declared)
        return "MiDaS-small" if self.name == "midas_small" else None


# ------------------------------------------------------------------------------------------- frames


@dataclass(frozen=True)
class FrameStream:
    """The frames of a dataset, in order: ``iterate()`` yields training.data.SourceFrame objects."""

    length: int
    iterate: Callable[[], Iterator[Any]]
    notes: list[str] = field(default_factory=list)


def open_frames(dataset: DatasetArg, sparse: SparseChoice, split: str | None, max_frames: int | None,
                seed: int) -> FrameStream:
    """Every frame with its sparse depth: a recipe runs in memory along each sequence (``pattern_frames``);
    stored sets, VOID's own points and NYUv2's protocols come through training.data.FrameSource."""
    from sim.sparse.sparsify import SparsifySpec
    from sim.sparse.store import parse_spec
    from training.data import FrameSource, SourceConfig

    if sparse.in_memory_recipe:
        _, pattern, points, source = parse_spec(sparse.text)
        groups = ground_truth_groups(dataset, split)
        return pattern_frames(groups, SparsifySpec(pattern, points, source), seed, max_frames)
    split = split or ("test" if dataset.kind in ("void", "nyuv2") else None)
    config = SourceConfig(
        kind=dataset.kind, root=str(dataset.path), split=split,
        sparse=None if dataset.kind == "void" else sparse.text, density=sparse.density,
        max_frames=max_frames,
    )
    source = FrameSource(config, seed)
    return FrameStream(len(source), lambda: iter(source), source.notes)


@dataclass(frozen=True)
class FrameGroup:
    """Frames that form one sequence (trackers run along it); ``poses`` (N, 4, 4) T_world_cam or None."""

    key: str
    K: np.ndarray
    length: int
    frames: Callable[[], Iterator[Any]]  # SourceFrame objects with ground truth (sparse depth ignored)
    poses: np.ndarray | None = None
    is_sequence: bool = True


def ground_truth_groups(dataset: DatasetArg, split: str | None = None) -> list[FrameGroup]:
    """A dataset's frames with ground truth, grouped by sequence, for making sparse depth from a pattern."""
    from training.data import SourceFrame

    kind, root = dataset.kind, dataset.path
    if kind == "visynth":
        from sim.sequence import load_sequence
        from training.datasets import DepthSample, check_depth_finite

        groups = []
        for folder in find_visynth_sequences(root, split):
            seq = load_sequence(folder)
            rel = seq.root.relative_to(root).as_posix() if seq.root != root else seq.root.name

            def frames(seq=seq, rel=rel):
                for i in range(len(seq)):
                    frame = seq[i]
                    depth = check_depth_finite(np.asarray(frame.depth, np.float32), f"{seq.root} frame {i}")
                    instances = frame.instance if frame.instance is not None and frame.instance.shape == depth.shape else None
                    yield SourceFrame(DepthSample(name=f"{rel}/{i:06d}", rgb=frame.rgb, depth_gt_m=depth,
                                                  K=np.asarray(seq.K, np.float64),
                                                  pose=np.asarray(frame.T_world_cam, np.float64)), instances)

            groups.append(FrameGroup(rel, np.asarray(seq.K, np.float64), len(seq), frames, np.asarray(seq.poses)))
        return groups
    if kind == "tartanair":
        from sim.frames import tartanair_to_cv_pose
        from training.datasets.tartanair import TartanAirDataset

        data = TartanAirDataset(root)
        groups, start = [], 0
        for sequence in data.sequences:
            def frames(start=start, n=len(sequence)):
                return (SourceFrame(data[start + i]) for i in range(n))

            groups.append(FrameGroup(sequence.name, data.K, len(sequence), frames, tartanair_to_cv_pose(sequence.poses_ned)))
            start += len(sequence)
        return groups
    if kind == "void":
        from training.datasets.void import VoidDataset, read_intrinsics, read_pose

        data = VoidDataset(root, 150, split or "test")
        keys = [f.name.rsplit("/", 1)[0] for f in data.frames]
        groups, start = [], 0
        for key, members in itertools.groupby(range(len(keys)), key=lambda i: keys[i]):
            members = list(members)
            files = [data.frames[i] for i in members]
            poses = (np.stack([read_pose(f.absolute_pose) for f in files])
                     if all(f.absolute_pose is not None for f in files) else None)

            def frames(members=members):
                return (SourceFrame(data[i]) for i in members)

            groups.append(FrameGroup(key, read_intrinsics(files[0].intrinsics), len(members), frames, poses))
        return groups
    from training.datasets.nyuv2 import NyuV2Dataset

    data = NyuV2Dataset(root, split or "test")
    return [FrameGroup("nyuv2", data[0].K if len(data) else np.eye(3), len(data),
                       lambda: (SourceFrame(data[i]) for i in range(len(data))), None, is_sequence=False)]


def pattern_frames(groups: list[FrameGroup], spec, seed: int, max_frames: int | None = None) -> FrameStream:
    """Frames with sparse depth from a sim.sparse recipe (a SparsifySpec), run along each group in memory, or
    from a training.datasets sparse protocol (``spec`` = a SparseProtocol: per frame, seeded by frame name).

    A recipe's seed is a named stream of (seed, group key): a sequence always gets the same points, whatever
    else is swept. Trackers need sequences (NYUv2's labeled frames are single images).
    """
    from base.seeding import stream
    from sim.sparse.sparsify import SAMPLED_PATTERNS, SparsifySpec, iter_sparsify

    total = sum(g.length for g in groups)
    length = min(total, max_frames) if max_frames else total
    is_recipe = isinstance(spec, SparsifySpec)
    if is_recipe and spec.pattern not in SAMPLED_PATTERNS and not all(g.is_sequence for g in groups):
        raise InputError(f"sparse pattern {spec.pattern!r} tracks points along a sequence; this dataset's frames are "
                         f"single images (use a sampled pattern: {', '.join(SAMPLED_PATTERNS)})")

    def with_points(sample, depth_m, valid, requested):
        return dataclasses.replace(sample, sparse_depth_m=depth_m.astype(np.float32), sparse_valid=valid.astype(bool),
                                   sparse_requested=requested)

    def iterate():
        emitted = 0
        for group in groups:
            if emitted >= length:
                return
            count = min(group.length, length - emitted)
            frames = itertools.islice(group.frames(), count)
            if not is_recipe:
                for frame in frames:
                    drawn = spec.sample(frame.sample.rgb, frame.sample.depth_gt_m,
                                        stream(seed, "eval", "sparse", spec.name, frame.sample.name))
                    yield dataclasses.replace(frame, sample=with_points(frame.sample, drawn.depth_m, drawn.valid, drawn.requested))
                    emitted += 1
                continue
            group_spec = dataclasses.replace(spec, seed=int(stream(seed, "eval", "sparse", group.key).integers(2**31 - 1)))
            for_rgb, for_depth, for_frame = itertools.tee(frames, 3)
            poses = group.poses[:count] if group.poses is not None and spec.pattern not in SAMPLED_PATTERNS else None
            sparse = iter_sparsify((f.sample.rgb for f in for_rgb), (f.sample.depth_gt_m for f in for_depth), group.K,
                                   poses, group_spec)
            for frame, sf in zip(for_frame, sparse):
                yield dataclasses.replace(frame, sample=with_points(frame.sample, sf.depth, sf.valid, sf.requested))
                emitted += 1

    return FrameStream(length, iterate)


def estimator_frame_name(sample_name: str) -> str:
    """The name the monocular estimator gets (training.data's convention: '/' -> '_', so precomputed maps are
    found in one flat folder)."""
    return sample_name.replace("/", "_")


# ------------------------------------------------------------------------------------------- SML inference


class SmlRunner:
    """A trained SML and its normalisation statistics; ``predict`` maps one frame's GA depth and scaffolding to
    the SML's metric inverse depth and regressed scales at the frame's size.

    The network runs where `visynth infer` runs it (training.infer.network_size: the frame's size rounded to
    multiples of 32; inputs built by training.data.normalized_inputs, sparse points moved to their new pixel); the
    depth comes back to the frame's size bicubic (as VI-Depth and `visynth infer` do) and is clamped to the
    prediction range again, since bicubic interpolation can overshoot; the scales come back bilinear.
    """

    def __init__(self, checkpoint: str | Path, prediction_range, device: str = "cpu", norm=None) -> None:
        from training.data import NormStats
        from training.sml import InputSpec, load_checkpoint, read_checkpoint

        path = Path(checkpoint)
        raw = read_checkpoint(path)
        hyper = raw.get("hyper_parameters") or {}
        self.model = load_checkpoint(path, depth_range=(prediction_range.min_depth, prediction_range.max_depth)).to(device)
        self.model.eval()
        if self.model.inputs is None:
            raise InputError(f"{path}: the checkpoint's {self.model.in_channels} input channels are not named; "
                             "only ga_depth,scaffolding (2 channels) can be assumed")
        self.inputs: InputSpec = self.model.inputs
        stored = hyper.get("normalization") if isinstance(hyper, dict) else None
        if norm is not None:
            self.stats, self.stats_source = norm, "--norm"
        elif stored is not None:
            self.stats, self.stats_source = NormStats.from_dict(stored, str(path)), "checkpoint"
        else:
            raise InputError(f"{path}: the checkpoint holds no normalisation statistics (hyper_parameters.normalization, "
                             "written by `visynth train`); give them with --norm GA_MEAN,GA_STD,SCAFFOLD_MEAN,SCAFFOLD_STD")
        data = hyper.get("data") if isinstance(hyper, dict) else None
        self.trained_with = data if isinstance(data, dict) else {}
        self.path = path
        self.device = device
        self.prediction_range = prediction_range

    @property
    def label(self) -> str:
        text = self.path.name
        mono = self.trained_with.get("mono")
        if mono:
            text += f" (trained with {mono}{' — ' + STAND_IN_TAG if self.trained_with.get('mono_is_stand_in') else ''})"
        return text

    def predict(self, aligned, rgb: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        import torch
        from torch.nn import functional as F

        from training.data import normalized_inputs, resize_linear, resize_sparse, unit_range
        from training.infer import network_size

        height, width = aligned.ga_inv.shape
        size = network_size(height, width)
        ga = resize_linear(aligned.ga_inv, size)
        scaffold_unit = resize_linear(unit_range(aligned.scaffold), size)  # rescaled over the whole frame first
        _, sparse_valid = resize_sparse(aligned.sparse_inv, aligned.sparse_valid, size)
        rgb_in = resize_linear(rgb, size) if rgb is not None and {"gradients", "grayscale", "rgb"} & set(self.inputs.channels) else None
        x = normalized_inputs(self.inputs, self.stats, ga, scaffold_unit, rgb=rgb_in, sparse_valid=sparse_valid)
        with torch.inference_mode():
            x_t = torch.from_numpy(x)[None].to(self.device)
            ga_t = torch.from_numpy(np.ascontiguousarray(ga, np.float32))[None, None].to(self.device)
            inverse, scales = self.model(x_t, ga_t)
            if size != (height, width):
                inverse = F.interpolate(inverse.float(), size=(height, width), mode="bicubic", align_corners=False)
                scales = F.interpolate(scales.float(), size=(height, width), mode="bilinear", align_corners=False)
            inverse = inverse.clamp(self.prediction_range.min_inverse, self.prediction_range.max_inverse)
        return inverse[0, 0].float().cpu().numpy(), scales[0, 0].float().cpu().numpy()


# ------------------------------------------------------------------------------------------- one frame


@dataclass(frozen=True)
class FrameResult:
    """One frame through the pipeline; arrays are H x W at the frame's size."""

    name: str
    n_points: int
    coverage: float
    clark_evans: float  # nan with fewer than 2 points
    ga_status: str
    scaffold_status: str
    degenerate: bool
    metrics: dict[str, dict[str, float]]  # method -> metrics (empty for a degenerate frame)
    ga_depth_m: np.ndarray
    sml_depth_m: np.ndarray | None
    scales: np.ndarray | None
    scaffold: np.ndarray
    eval_valid: np.ndarray


def sparse_spread(valid: np.ndarray) -> tuple[float, float]:
    """(convex-hull coverage of the image, Clark-Evans ratio) of the valid sparse points (sim.sparse.stats)."""
    from sim.sparse.stats import clark_evans, hull_coverage

    rows, cols = np.nonzero(valid)
    pixels = np.column_stack([cols, rows]).astype(np.float64)
    return hull_coverage(pixels, valid.shape), clark_evans(pixels, valid.shape)


def run_frame(sample, mono_inv: np.ndarray, protocol: EvalProtocol, sml: SmlRunner | None) -> FrameResult:
    """GA (+ SML) of one frame and its metrics on the protocol's pixels."""
    from training.align import AlignStatus, DepthRange
    from training.data import align_and_scaffold

    valid_range = DepthRange(protocol.min_depth_m, protocol.max_depth_m)
    prediction_range = DepthRange(protocol.min_pred_m, protocol.max_pred_m)
    aligned = align_and_scaffold(mono_inv, sample.sparse_depth_m, sample.sparse_valid, valid_range, prediction_range)
    ga_status = AlignStatus(int(aligned.ga.status))
    degenerate = ga_status != AlignStatus.OK
    ga_depth = (1.0 / aligned.ga_inv.astype(np.float64)).astype(np.float32)
    sml_depth = scales = None
    metrics: dict[str, dict[str, float]] = {}
    eval_valid = protocol.valid_mask(sample.depth_gt_m)
    if not degenerate:
        metrics["GA only"] = protocol.evaluate(ga_depth, sample.depth_gt_m)
        if sml is not None:
            sml_inv, scales = sml.predict(aligned, sample.rgb)
            sml_depth = (1.0 / sml_inv.astype(np.float64)).astype(np.float32)
            metrics["GA+SML"] = protocol.evaluate(sml_depth, sample.depth_gt_m)
    coverage, spread = sparse_spread(aligned.sparse_valid)
    return FrameResult(
        name=sample.name, n_points=aligned.n_points, coverage=coverage, clark_evans=spread,
        ga_status=ga_status.name, scaffold_status=aligned.scaffold_status.name, degenerate=degenerate,
        metrics=metrics, ga_depth_m=ga_depth, sml_depth_m=sml_depth, scales=scales, scaffold=aligned.scaffold,
        eval_valid=eval_valid,
    )


# ------------------------------------------------------------------------------------------- the run


@dataclass(frozen=True)
class EvalConfig:
    dataset: DatasetArg
    protocol: EvalProtocol
    out: Path
    checkpoint: Path | None = None  # None: GA only
    sparse: str | None = None
    mono: str = "simulated"
    depth_model: str | None = None  # the network behind precomputed / hf depth (for the paper's numbers)
    split: str | None = None
    max_frames: int | None = None
    figures: int = 3
    device: str = "auto"
    seed: int = 0
    norm: Any = None  # training.data.NormStats overriding the checkpoint's
    save_predictions: bool = False

    def __post_init__(self) -> None:
        if self.checkpoint is not None and not Path(self.checkpoint).is_file():
            raise InputError(f"--checkpoint {self.checkpoint}: file not found (or 'none' for GA only)")
        if self.max_frames is not None and (not isinstance(self.max_frames, int) or self.max_frames < 1):
            raise InputError(f"--max-frames must be a positive integer, got {self.max_frames!r}")
        if not isinstance(self.figures, int) or self.figures < 0:
            raise InputError(f"--figures must be an integer >= 0, got {self.figures!r}")
        if self.device not in ("auto", "cpu", "cuda"):
            raise InputError(f"--device must be auto, cpu or cuda, got {self.device!r}")


def resolve_device(device: str) -> str:
    import torch

    if device == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if device == "cuda" and not torch.cuda.is_available():
        raise InputError("--device cuda: torch sees no CUDA device")
    return device


@dataclass
class EvalResult:
    table: Table
    summaries: dict[str, MetricsSummary]
    frames: list[FrameResult]  # arrays dropped (only the figure frames keep theirs while running)
    notes: list[str]
    paths: dict[str, Path]
    stand_in: bool
    sparse: SparseChoice


def _figure_indices(length: int, count: int) -> set[int]:
    if count <= 0 or length <= 0:
        return set()
    return {int(round(v)) for v in np.linspace(0, length - 1, min(count, length))}


def evaluate_frames(stream: FrameStream, estimator, protocol: EvalProtocol, sml: SmlRunner | None, *,
                    progress: bool = True, desc: str = "eval", figure_indices: set[int] = frozenset(),
                    predictions_dir: Path | None = None, mono_cache: dict | None = None):
    """Every frame of ``stream`` through the pipeline -> (FrameResults without their arrays, FigureFrames of the
    frames in ``figure_indices``). ``mono_cache`` (frame name -> monocular map) lets sweeps run the monocular
    estimator once per frame; ``predictions_dir`` receives NNNNNN.npz (GA, SML, ground-truth depth) per scored frame.
    """
    from tqdm import tqdm

    from eval.figures import FigureFrame

    if predictions_dir is not None:
        Path(predictions_dir).mkdir(parents=True, exist_ok=True)
    figure_frames: list[FigureFrame] = []
    frames: list[FrameResult] = []
    bar = tqdm(total=stream.length, desc=desc, unit="frame", disable=not progress)
    for index, source_frame in enumerate(stream.iterate()):
        sample = source_frame.sample
        mono_inv = mono_cache.get(sample.name) if mono_cache is not None else None
        if mono_inv is None:
            mono_inv = estimator.predict(sample.rgb, name=estimator_frame_name(sample.name), depth=sample.depth_gt_m,
                                         instances=source_frame.instances)
            if mono_cache is not None:
                mono_cache[sample.name] = mono_inv
        result = run_frame(sample, mono_inv, protocol, sml)
        if predictions_dir is not None and not result.degenerate:
            arrays = {"ga_depth_m": result.ga_depth_m, "gt_depth_m": sample.depth_gt_m}
            if result.sml_depth_m is not None:
                arrays["sml_depth_m"] = result.sml_depth_m
            np.savez_compressed(Path(predictions_dir) / f"{index:06d}.npz", name=np.array(sample.name), **arrays)
        if index in figure_indices and not result.degenerate:
            figure_frames.append(FigureFrame(
                name=sample.name, rgb=sample.rgb, sparse_depth_m=np.where(sample.sparse_valid, sample.sparse_depth_m, 0),
                scaffolding=result.scaffold, ga_depth_m=result.ga_depth_m, gt_depth_m=sample.depth_gt_m,
                eval_valid=result.eval_valid, scales=result.scales, sml_depth_m=result.sml_depth_m,
                caption=f"{sample.name}\n{result.n_points} points",
            ))
        frames.append(dataclasses.replace(result, ga_depth_m=np.empty(0), sml_depth_m=None, scales=None,
                                          scaffold=np.empty(0), eval_valid=np.empty(0, bool)))
        bar.update()
    bar.close()
    return frames, figure_frames


def method_summaries(frames: list[FrameResult], with_sml: bool) -> dict[str, MetricsSummary]:
    """Per-image metrics averaged over the scored (non-degenerate) frames, for each method."""
    methods = ["GA only"] + (["GA+SML"] if with_sml else [])
    scored = [f for f in frames if not f.degenerate]
    return {m: average_metrics([f.metrics[m] for f in scored]) for m in methods}


def run_eval(config: EvalConfig, progress: bool = True) -> EvalResult:
    """Evaluate and write <out>/results.{md,csv,json}, <out>/frames.csv, <out>/figures/frames.png."""
    from eval.figures import pipeline_figure, save_figure
    from training.align import DepthRange

    protocol = config.protocol
    sparse = resolve_sparse(config.dataset, config.sparse, config.split)
    mono = MonoChoice.parse(config.mono, config.seed)
    depth_model = mono.depth_model(config.depth_model)
    stream = open_frames(config.dataset, sparse, config.split, config.max_frames, config.seed)
    device = resolve_device(config.device)
    sml = None
    if config.checkpoint is not None:
        sml = SmlRunner(config.checkpoint, DepthRange(protocol.min_pred_m, protocol.max_pred_m), device, config.norm)
    estimator = mono.build(device)
    out = Path(config.out)
    out.mkdir(parents=True, exist_ok=True)
    frames, figure_frames = evaluate_frames(
        stream, estimator, protocol, sml, progress=progress,
        figure_indices=_figure_indices(stream.length, config.figures),
        predictions_dir=out / "predictions" if config.save_predictions else None,
    )

    summaries = method_summaries(frames, sml is not None)
    methods = list(summaries)
    stand_in = bool(estimator.is_stand_in)
    setting = Setting(
        dataset=config.dataset.kind, points=sparse.points, sparsifier=sparse.sparsifier, depth_model=depth_model,
        sml_inputs=tuple(sml.inputs.channels) if sml else ("ga_depth", "scaffolding"),
        regress=("scale", "shift") if sml and sml.model.has_shift_head else ("scale",), with_sml=sml is not None,
    )
    notes = _notes(config, sparse, estimator, sml, frames, stream.notes, setting)
    table = _results_table(config, sparse, estimator, sml, summaries, setting, notes)
    paths = table.write(out, "results", config=_config_dict(config, sparse, mono, estimator, sml, device),
                        summaries={m: {"means": s.means, "n_images": s.n_images, "n_empty": s.n_empty,
                                       "n_scored": s.n_scored} for m, s in summaries.items()},
                        frames=[_frame_row(f) for f in frames])
    paths["frames"] = out / "frames.csv"
    write_text(paths["frames"], _frames_table(frames, methods).to_csv())
    if figure_frames:
        title = f"{config.dataset.kind} · {sparse.text} · mono {estimator.label}"
        if stand_in:
            title += f" [{STAND_IN_TAG}]"
        paths["figure"] = save_figure(pipeline_figure(figure_frames, title), out / "figures" / "frames.png")
    return EvalResult(table, summaries, frames, notes, paths, stand_in, sparse)


def _notes(config, sparse, estimator, sml, frames, source_notes, setting) -> list[str]:
    notes = []
    if estimator.is_stand_in:
        notes.append(f"{STAND_IN_TAG}: the monocular depth is {estimator.label}; these numbers measure the pipeline on "
                     "a simulated monocular map, not a monocular network, and are not comparable with the paper's.")
    else:
        notes.append(f"Monocular depth: {estimator.label}.")
    degenerate = [f for f in frames if f.degenerate]
    notes.append(f"{len(frames) - len(degenerate)} of {len(frames)} frames scored; GA only and GA+SML are averaged over "
                 "the same frames and the same pixels (per image, then over images).")
    if degenerate:
        kinds = {}
        for f in degenerate:
            kinds[f.ga_status] = kinds.get(f.ga_status, 0) + 1
        shown = ", ".join(f.name for f in degenerate[:5]) + (f" (+{len(degenerate) - 5} more)" if len(degenerate) > 5 else "")
        notes.append(f"{len(degenerate)} degenerate frame(s) left out of both methods (GA could not be fitted: "
                     f"{', '.join(f'{k.lower()} {v}' for k, v in kinds.items())}): {shown}.")
    collinear = sum(1 for f in frames if not f.degenerate and f.scaffold_status != "OK")
    if collinear:
        notes.append(f"{collinear} scored frame(s) had a degenerate scaffolding (collinear points: all ones).")
    points = [f.n_points for f in frames]
    if points:
        notes.append(f"Sparse points in the valid range per frame: mean {np.mean(points):.1f}, min {min(points)}, max {max(points)}.")
    if sml is not None:
        notes.append(f"SML: {sml.label}; input channels {', '.join(sml.inputs.channels)}; normalisation statistics from "
                     f"the {sml.stats_source}.")
        if sml.trained_with.get("mono_is_stand_in"):
            notes.append(f"{STAND_IN_TAG}: the SML was trained on a simulated stand-in monocular depth.")
    else:
        notes.append("No SML checkpoint (--checkpoint none): GA only.")
    if not _has_reference(setting):
        notes.append("Paper rows: none shown — " + _why_no_reference(config, sparse, setting))
    notes.extend(source_notes)
    return notes


def _has_reference(setting: Setting) -> bool:
    return bool(matching_rows(setting))


def _why_no_reference(config, sparse, setting) -> str:
    if setting.depth_model is None:
        if config.mono.startswith("simulated"):
            return "the monocular depth is a simulated stand-in."
        return "the monocular model is not declared (--depth-model, e.g. dpt_hybrid)."
    if config.dataset.kind == "visynth":
        return "the paper has no numbers on visynth data."
    return (f"the paper reports no row for {config.dataset.kind} with {sparse.points} points ({sparse.sparsifier}) "
            f"and {setting.depth_model}.")


def _ours_setting(config, sparse, estimator) -> str:
    parts = [f"{config.dataset.kind} {config.split or ('test' if config.dataset.kind in ('void', 'nyuv2') else 'all')}",
             f"protocol {config.protocol.name}", f"sparse {sparse.text}"]
    parts.append(f"mono {estimator.label}" + (f" [{STAND_IN_TAG}]" if estimator.is_stand_in else ""))
    return "; ".join(parts)


def _results_table(config, sparse, estimator, sml, summaries, setting, notes) -> Table:
    columns = [Column("source", "source"), Column("method", "method"), Column("trained_on", "SML trained on"),
               Column("setting", "setting"), Column("images", "images")] + metric_columns()
    title = f"Evaluation: {config.dataset} (protocol {config.protocol.name}, sparse {sparse.text})"
    if estimator.is_stand_in:
        title += f" [{STAND_IN_TAG} monocular depth]"
    table = Table(title, columns, notes=notes)
    ours_setting = _ours_setting(config, sparse, estimator)
    for method, summary in summaries.items():
        table.add(source="ours", method=method, trained_on=sml.label if method == "GA+SML" else "",
                  setting=ours_setting, images=summary.n_scored, **summary.means)
    for row in matching_rows(setting):
        table.add(source=row.source(), method=row.method, trained_on=row.training_set, setting=row.setting(),
                  images=row.samples, **row.metrics)
    return table


def _frames_table(frames: list[FrameResult], methods: list[str]) -> Table:
    columns = [Column("name", "name"), Column("points", "points"), Column("coverage", "coverage"),
               Column("clark_evans", "Clark-Evans"), Column("ga_status", "GA status"), Column("scaffold_status", "scaffold status"),
               Column("scored", "scored")]
    for method in methods:
        prefix = "ga" if method == "GA only" else "sml"
        columns += [Column(f"{prefix}_{k}", f"{method} {k}") for k in METRIC_KEYS]
    table = Table("per-frame metrics", columns)
    for f in frames:
        table.add(**_frame_row(f))
    return table


def _frame_row(f: FrameResult) -> dict:
    row = {"name": f.name, "points": f.n_points, "coverage": f.coverage, "clark_evans": f.clark_evans, "ga_status": f.ga_status,
           "scaffold_status": f.scaffold_status, "scored": not f.degenerate}
    for method, values in f.metrics.items():
        prefix = "ga" if method == "GA only" else "sml"
        row.update({f"{prefix}_{k}": v for k, v in values.items()})
    return row


def _config_dict(config, sparse, mono, estimator, sml, device) -> dict:
    p = config.protocol
    return {
        "dataset": str(config.dataset), "split": config.split, "protocol": dataclasses.asdict(p),
        "sparse": dataclasses.asdict(sparse), "mono": {"choice": mono.text, "label": estimator.label,
                                                       "stand_in": bool(estimator.is_stand_in)},
        "depth_model": mono.depth_model(config.depth_model), "checkpoint": str(config.checkpoint) if config.checkpoint else None,
        "sml": None if sml is None else {"inputs": list(sml.inputs.channels), "stats": sml.stats.to_dict(),
                                          "stats_source": sml.stats_source, "trained_with": sml.trained_with},
        "max_frames": config.max_frames, "seed": config.seed, "device": device,
    }


def eval_config_from_args(args) -> EvalConfig:
    """argparse Namespace of `visynth eval` -> EvalConfig (every argument checked, errors as InputError)."""
    from training.data import NormStats

    protocol = get_protocol(args.protocol)
    dataset = DatasetArg.parse(args.dataset)
    checkpoint = None if str(args.checkpoint).lower() == "none" else Path(args.checkpoint).expanduser()
    return EvalConfig(
        dataset=dataset, protocol=protocol, out=Path(args.out), checkpoint=checkpoint, sparse=args.sparse,
        mono=args.mono, depth_model=args.depth_model, split=args.split, max_frames=args.max_frames,
        figures=args.figures, device=args.device, seed=args.seed,
        norm=NormStats.parse(args.norm) if args.norm else None, save_predictions=args.save_predictions,
    )

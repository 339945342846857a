"""Frame sources: every dataset's frames with their sparse depth, for training, inference, evaluation and studies.

One ``SourceConfig`` names where frames come from; ``open_source`` turns it into a ``FrameSource`` (len() and
iteration over ``SourceFrame`` objects). Training's precompute, `visynth eval` and the studies all read frames
here, so the same recipe and seed give the same sparse points everywhere.

    visynth    sequences written by visynth: a folder of sequences, or a dataset built by `visynth dataset build`
               (DIR/<split>/<scene>/<seq>/); every folder holding a complete meta.json is a sequence. ``sparse``
               names a stored sparse set (sequence/sparse/<name>/) or is a recipe PATTERN:POINTS[:SOURCE].
    tartanair  TartanAir (training.datasets.tartanair); ``sparse`` is a recipe PATTERN:POINTS[:SOURCE], e.g.
               vins:150:gt (the paper's VINS-Mono-tracker proxy).
    void       the VOID release's list files (training.datasets.void); its own sparse depth at ``density``, or a
               recipe.
    nyuv2      nyu_depth_v2_labeled.mat + splits.mat (training.datasets.nyuv2); ``sparse`` is a protocol
               uniform:N | harris_kmeans:N, drawn per frame.

Sparse depth made here (``with_sparse``): a sim.sparse recipe (a SparsifySpec) runs along each sequence with the
seed ``stream(seed, "sparse", sequence key)``; a per-frame protocol (training.datasets.sparse_protocols) draws with
``stream(seed, "sparse", protocol name, frame name)``. Nothing else seeds sparse points.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from visynth.base.errors import InputError
from visynth.base.registry import Registry
from visynth.base.seeding import stream
from visynth.sim.dataset.manifest import MANIFEST, load_manifest
from visynth.sim.formats.depth import check_depth_finite
from visynth.sim.frames import tartanair_to_cv_pose
from visynth.sim.sequence.layout import depth_path
from visynth.sim.sequence.meta import read_meta
from visynth.sim.sequence.reader import load_sequence
from visynth.sim.sparse.sparsify import SAMPLED_PATTERNS, SparsifySpec, is_recipe, iter_sparsify
from visynth.sim.sparse.spec import DEFAULT_POINTS, VOID_DENSITIES
from visynth.sim.sparse.store import read_sparse
from visynth.training.datasets import DepthSample
from visynth.training.datasets.nyuv2 import NyuV2Dataset
from visynth.training.datasets.sparse_protocols import parse_sparse_protocol
from visynth.training.datasets.tartanair import TartanAirDataset
from visynth.training.datasets.void import VoidDataset, read_intrinsics, read_pose
from visynth.training.mono.coherent import FrameView


@dataclass(frozen=True)
class DatasetKind:
    """One dataset layout: how its frames are read (``groups``: ``frame_groups``' arguments -> FrameGroups) and
    whether it ships train / test splits (then a split must be named, and ``default_split`` picks one)."""

    groups: Callable[..., list["FrameGroup"]]
    splits: bool = False


# The frame sources, one per dataset layout: ``--dataset KIND:PATH``, a source config's ``kind`` and
# ``frame_groups`` all resolve a kind here, with the registry's one unknown-name message. Filled below, after
# the readers (``_visynth_groups`` ...).
DATASET_KINDS: Registry[DatasetKind] = Registry("dataset kind")


@dataclass(frozen=True)
class DatasetArg:
    """``--dataset KIND:PATH``: which frame source reads the data, and where it lies (checked to exist)."""

    kind: str
    path: Path

    @classmethod
    def parse(cls, text: str) -> "DatasetArg":
        kind, sep, path = str(text).partition(":")
        DATASET_KINDS.check(kind, f"--dataset {text!r}")
        if not sep or not path:
            raise InputError(f"--dataset {text!r}: expected KIND:PATH, e.g. void:/data/void_release")
        resolved = Path(path).expanduser()
        if not resolved.exists():
            raise InputError(f"--dataset {text!r}: {resolved} does not exist")
        return cls(kind, resolved.resolve())

    def __str__(self) -> str:
        return f"{self.kind}:{self.path}"


@dataclass(frozen=True)
class SourceConfig:
    """Where one split's frames come from (see the module docstring for each kind). A subclass that reads ground
    truth only (train-mono's ``MonoSource``) sets ``reads_sparse`` False: it takes no ``sparse``."""

    reads_sparse: ClassVar[bool] = True

    kind: str
    root: str
    split: str | None = None  # visynth: DIR/<split>/ of a built dataset; void / nyuv2: train | test
    sparse: str | None = None
    density: int = DEFAULT_POINTS  # void: the release's own points at this density
    splits_file: str | None = None  # nyuv2: default splits.mat beside the .mat
    sequences: tuple[str, ...] | None = None  # tartanair: sequence names relative to the root
    max_frames: int | None = None  # keep only the first N frames (quick runs)

    def __post_init__(self) -> None:
        DATASET_KINDS.check(self.kind, "data source")
        if not isinstance(self.root, str) or not self.root:
            raise InputError(f"data source {self.kind}: 'root' must name a folder or file, got {self.root!r}")
        if self.sequences is not None:
            object.__setattr__(self, "sequences", tuple(str(s) for s in self.sequences))
        if self.max_frames is not None and (not isinstance(self.max_frames, int) or self.max_frames < 1):
            raise InputError(f"data source {self.kind}: max_frames must be a positive integer, got {self.max_frames!r}")
        if self.kind == "void" and self.density not in VOID_DENSITIES:
            raise InputError(
                f"data source void ({self.root}): density must be one of {list(VOID_DENSITIES)}, got {self.density!r}"
            )
        if DATASET_KINDS.get(self.kind).splits and self.split is None:
            raise InputError(f"data source {self.kind} ({self.root}): 'split' is required (train or test)")
        if not self.reads_sparse:
            if self.sparse is not None:
                raise InputError(
                    f"data source {self.kind} ({self.root}): 'sparse' is not read here (only RGB and ground truth)"
                )
            return
        needs_sparse = {
            "visynth": "a stored sparse set name (e.g. uniform_50_gt) or a recipe PATTERN:POINTS[:SOURCE]",
            "tartanair": "a sim.sparse recipe PATTERN:POINTS[:SOURCE], e.g. vins:150:gt",
            "nyuv2": "a protocol uniform:N or harris_kmeans:N",
        }
        if self.kind in needs_sparse and not self.sparse:
            raise InputError(f"data source {self.kind} ({self.root}): 'sparse' is required: {needs_sparse[self.kind]}")
        if self.kind == "tartanair" and not is_recipe(self.sparse):
            raise InputError(
                f"data source tartanair ({self.root}): sparse {self.sparse!r} is not a recipe; "
                f"expected {needs_sparse['tartanair']}"
            )
        if self.kind == "void" and self.sparse and not is_recipe(self.sparse):
            raise InputError(
                f"data source void ({self.root}): sparse {self.sparse!r}: VOID ships its own sparse "
                "depth (choose it with 'density'); 'sparse' may only be a recipe "
                "PATTERN:POINTS[:SOURCE]"
            )

    def resolved(self) -> "SourceConfig":
        """The same source with absolute paths (relative ones are taken from the working directory)."""
        splits_file = str(Path(self.splits_file).expanduser().resolve()) if self.splits_file else None
        return dataclasses.replace(self, root=str(Path(self.root).expanduser().resolve()), splits_file=splits_file)

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["sequences"] = list(self.sequences) if self.sequences is not None else None
        return d

    def groups(self, notes: list[str] | None = None) -> list["FrameGroup"]:
        """The source's frames with ground truth, grouped by sequence (``frame_groups``); visynth frames carry
        the stored sparse set ``sparse`` names, VOID frames the release's points at ``density``."""
        stored = self.sparse if self.kind == "visynth" and not is_recipe(self.sparse) else None
        return frame_groups(
            self.kind,
            self.root,
            self.split,
            stored=stored,
            density=self.density,
            splits_file=self.splits_file,
            sequences=self.sequences,
            notes=notes,
        )


@dataclass(frozen=True)
class SourceFrame:
    sample: DepthSample
    instances: np.ndarray | None = None  # instance ids (visynth only; the simulated estimator uses them)
    time_s: float | None = None  # the frame's time on the sequence clock (visynth only; temporal metrics use it)
    # The VIO's estimate of T_world_cam at this frame (visynth, a stored sparse set made by a VIO: its
    # vio/<name>/trajectory.tum); NaN where the VIO gave none for this frame; None: no VIO trajectory.
    vio_pose: np.ndarray | None = None

    @property
    def mono_name(self) -> str:
        return mono_name(self.sample.name)

    def mono_inverse_depth(self, estimator) -> np.ndarray:
        """This frame through a training.mono estimator (the stand-in also gets the ground truth and the ids, and,
        on a sequence with poses, the frame's view: its errors are then anchored to the world)."""
        extra = {}
        if getattr(estimator, "wants_view", False) and self.sample.pose is not None:
            sequence, _, index = self.sample.name.rpartition("/")
            if sequence and index.isdigit():
                time_s = self.time_s if self.time_s is not None else float(index)
                extra["view"] = FrameView(sequence, time_s, self.sample.pose, self.sample.K)
        return estimator.predict(
            self.sample.rgb, name=self.mono_name, depth=self.sample.depth_gt_m, instances=self.instances, **extra
        )


@dataclass(frozen=True)
class FrameSource:
    """Frames in order: len() and iteration over SourceFrame objects; ``notes`` tells what was skipped."""

    length: int
    iterate: Callable[[], Iterator[SourceFrame]]
    notes: list[str] = field(default_factory=list)

    def __len__(self) -> int:
        return self.length

    def __iter__(self) -> Iterator[SourceFrame]:
        return itertools.islice(self.iterate(), self.length)

    @classmethod
    def held(cls, frames: Iterable[SourceFrame], notes: list[str]) -> "FrameSource":
        """The frames read once and held in memory, for several passes over the same set."""
        frames = list(frames)
        return cls(len(frames), lambda: iter(frames), list(notes))


@dataclass(frozen=True)
class FrameGroup:
    """Frames that form one sequence (trackers run along it); ``poses`` (N, 4, 4) T_world_cam or None.

    ``every`` > 1 or ``first`` > 0 (a built dataset's ``keep_every``, VOID-like, and ``skip_frames``, the VIO's
    warm-up): ``frames`` and ``length`` are every k-th frame of the sequence from frame ``first`` on, the ones
    trained and evaluated on, while ``poses`` and ``all_frames`` hold every frame, so
    a tracker and the VIO still run on all of them."""

    key: str
    K: np.ndarray
    length: int
    frames: Callable[[], Iterator[SourceFrame]]  # with ground truth; sparse depth, if any, is the dataset's own
    poses: np.ndarray | None = None
    is_sequence: bool = True
    sequence: Any = None  # the visynth Sequence, for sparse sources that read its other streams (vio: the IMU)
    every: int = 1
    all_frames: Callable[[], Iterator[SourceFrame]] | None = None  # every frame (None: ``frames``)
    first: int = 0  # the first kept frame (a built dataset's ``skip_frames``)


# ------------------------------------------------------------------------------------------- visynth sequences


def find_visynth_sequences(root: str | Path, split: str | None = None, notes: list[str] | None = None) -> list[Path]:
    """Complete visynth sequences under root (or root/<split>): every folder with a complete meta.json.
    Incomplete ones are skipped, with a line in ``notes``."""
    base = Path(root) / split if split else Path(root)
    if not base.is_dir():
        what = f"split folder {split!r} of a built dataset" if split else "folder of visynth sequences"
        raise InputError(f"{base}: not found (expected the {what})")
    found = []
    for meta_path in sorted(base.rglob("meta.json")):
        meta = read_meta(meta_path.parent)
        if not isinstance(meta, dict) or "intrinsics" not in meta:
            continue  # some other tool's meta.json
        if meta.get("status") != "complete":
            if notes is not None:
                notes.append(f"skipped incomplete sequence {meta_path.parent} (status {meta.get('status')!r})")
            continue
        found.append(meta_path.parent)
    if not found:
        raise InputError(f"{base}: no complete visynth sequence (no folder with a complete meta.json)")
    return found


def stored_sparse_sets(sequence: str | Path) -> list[str]:
    """The names of a sequence's stored sparse sets (sequence/sparse/<name>/)."""
    folder = Path(sequence) / "sparse"
    if not folder.is_dir():
        return []
    return sorted(p.name for p in folder.glob("*") if p.is_dir() and not p.name.startswith("."))


def vio_trajectory(seq, sparse_name: str | None) -> np.ndarray | None:
    """The VIO's T_world_cam per frame of ``seq`` (N, 4, 4; NaN where it has no pose at the frame's time) when the
    stored sparse set ``sparse_name`` came from a VIO run (``vio/<sparse_name>/trajectory.tum``, which the
    ``vio`` depth source writes beside its points); None otherwise."""
    from visynth.sim.formats.tum import read_tum

    if sparse_name is None:
        return None
    path = Path(seq.root) / "vio" / sparse_name / "trajectory.tum"
    if not path.is_file():
        return None
    times, poses = read_tum(path)
    out = np.full((len(seq.times), 4, 4), np.nan)
    # the VIO writes a pose at every frame time it tracked (the camera clock): match each frame's time exactly
    at = np.clip(np.searchsorted(times, seq.times), 0, len(times) - 1)
    for i, (k, t) in enumerate(zip(at, seq.times)):
        near = min((j for j in (k - 1, k) if 0 <= j < len(times)), key=lambda j: abs(times[j] - t))
        if abs(times[near] - t) <= 1e-6 * max(1.0, abs(t)):
            out[i] = poses[near]
    return out


def _visynth_frame(seq, rel: str, i: int, sparse_name: str | None, vio=None) -> SourceFrame:
    frame = seq[i]
    depth_file = depth_path(seq.root, i)
    depth = np.asarray(frame.depth)
    if depth.dtype.kind != "f" or depth.shape != frame.rgb.shape[:2]:
        raise InputError(
            f"{depth_file}: expected float metres of shape {frame.rgb.shape[:2]}, got {depth.dtype} {depth.shape}"
        )
    depth = check_depth_finite(depth.astype(np.float32, copy=False), str(depth_file))
    sparse = valid = None
    if sparse_name is not None:
        sparse, valid = read_sparse(seq.root, sparse_name, i)
        if sparse.shape != depth.shape or valid.shape != depth.shape:
            raise InputError(
                f"{seq.root / 'sparse' / sparse_name}: frame {i:06d} is "
                f"{sparse.shape[1]}x{sparse.shape[0]} (validity {valid.shape[1]}x{valid.shape[0]}), "
                f"the image is {depth.shape[1]}x{depth.shape[0]}"
            )
    instances = frame.instance if frame.instance is not None and frame.instance.shape == depth.shape else None
    sample = DepthSample(
        name=frame_name(rel, i),
        rgb=frame.rgb,
        depth_gt_m=depth,
        K=np.asarray(seq.K, np.float64),
        sparse_depth_m=sparse,
        sparse_valid=valid,
        pose=np.asarray(frame.T_world_cam, np.float64),
    )
    return SourceFrame(sample, instances, float(frame.t), None if vio is None else vio[i])


def mono_name(frame_name: str) -> str:
    """The name the monocular estimator gets: '/' -> '_', so precomputed maps sit in one flat folder."""
    return frame_name.replace("/", "_")


def frame_name(sequence_key: str, index: int) -> str:
    """A visynth frame's name: its sequence's key (``sequence_key``) and its index."""
    return f"{sequence_key}/{index:06d}"


def dataset_root(folder: Path) -> Path | None:
    """The built dataset (the folder with manifest.json) that holds the sequence ``folder`` (or is ``folder``), if
    any."""
    return next((base for base in (Path(folder), *Path(folder).parents) if (base / MANIFEST).is_file()), None)


def sequence_key(folder: Path, root: Path) -> str:
    """A sequence's name in frame names and sparse seeds: its path below the built dataset that holds it (the
    folder with manifest.json), else below ``root``. So DIR with ``split: train`` and DIR/train name, and
    seed, a sequence alike."""
    base = dataset_root(folder)
    if base is not None:
        return Path(folder).relative_to(base).as_posix()
    return Path(folder).relative_to(root).as_posix() if Path(folder) != Path(root) else Path(folder).name


@dataclass(frozen=True)
class KeptFrames:
    """The frames of a built dataset's sequences that training and evaluation read: every ``every``-th from
    frame ``first`` on (its config's ``keep_every`` and ``skip_frames``). Trackers and the VIO see them all."""

    every: int = 1
    first: int = 0

    def indices(self, length: int) -> range:
        return range(self.first, length, self.every)


def kept_frames(folder: Path) -> KeptFrames:
    """The kept frames of the built dataset holding (or at) ``folder``; every frame outside a dataset."""
    base = dataset_root(folder)
    if base is None:
        return KeptFrames()
    config = load_manifest(base).config
    return KeptFrames(int(config.get("keep_every", 1)), int(config.get("skip_frames", 0)))


def keep_every(folder: Path) -> int:
    """Every how many frames the built dataset holding ``folder`` keeps (its config's ``keep_every``)."""
    return kept_frames(folder).every


def _visynth_groups(root: Path, split: str | None, *, stored: str | None, notes: list[str], **_) -> list[FrameGroup]:
    sparse_name = stored
    groups, kept_by_dataset = [], {}
    for folder in find_visynth_sequences(root, split, notes):
        seq = load_sequence(folder)
        base = dataset_root(seq.root)
        if base not in kept_by_dataset:  # (one manifest read per dataset)
            kept_by_dataset[base] = kept_frames(seq.root)
        keep = kept_by_dataset[base]
        if sparse_name is not None and sparse_name not in stored_sparse_sets(seq.root):
            present = stored_sparse_sets(seq.root)
            raise InputError(
                f"{seq.root}: no sparse set {sparse_name!r} (has {', '.join(present) or 'none'}; make one "
                "with `visynth sparsify` or `visynth generate --sparse`, or give a recipe PATTERN:POINTS)"
            )
        rel = sequence_key(seq.root, root)
        vio = vio_trajectory(seq, sparse_name)

        def frames(seq=seq, rel=rel, keep=keep, vio=vio):
            return (_visynth_frame(seq, rel, i, sparse_name, vio) for i in keep.indices(len(seq)))

        def all_frames(seq=seq, rel=rel, vio=vio):
            return (_visynth_frame(seq, rel, i, sparse_name, vio) for i in range(len(seq)))

        K = np.asarray(seq.K, np.float64)
        groups.append(
            FrameGroup(
                rel,
                K,
                len(keep.indices(len(seq))),
                frames,
                np.asarray(seq.poses),
                True,
                seq,
                keep.every,
                all_frames,
                keep.first,
            )
        )
    return groups


# ------------------------------------------------------------------------------------------- groups per dataset


def _tartanair_groups(root: Path, split: str | None, *, sequences: tuple[str, ...] | None, **_) -> list[FrameGroup]:
    data = TartanAirDataset(root, sequences)
    groups, start = [], 0
    for sequence in data.sequences:

        def frames(start=start, n=len(sequence)):
            return (SourceFrame(data[start + i]) for i in range(n))

        poses = tartanair_to_cv_pose(sequence.poses_ned)
        groups.append(FrameGroup(sequence.name, data.K, len(sequence), frames, poses))
        start += len(sequence)
    return groups


def _void_groups(root: Path, split: str | None, *, density: int, **_) -> list[FrameGroup]:
    data = VoidDataset(root, density, split)
    keys = [f.name.rsplit("/", 1)[0] for f in data.frames]
    groups = []
    for key, members in itertools.groupby(range(len(keys)), key=lambda i: keys[i]):
        members = list(members)
        files = [data.frames[i] for i in members]
        poses = (
            np.stack([read_pose(f.absolute_pose) for f in files])
            if all(f.absolute_pose is not None for f in files)
            else None
        )

        def frames(members=members):
            return (SourceFrame(data[i]) for i in members)

        groups.append(FrameGroup(key, read_intrinsics(files[0].intrinsics), len(members), frames, poses))
    return groups


def _nyuv2_groups(root: Path, split: str | None, *, splits_file: str | None, **_) -> list[FrameGroup]:
    data = NyuV2Dataset(root, split, splits_file)
    return [
        FrameGroup(
            "nyuv2",
            data[0].K if len(data) else np.eye(3),
            len(data),
            lambda: (SourceFrame(data[i]) for i in range(len(data))),
            None,
            is_sequence=False,
        )
    ]


for _name, _kind in {
    "void": DatasetKind(_void_groups, splits=True),
    "nyuv2": DatasetKind(_nyuv2_groups, splits=True),
    "tartanair": DatasetKind(_tartanair_groups),
    "visynth": DatasetKind(_visynth_groups),
}.items():
    DATASET_KINDS.register(_name, _kind)


def frame_groups(
    kind: str,
    root: str | Path,
    split: str | None = None,
    *,
    stored: str | None = None,
    density: int = DEFAULT_POINTS,
    splits_file: str | None = None,
    sequences: tuple[str, ...] | None = None,
    notes: list[str] | None = None,
) -> list[FrameGroup]:
    """A dataset's frames with ground truth, grouped by sequence (the reader ``DATASET_KINDS`` holds for
    ``kind``). visynth frames carry the points of the stored set ``stored`` (if given); VOID frames carry the
    release's own points at ``density``."""
    reader = DATASET_KINDS.get(kind).groups
    notes = [] if notes is None else notes
    root = Path(root).expanduser().resolve()
    return reader(
        root, split, stored=stored, density=density, splits_file=splits_file, sequences=sequences, notes=notes
    )


# ------------------------------------------------------------------------------------------- sparse depth


def sparse_spec(text: str, kind: str):
    """A source's ``sparse`` text -> what ``with_sparse`` draws: a SparsifySpec (a recipe) or a SparseProtocol
    (nyuv2); None when the frames carry their own points (a stored set, VOID's release)."""
    if kind == "nyuv2":
        return parse_sparse_protocol(text)
    if not is_recipe(text):
        return None

    return SparsifySpec.parse(text, where="sparse")


def sequence_seed(seed: int, key: str) -> int:
    """The seed a recipe runs with along the sequence ``key``: a sequence always gets the same points."""
    return int(stream(seed, "sparse", key).integers(2**31 - 1))


def with_sparse(
    groups: list[FrameGroup], spec, seed: int, max_frames: int | None = None, notes: list[str] | None = None
) -> FrameSource:
    """The groups' frames with sparse depth drawn by ``spec``: a sim.sparse recipe (SparsifySpec) run along each
    group, or a per-frame protocol (a SparseProtocol); ``spec`` None keeps the frames' own points."""

    total = sum(g.length for g in groups)
    length = min(total, max_frames) if max_frames else total
    recipe = isinstance(spec, SparsifySpec)
    if recipe and spec.pattern not in SAMPLED_PATTERNS and not all(g.is_sequence for g in groups):
        raise InputError(
            f"sparse pattern {spec.pattern!r} tracks points along a sequence; this dataset's frames are "
            f"single images (use a sampled pattern: {', '.join(SAMPLED_PATTERNS)})"
        )

    def with_points(frame: SourceFrame, depth_m, valid, requested) -> SourceFrame:
        sample = dataclasses.replace(
            frame.sample,
            sparse_depth_m=depth_m.astype(np.float32),
            sparse_valid=valid.astype(bool),
            sparse_requested=requested,
        )
        return dataclasses.replace(frame, sample=sample)

    def iterate():
        emitted = 0
        for group in groups:
            if emitted >= length:
                return
            count = min(group.length, length - emitted)
            frames = itertools.islice(group.frames(), count)
            emitted += count
            if spec is None:
                yield from frames
            elif not recipe:
                for frame in frames:
                    s = frame.sample
                    drawn = spec.sample(s.rgb, s.depth_gt_m, stream(seed, "sparse", spec.name, s.name))
                    yield with_points(frame, drawn.depth_m, drawn.valid, drawn.requested)
            else:
                group_spec = dataclasses.replace(spec, seed=sequence_seed(seed, group.key))
                # A tracker runs along every frame of the sequence; only the kept ones (every group.every-th from
                # group.first on) are emitted.
                every, first = group.every, group.first
                run = first + (count - 1) * every + 1
                frames = itertools.islice((group.all_frames or group.frames)(), run)
                tracked = group.poses is not None and spec.pattern not in SAMPLED_PATTERNS
                poses = group.poses[:run] if tracked else None
                # Three views of one lazy stream (each file is read once): images, depths, and the frames themselves.
                for_rgb, for_depth, for_frame = itertools.tee(frames, 3)
                sparse = iter_sparsify(
                    (f.sample.rgb for f in for_rgb),
                    (f.sample.depth_gt_m for f in for_depth),
                    group.K,
                    poses,
                    group_spec,
                    sequence=group.sequence,
                )
                for i, (frame, drawn) in enumerate(zip(for_frame, sparse)):
                    if i >= first and (i - first) % every == 0:
                        yield with_points(frame, drawn.depth, drawn.valid, drawn.requested)

    return FrameSource(length, iterate, notes if notes is not None else [])


def open_source(config: SourceConfig, seed: int = 0) -> FrameSource:
    """Every frame of ``config`` with its sparse depth (see the module docstring)."""
    notes: list[str] = []
    config = config.resolved()
    groups = config.groups(notes)
    source = with_sparse(
        groups, sparse_spec(config.sparse, config.kind) if config.sparse else None, seed, config.max_frames, notes
    )
    if len(source) == 0:
        raise InputError(f"{config.root}: the {config.kind} source has no frames")
    return source


# ------------------------------------------------------------------------------------------- --dataset and --sparse


def default_split(kind: str, purpose: str) -> str | None:
    """The split a dataset kind is read with when none is given: VOID and NYUv2 ship a train and a test split
    (training reads ``train``, evaluation ``test``); visynth and TartanAir are read whole."""
    if purpose not in ("train", "test"):
        raise ValueError(f"purpose must be train or test, got {purpose!r}")
    return purpose if DATASET_KINDS.get(kind).splits else None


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
    """Interpret ``--sparse`` for a dataset kind, as `visynth eval`, the studies and a transfer study's training read
    it:

        void       150 | 500 | 1500: the release's own points (XIVO) at that density (default 150)
        nyuv2      uniform:N | harris_kmeans:N, drawn from the ground truth per frame (required)
        tartanair  a sim.sparse recipe PATTERN:POINTS[:SOURCE], run along each sequence, e.g. vins:150 (required)
        visynth    NAME of a stored sparse set (sequence/sparse/NAME/; the default when every sequence has the
                   same single set), or a recipe PATTERN:POINTS[:SOURCE] computed in memory
    """
    kind = dataset.kind
    if kind == "void":
        value = "150" if text is None else str(text)
        if not value.isdigit() or int(value) not in VOID_DENSITIES:
            raise InputError(
                f"--sparse {value!r}: VOID ships its own sparse depth; choose its density, one of "
                f"{', '.join(map(str, VOID_DENSITIES))}"
            )
        return SparseChoice(value, "release", int(value), "void", int(value))
    if kind == "nyuv2":
        if text is None:
            raise InputError(
                "--sparse is required for nyuv2 (it has no sparse depth): uniform:N or harris_kmeans:N, "
                "e.g. uniform:500 (NLSPN) or harris_kmeans:1500 (KBNet)"
            )
        protocol = parse_sparse_protocol(text)
        return SparseChoice(str(text), "protocol", int(protocol.n_points), "unstated")
    if text is not None and ":" in str(text):
        return _recipe(str(text), "recipe")
    if kind == "tartanair":
        raise InputError(
            f"--sparse {text!r}: TartanAir has no sparse depth; give a recipe PATTERN:POINTS[:SOURCE], e.g. vins:150"
            if text is not None
            else (
                "--sparse is required for tartanair: a recipe PATTERN:POINTS[:SOURCE], "
                "e.g. vins:150 (the paper's proxy)"
            )
        )
    # visynth: a stored set
    sequences = find_visynth_sequences(dataset.path, split)
    sets = [set(stored_sparse_sets(seq)) for seq in sequences]
    if text is None:
        common = set.intersection(*sets) if sets else set()
        if len(common) != 1 or any(len(s) != 1 for s in sets):
            listed = sorted(set.union(*sets)) if sets else []
            raise InputError(
                f"{dataset.path}: choose the sparse depth with --sparse NAME (stored sets: "
                f"{', '.join(listed) or 'none'}) or a recipe PATTERN:POINTS[:SOURCE], e.g. vins:150"
            )
        text = common.pop()
    for seq, names in zip(sequences, sets):
        if text not in names:
            raise InputError(
                f"{seq}: no stored sparse set {text!r} (has {', '.join(sorted(names)) or 'none'}); make it "
                "with `visynth sparsify` or use a recipe PATTERN:POINTS[:SOURCE]"
            )
    return _stored_choice(sequences[0], str(text))


def _recipe(text: str, kind: str) -> SparseChoice:

    spec = SparsifySpec.parse(text)  # validates the pattern, count and source
    return SparseChoice(text, kind, spec.points, spec.pattern)


def _stored_choice(sequence: Path, name: str) -> SparseChoice:
    settings = sequence / "sparse" / name / "settings.json"
    spec = json.loads(settings.read_text()).get("spec", {}) if settings.is_file() else {}
    return SparseChoice(name, "stored", spec.get("points"), spec.get("pattern", name))


def dataset_source(
    dataset: DatasetArg, sparse: SparseChoice, split: str | None, max_frames: int | None = None
) -> SourceConfig:
    """The SourceConfig that reads ``dataset``'s ``split`` with the sparse depth ``resolve_sparse`` chose."""
    return SourceConfig(
        kind=dataset.kind,
        root=str(dataset.path),
        split=split,
        sparse=None if sparse.kind == "release" else sparse.text,
        density=sparse.density,
        max_frames=max_frames,
    )


class SceneGroups:
    """The scenes.assets.InstanceGroups (kinds and whole objects per instance id) of a visynth dataset's frames, from
    each sequence's scene.json, read once per sequence (the error budget and bench/stand_in.py)."""

    def __init__(self, dataset: str | Path) -> None:
        self.base = dataset_root(Path(dataset)) or Path(dataset)  # frame names are sequence keys below it
        self._groups: dict = {}

    def of(self, frame_name: str):
        from visynth.scenes.assets import InstanceGroups
        from visynth.scenes.io import load_scene

        key = frame_name.rpartition("/")[0]
        if key not in self._groups:
            self._groups[key] = InstanceGroups.of(load_scene(self.base / key / "scene.json"))
        return self._groups[key]


def held_frames(
    dataset: DatasetArg, sparse: SparseChoice, split: str | None, max_frames: int | None, seed: int
) -> FrameSource:
    """``open_frames``' frames read once and held in memory, with its notes: for several passes over one set."""
    stream = open_frames(dataset, sparse, split, max_frames, seed)
    return FrameSource.held(stream, stream.notes)


def open_frames(
    dataset: DatasetArg, sparse: SparseChoice, split: str | None, max_frames: int | None, seed: int
) -> FrameSource:
    """Every frame of a ``--dataset`` with the sparse depth ``resolve_sparse`` chose (the test split by default)."""
    return open_source(dataset_source(dataset, sparse, split or default_split(dataset.kind, "test"), max_frames), seed)

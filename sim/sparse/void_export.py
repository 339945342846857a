"""Sequences plus one of their sparse sets in the VOID release layout (docs/design.md §5), as KBNet's
``setup_dataset_void.py`` and VI-Depth's loader read it:

    <out>/void_<N>/data/<seq>/image/<ts>.png          RGB
    <out>/void_<N>/data/<seq>/sparse_depth/<ts>.png   16-bit, metres x 256
    <out>/void_<N>/data/<seq>/validity_map/<ts>.png   16-bit, {0, 256}
    <out>/void_<N>/data/<seq>/ground_truth/<ts>.png   16-bit, metres x 256 (0 beyond 255.99 m)
    <out>/void_<N>/data/<seq>/absolute_pose/<ts>.txt  4x4 camera-to-world (OpenCV camera, z-up world)
    <out>/void_<N>/data/<seq>/K.txt                   3x3 intrinsics
    <out>/void_<N>/{train,test}_{image,sparse_depth,validity_map,ground_truth,intrinsics,absolute_pose}.txt
    <out>/void_<N>/visynth_export.json                per sequence: split, frames listed, frames left out

List files hold paths relative to ``<out>`` (the release root), one line per frame; ``train_*`` and ``test_*``
are always written (KBNet's set-up reads both), ``<split>_*`` too for any other split of a dataset build.
``<ts>`` is the frame's exported stamp in VOID's fixed-width form (:func:`sim.formats.stamps.void_name`), so
a string sort is time order. N is the sparse set's point budget.

Frames with too few usable sparse points keep their files (KBNet's set-up asserts equal file counts per folder)
but stay out of the lists. The rule (:class:`ListRule`) defaults to VI-Depth's: its ``pipeline.py`` keeps the
points with ``min_depth < d < max_depth`` (0.2 and 5 m in its VOID evaluation) that the validity map marks, and
asserts at least 3 of them (fewer, and its scale-map interpolator raises Qhull's QH6214). A frame with no point
at all would also break KBNet's ``load_validity_map`` ({0, 256} exactly). The rule is applied to the depth as
written (metres x 256, rounded), which is what those readers see; the frames left out are named in
``visynth_export.json`` with the rule.

Split: a dataset build's sequences keep their build split (``export DATASET_DIR`` exports every complete
sequence; the folder name is ``<scene>_<sequence>``). A single sequence outside a build goes to ``test``
(a held-out sequence, all its frames, as VOID's test sequences) unless ``split`` says otherwise.
"""

from __future__ import annotations

import json
import shutil
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from visynth.base.errors import InputError
from visynth.base.io import atomic_path, atomic_write
from visynth.sim.dataset.manifest import load_manifest, manifest_path
from visynth.sim.formats.stamps import EPOCH_OFFSET_NS, check_offset, stamps_ns, void_name
from visynth.sim.formats.void import MAX_DEPTH_M, decode_depth, encode_depth, write_depth_png, write_validity_png
from visynth.sim.sequence.layout import image_path
from visynth.sim.sequence.reader import Sequence, load_sequence
from visynth.sim.sparse.store import read_sparse

LISTS = ("image", "sparse_depth", "validity_map", "ground_truth", "intrinsics", "absolute_pose")
ALWAYS_SPLITS = ("train", "test")  # KBNet's setup_dataset_void.py opens both
NOTE = "visynth_export.json"


@dataclass(frozen=True)
class ListRule:
    """Which frames the lists hold: at least ``min_points`` valid points with ``min_depth_m < d < max_depth_m``
    (VI-Depth's test, strict on both sides). ``min_points=1`` with the range 0..inf keeps every frame with a
    point."""

    min_points: int = 3
    min_depth_m: float = 0.2
    max_depth_m: float = 5.0

    def __post_init__(self):
        if self.min_points < 1:
            raise InputError(f"--void-min-points {self.min_points}: expected >= 1 (a frame with no point breaks KBNet)")
        if not 0 <= self.min_depth_m < self.max_depth_m:
            raise InputError(
                f"--void-depth-range {self.min_depth_m} {self.max_depth_m}: expected 0 <= min < max (metres)"
            )

    def usable(self, sparse_m: np.ndarray, valid: np.ndarray) -> int:
        """How many of a frame's points the rule counts, on the depth as VOID's PNG stores it."""
        d = decode_depth(encode_depth(np.where(valid, sparse_m, 0.0)))
        return int(np.count_nonzero(valid & (d > self.min_depth_m) & (d < self.max_depth_m)))

    def describe(self) -> str:
        return f"fewer than {self.min_points} sparse points in ({self.min_depth_m:g}, {self.max_depth_m:g}) m"


@dataclass
class SequenceExport:
    """What one sequence contributed to a release."""

    name: str  # its folder under data/
    source: str
    split: str
    frames: int
    listed: int
    too_few_points: list[str] = field(default_factory=list)  # stems left out of the lists (ListRule)


def _sparse_info(seq: Sequence, sparse_name: str) -> dict:
    info = seq.meta.get("sparse", {}).get(sparse_name)
    if info is None:
        raise InputError(f"{seq.root}: no sparse set {sparse_name!r}; known: {sorted(seq.meta.get('sparse', {}))}")
    return info


def dataset_split(seq_root: Path) -> tuple[str, str] | None:
    """(split, folder name) when ``seq_root`` is a sequence of a dataset build (DIR/<split>/<scene>/<seq>)."""
    root = Path(seq_root).resolve()
    if len(root.parents) < 3 or not manifest_path(root.parents[2]).is_file():
        return None
    split, scene, name = root.parts[-3:]
    for r in load_manifest(root.parents[2]).sequences:
        if (r.split, r.scene, r.sequence) == (split, scene, name):
            return split, f"{scene}_{name}"
    return None


def _write_sequence(
    seq: Sequence, sparse_name: str, out: Path, release: str, name: str, split: str, offset_ns: int, rule: ListRule
) -> tuple[SequenceExport, dict[str, list[str]]]:
    stamps = stamps_ns(seq.times, offset_ns)
    check_offset(int(stamps.min()), offset_ns)
    names = [void_name(ns) for ns in stamps]
    if len(set(names)) != len(names):
        raise InputError(f"{seq.root}: frames closer than 0.1 ms get the same VOID name (VOID stamps have 4 decimals)")
    rel_seq = Path(release) / "data" / name
    done = SequenceExport(name, str(seq.root), split, len(seq), 0)
    rows = {k: [] for k in LISTS}
    # The sequence's folder is built under a temporary name and replaces any earlier export of it whole, so
    # neither a kill nor a re-export with other stamps leaves stray frames for KBNet's globs.
    with atomic_path(out / rel_seq) as root:
        for sub in ("image", "sparse_depth", "validity_map", "ground_truth", "absolute_pose"):
            (root / sub).mkdir(parents=True)
        np.savetxt(root / "K.txt", seq.K, fmt="%.10g")
        for i, ts in enumerate(tqdm(names, desc=f"void export {name}", unit="frame", disable=None, leave=False)):
            shutil.copyfile(image_path(seq.root, i), root / "image" / f"{ts}.png")
            sparse, valid = read_sparse(seq.root, sparse_name, i)
            write_depth_png(root / "sparse_depth" / f"{ts}.png", sparse)
            write_validity_png(root / "validity_map" / f"{ts}.png", valid)
            gt = seq[i].depth
            write_depth_png(root / "ground_truth" / f"{ts}.png", np.where(gt <= MAX_DEPTH_M, gt, 0.0))
            np.savetxt(root / "absolute_pose" / f"{ts}.txt", seq.poses[i], fmt="%.10g")
            if rule.usable(sparse, valid) < rule.min_points:
                done.too_few_points.append(ts)
                continue
            for k in ("image", "sparse_depth", "validity_map", "ground_truth"):
                rows[k].append(str(rel_seq / k / f"{ts}.png"))
            rows["intrinsics"].append(str(rel_seq / "K.txt"))
            rows["absolute_pose"].append(str(rel_seq / "absolute_pose" / f"{ts}.txt"))
            done.listed += 1
    return done, rows


def _update_lists(
    out: Path, release: str, exported: list[tuple[SequenceExport, dict[str, list[str]]]], rule: ListRule
) -> None:
    """Replace these sequences' rows in every split's lists (a re-export may move a sequence between splits),
    keep every other sequence's, and update the note."""
    rel = out / release
    note_path = rel / NOTE
    note = json.loads(note_path.read_text()) if note_path.is_file() else {"sequences": {}}
    for done, _ in exported:
        note["sequences"][done.name] = {k: v for k, v in asdict(done).items() if k != "name"}
    prefixes = tuple(f"{release}/data/{done.name}/" for done, _ in exported)
    splits = sorted({*ALWAYS_SPLITS, *(s["split"] for s in note["sequences"].values())})
    for split in splits:
        for k in LISTS:
            path = rel / f"{split}_{k}.txt"
            existing = path.read_text().splitlines() if path.is_file() else []
            keep = [r for r in existing if r and not r.startswith(prefixes)]
            new = [r for done, rows in exported if done.split == split for r in rows[k]]
            atomic_write(path, "".join(f"{r}\n" for r in keep + new))
    for s in note["sequences"].values():  # a note written before the rule existed
        s.setdefault("too_few_points", s.pop("no_sparse_points", []))
    note.pop("no_sparse_points_total", None)
    note["too_few_points_total"] = sum(len(s["too_few_points"]) for s in note["sequences"].values())
    note["list_rule"] = asdict(rule)
    atomic_write(note_path, json.dumps(note, indent=1, sort_keys=True) + "\n")


def export_void(
    seq: Sequence,
    sparse_name: str,
    out: str | Path,
    split: str | None = None,
    time_offset_ns: int = EPOCH_OFFSET_NS,
    rule: ListRule = ListRule(),
) -> Path:
    """One sequence; its split is its dataset build's, else ``split`` (default ``test``)."""
    out = Path(out)
    info = _sparse_info(seq, sparse_name)
    in_build = dataset_split(seq.root)
    name = in_build[1] if in_build else seq.root.name
    split = split or (in_build[0] if in_build else "test")
    release = f"void_{info['points']}"
    done = _write_sequence(seq, sparse_name, out, release, name, split, time_offset_ns, rule)
    _update_lists(out, release, [done], rule)
    return out / release


def export_void_dataset(
    dataset_root: str | Path,
    sparse_name: str,
    out: str | Path,
    time_offset_ns: int = EPOCH_OFFSET_NS,
    rule: ListRule = ListRule(),
) -> Path:
    """Every complete sequence of a dataset build, each in its build split."""
    dataset_root, out = Path(dataset_root), Path(out)
    records = [r for r in load_manifest(dataset_root).sequences if r.status == "complete"]
    if not records:
        raise InputError(f"{dataset_root}: the dataset has no complete sequence to export")
    seqs = [(r, load_sequence(r.path(dataset_root))) for r in records]
    points = {_sparse_info(s, sparse_name)["points"] for _, s in seqs}  # all checked before anything is written
    if len(points) != 1:
        raise InputError(
            f"{dataset_root}: sparse set {sparse_name!r} has different budgets {sorted(points)} across "
            "sequences; a VOID release holds one density"
        )
    release = f"void_{points.pop()}"
    exported = [
        _write_sequence(s, sparse_name, out, release, f"{r.scene}_{r.sequence}", r.split, time_offset_ns, rule)
        for r, s in tqdm(seqs, desc="void export", unit="seq", disable=None)
    ]
    _update_lists(out, release, exported, rule)
    return out / release


def read_note(release: str | Path) -> dict:
    """The release's ``visynth_export.json`` (what each sequence contributed)."""
    path = Path(release) / NOTE
    if not path.is_file():
        raise InputError(f"{path}: not found; it is written by `visynth export --format void`")
    return json.loads(path.read_text())

"""``visynth dataset verify``: checksums, completeness, splits, and depth/pose consistency on sampled frames.

The geometric check: back-project frame k's depth with the intrinsics, move the points into frame k+1 with
the two poses, project them, and compare their depth with frame k+1's own depth at the pixel they land on.
Frame k+1's inverse depth is interpolated bilinearly at the projected sub-pixel position (exact on planes).
Depth, poses and intrinsics that agree give a median relative error of about 1e-4 or less; a wrong focal
length, a shifted pose or depth in other units breaks it by one or more orders of magnitude.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from visynth.base.errors import InputError
from visynth.sim.dataset.manifest import (
    Manifest,
    SequenceRecord,
    file_sha256,
    load_manifest,
    read_checksums,
    sequence_files,
)
from visynth.sim.generate import missing_sparse_sets
from visynth.sim.sequence.layout import depth_path, image_path
from visynth.sim.sequence.reader import load_sequence

MAX_MEDIAN_REL_ERROR = 1e-3  # agreeing data gives ~1e-7 (float32 depth); a 5 % focal error gives > 1.5e-3
MIN_OVERLAP = 0.3  # a pair whose frames share less than this is not informative (fast turn, sky)


@dataclass(frozen=True)
class PairCheck:
    frame: int  # the pair (frame, frame + 1)
    median_rel_error: float  # nan when the pair does not overlap enough
    overlap: float  # fraction of frame's valid pixels seen with depth in frame + 1

    @property
    def informative(self) -> bool:
        return self.overlap >= MIN_OVERLAP


def _bilinear_inverse_depth(depth: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Inverse depth at sub-pixel (u, v), bilinear between the 4 neighbours; nan where one has no depth.

    Inverse depth is affine in pixel coordinates on a plane, so this is exact on planar surfaces even in
    tiny images, where rounding to the nearest pixel is not."""
    H, W = depth.shape
    u0, v0 = np.floor(u).astype(int), np.floor(v).astype(int)
    out = np.full(u.shape, np.nan)
    ok = (u0 >= 0) & (v0 >= 0) & (u0 + 1 < W) & (v0 + 1 < H)
    u0, v0, fu, fv = u0[ok], v0[ok], u[ok] - u0[ok], v[ok] - v0[ok]
    corners = np.stack([depth[v0, u0], depth[v0, u0 + 1], depth[v0 + 1, u0], depth[v0 + 1, u0 + 1]]).astype(np.float64)
    with np.errstate(divide="ignore"):
        inv = np.where(corners > 0, 1.0 / corners, np.nan)
    w = np.stack([(1 - fu) * (1 - fv), fu * (1 - fv), (1 - fu) * fv, fu * fv])
    out[ok] = (inv * w).sum(axis=0)
    return out


def check_pair(seq, k: int, camera=None) -> PairCheck:
    """Depth/pose/intrinsics agreement between frames k and k+1 of a ``sim.sequence.reader.Sequence``."""
    cam = camera or seq.camera
    a, b = seq[k], seq[k + 1]
    valid = a.depth > 0
    n_valid = int(valid.sum())
    if n_valid == 0:
        return PairCheck(k, float("nan"), 0.0)
    T_b_a = np.linalg.inv(b.T_world_cam) @ a.T_world_cam
    pts_b = cam.backproject(a.depth)[valid] @ T_b_a[:3, :3].T + T_b_a[:3, 3]
    uv, z = cam.project(pts_b)
    front = z > 0
    inv_b = _bilinear_inverse_depth(b.depth, uv[front, 0], uv[front, 1])
    seen = np.isfinite(inv_b) & (inv_b > 0)
    overlap = float(seen.sum()) / n_valid
    if overlap < MIN_OVERLAP:
        return PairCheck(k, float("nan"), overlap)
    rel = np.abs(z[front][seen] * inv_b[seen] - 1.0)  # |z - d_b| / d_b
    return PairCheck(k, float(np.median(rel)), overlap)


def sample_pairs(n_frames: int, pairs: int) -> list[int]:
    """Up to ``pairs`` first-frame indices, evenly spread over the sequence."""
    if n_frames < 2 or pairs < 1:
        return []
    return sorted({int(round(x)) for x in np.linspace(0, n_frames - 2, min(pairs, n_frames - 1))})


def consistency_problem(seq, pairs: int) -> str | None:
    """None when depth, poses and intrinsics agree on the sampled pairs; otherwise what went wrong."""
    checks = [check_pair(seq, k) for k in sample_pairs(len(seq), pairs)]
    if not checks:
        return None  # one frame: nothing to compare
    good = [c for c in checks if c.informative]
    if not good:
        return (
            f"depth/pose check: no sampled frame pair overlaps enough to compare (overlaps "
            f"{', '.join(f'{c.overlap:.2f}' for c in checks)} < {MIN_OVERLAP})"
        )
    err = float(np.median([c.median_rel_error for c in good]))
    if not err < MAX_MEDIAN_REL_ERROR:
        worst = max(good, key=lambda c: c.median_rel_error)
        return (
            f"depth/pose check: median relative depth error {err:.4f} >= {MAX_MEDIAN_REL_ERROR} over "
            f"{len(good)} frame pairs (worst: frames {worst.frame}-{worst.frame + 1}, {worst.median_rel_error:.4f}); "
            "depth, poses and intrinsics disagree"
        )
    return None


def _names(items: list[str], limit: int = 5) -> str:
    more = f" and {len(items) - limit} more" if len(items) > limit else ""
    return ", ".join(items[:limit]) + more


def check_sequence(root: Path, r: SequenceRecord, pairs: int) -> list[str]:
    """Every problem of one sequence, each a line naming it."""
    if r.status != "complete":
        why = f": {r.error}" if r.error else ""
        return [f"{r.id}: {r.status} after {r.attempts} attempt(s){why}"]
    problems = []
    listed = read_checksums(root, r)
    if listed is None:
        return [f"{r.id}: checksum list {r.checksum_path(root).relative_to(root)} is missing"]
    sums, list_digest = listed
    if list_digest != r.sha256:
        problems.append(f"{r.id}: checksum list {r.checksum_path(root).relative_to(root)} differs from the manifest's")
    on_disk = set(sequence_files(root, r))
    missing = sorted(set(sums) - on_disk)
    extra = sorted(on_disk - set(sums))
    changed = sorted(rel for rel in set(sums) & on_disk if file_sha256(root / rel) != sums[rel])
    for label, items in (
        ("missing files", missing),
        ("files not in its checksum list", extra),
        ("checksum mismatch", changed),
    ):
        if items:
            problems.append(f"{r.id}: {label}: {_names(items)}")
    try:
        seq = load_sequence(r.path(root))
    except InputError as e:
        return problems + [f"{r.id}: {e}"]
    base = r.path(root)
    for sub, pattern in (("image_left", "*_left.png"), ("depth_left", "*_left_depth.npy")):
        found = sorted(p.name for p in (base / sub).glob(pattern))
        expected = [(image_path if sub == "image_left" else depth_path)(base, i).name for i in range(r.frames)]
        if found != expected:
            lost, extra = sorted(set(expected) - set(found)), sorted(set(found) - set(expected))
            which = [f"{label} {_names(items)}" for label, items in (("missing", lost), ("extra", extra)) if items]
            problems.append(f"{r.id}: {sub} holds {len(found)} frames, expected {r.frames} ({'; '.join(which)})")
    if len(seq) != r.frames:
        problems.append(f"{r.id}: times.txt / pose_left.txt have {len(seq)} rows, expected {r.frames}")
    lost = missing_sparse_sets(base, r.generate.get("sparse", []))
    if lost:
        problems.append(f"{r.id}: sparse sets {lost} of its config are missing from meta.json")
    if problems:
        return problems
    try:
        problem = consistency_problem(seq, pairs)
    except InputError as e:
        problem = str(e)
    return [f"{r.id}: {problem}"] if problem else []


def check_layout(root: Path, manifest: Manifest) -> list[str]:
    """Scene-disjoint splits, in the manifest and on disk; no stray sequence folders."""
    problems = []
    seen: dict[str, str] = {}
    for split, ids in manifest.splits.items():
        for sid in ids:
            if sid in seen:
                problems.append(f"scene {sid} is in two splits ({seen[sid]}, {split})")
            seen[sid] = split
    for r in manifest.sequences:
        if seen.get(r.scene) != r.split:
            problems.append(f"{r.id}: its scene belongs to split {seen.get(r.scene)!r}")
    known = {r.id for r in manifest.sequences}
    on_disk: dict[str, list[str]] = {}
    for split in manifest.splits:
        for scene_dir in sorted(p for p in (root / split).glob("*") if p.is_dir()):
            on_disk.setdefault(scene_dir.name, []).append(split)
            for seq_dir in sorted(p for p in scene_dir.iterdir() if p.is_dir()):
                rel = f"{split}/{scene_dir.name}/{seq_dir.name}"
                if rel not in known:
                    problems.append(f"{rel}: a folder the manifest does not list")
    problems += [
        f"scene {sid} has folders in several splits: {', '.join(s)}" for sid, s in on_disk.items() if len(s) > 1
    ]
    return problems


@dataclass(frozen=True)
class VerifyReport:
    root: Path
    sequences: int
    frames: int
    problems: tuple[str, ...]

    @property
    def ok(self) -> bool:
        return not self.problems


def verify_dataset(root: str | Path, pairs: int = 3, workers: int = 4) -> VerifyReport:
    """Check every sequence (hashing in ``workers`` threads); ``pairs`` frame pairs per sequence for geometry."""
    root = Path(root)
    for flag, value in (("--pairs", pairs), ("--workers", workers)):
        if not isinstance(value, int) or isinstance(value, bool) or value < 1:
            raise InputError(f"{flag} must be a positive integer, got {value!r}")
    manifest = load_manifest(root)
    problems = check_layout(root, manifest)
    with ThreadPoolExecutor(workers) as pool:
        for lines in pool.map(lambda r: check_sequence(root, r, pairs), manifest.sequences):
            problems += lines
    frames = sum(r.frames for r in manifest.sequences)
    return VerifyReport(root, len(manifest.sequences), frames, tuple(problems))

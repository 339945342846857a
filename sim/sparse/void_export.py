"""A sequence plus one of its sparse sets in the VOID release layout (DESIGN.md §5):

    <out>/void_<N>/data/<seq>/image/<ts>.png          RGB
    <out>/void_<N>/data/<seq>/sparse_depth/<ts>.png   16-bit, metres x 256
    <out>/void_<N>/data/<seq>/validity_map/<ts>.png   16-bit, {0, 256}
    <out>/void_<N>/data/<seq>/ground_truth/<ts>.png   16-bit, metres x 256 (0 beyond 255.99 m)
    <out>/void_<N>/data/<seq>/absolute_pose/<ts>.txt  4x4 camera-to-world (OpenCV camera, z-up world)
    <out>/void_<N>/data/<seq>/K.txt                   3x3 intrinsics
    <out>/void_<N>/<split>_{image,sparse_depth,validity_map,ground_truth,intrinsics,absolute_pose}.txt

List files hold paths relative to ``<out>`` (the release root), one line per frame. ``<ts>`` is the
frame time in seconds with 6 decimals. N is the sparse set's point budget.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np

from base.errors import InputError
from sim.formats.void import MAX_DEPTH_M, write_depth_png, write_validity_png
from sim.sequence import Sequence, image_path
from sim.sparse.store import read_sparse

LISTS = ("image", "sparse_depth", "validity_map", "ground_truth", "intrinsics", "absolute_pose")


def export_void(seq: Sequence, sparse_name: str, out: str | Path, split: str = "test") -> Path:
    out = Path(out)
    info = seq.meta.get("sparse", {}).get(sparse_name)
    if info is None:
        raise InputError(f"{seq.root}: no sparse set {sparse_name!r}; known: {sorted(seq.meta.get('sparse', {}))}")
    release = f"void_{info['points']}"
    rel_seq = Path(release) / "data" / seq.root.name
    root = out / rel_seq
    for sub in ("image", "sparse_depth", "validity_map", "ground_truth", "absolute_pose"):
        (root / sub).mkdir(parents=True, exist_ok=True)
    np.savetxt(root / "K.txt", seq.K, fmt="%.10g")
    lists = {k: [] for k in LISTS}
    for i in range(len(seq)):
        ts = f"{seq.times[i]:.6f}"
        shutil.copyfile(image_path(seq.root, i), root / "image" / f"{ts}.png")
        sparse, valid = read_sparse(seq.root, sparse_name, i)
        write_depth_png(root / "sparse_depth" / f"{ts}.png", sparse)
        write_validity_png(root / "validity_map" / f"{ts}.png", valid)
        gt = seq[i].depth
        write_depth_png(root / "ground_truth" / f"{ts}.png", np.where(gt <= MAX_DEPTH_M, gt, 0.0))
        np.savetxt(root / "absolute_pose" / f"{ts}.txt", seq.poses[i], fmt="%.10g")
        for k, sub in (("image", "image"), ("sparse_depth", "sparse_depth"), ("validity_map", "validity_map"),
                       ("ground_truth", "ground_truth")):
            lists[k].append(str(rel_seq / sub / f"{ts}.png"))
        lists["intrinsics"].append(str(rel_seq / "K.txt"))
        lists["absolute_pose"].append(str(rel_seq / "absolute_pose" / f"{ts}.txt"))
    for k, rows in lists.items():
        path = out / release / f"{split}_{k}.txt"
        existing = path.read_text().splitlines() if path.is_file() else []
        keep = [r for r in existing if not r.startswith(str(rel_seq) + "/")]  # re-export replaces this sequence
        path.write_text("\n".join(keep + rows) + "\n")
    return out / release

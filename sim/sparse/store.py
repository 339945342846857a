"""Sparse depth inside a sequence: ``sparse/<name>/`` in VOID's encoding, its settings and statistics.

    sparse/<name>/depth/000000.png       16-bit PNG, metres x 256 (sim.formats.void), 0 = no point
    sparse/<name>/validity/000000.png    16-bit PNG, {0, 256}
    sparse/<name>/settings.json          the full recipe (pattern, points, source and every parameter),
                                         the seed, and provenance: where each point's depth came from
    sparse/<name>/stats.json             the set's summary (sim.sparse.stats.summarise), per-frame statistics
                                         and the counted frame issues
    sparse/<name>/frames.csv             one row per frame: points, valid points, coverage, Clark-Evans, error

A sparse set is written into a hidden temporary folder and renamed into place when complete, so a
``sparse/<name>`` folder is never half-written. It is a pure function of the sequence and the recipe.
"""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np

from visynth.base.errors import InputError
from visynth.base.io import atomic_path
from visynth.base.seeding import stream
from visynth.sim.formats.void import MAX_DEPTH_M, read_depth_png, read_validity_png, write_depth_png, write_validity_png
from visynth.sim.sequence.meta import update_meta
from visynth.sim.sequence.reader import load_sequence
from visynth.sim.sparse.report import write_report
from visynth.sim.sparse.sparsify import SAMPLED_PATTERNS, SparsifySpec, count_issues, iter_sparsify
from visynth.sim.sparse.spec import Recipe, parse_spec
from visynth.sim.sparse.stats import summarise

PROVENANCE = {
    "gt": "ground-truth rendered depth at the tracked / sampled pixel (the paper's TartanAir proxy)",
    "triangulated": "multi-view triangulation of each track from VIO-like noisy poses and pixels (sim.sparse.depth)",
    "vio": "landmarks of the GTSAM fixed-lag VIO (vio/) on the tracks and the sequence's IMU, depth in the VIO's "
    "current estimated camera frame (its trajectory and report: vio/<name>/)",
}


def check_recipe(text: str, where: str = "--sparse") -> Recipe:
    """``sim.sparse.spec.parse_spec``, checked whole: the pattern, count, source and name as ``SparsifySpec`` and a
    sparse set's folder accept them, so a bad recipe is refused where it is given (a config, a flag), never after
    the frames are rendered."""
    recipe = parse_spec(text, where)
    try:
        _check_name(recipe.name)
        SparsifySpec(recipe.pattern, recipe.points, recipe.source)
    except InputError as e:
        raise InputError(f"{where} {text!r}: {e}") from None
    return recipe


def _check_name(name: str) -> None:
    if not name or "/" in name or name.startswith("."):
        raise InputError(f"sparse name {name!r}: use a plain folder name (no '/', not starting with '.')")


def depth_seed(root_seed: int, name: str) -> int:
    """The sparse set's seed: a named stream of the sequence's root seed, so sets never share draws."""
    return int(stream(root_seed, "sparse", name).integers(2**31 - 1))


def sparsify_sequence(
    seq_dir: str | Path,
    name: str,
    pattern: str,
    points: int,
    source: str = "gt",
    pattern_params=None,
    source_params=None,
    overwrite: bool = False,
    progress: bool = True,
    report: bool = False,
) -> dict:
    """Compute and store one sparse set for a sequence; returns its summary (also put in meta.json)."""
    _check_name(name)
    seq = load_sequence(seq_dir)
    seq.check_depths()
    final = seq.root / "sparse" / name
    spec = SparsifySpec(
        pattern, int(points), source, depth_seed(int(seq.meta["config"]["seed"]), name), pattern_params, source_params
    )
    if final.exists():
        old = json.loads((final / "settings.json").read_text()) if (final / "settings.json").is_file() else None
        same = old is not None and old.get("spec") == spec.to_dict()
        listed = name in seq.meta.get("sparse", {})  # (a kill after the rename, before meta.json: made again)
        if same and listed and not overwrite and not report:
            return seq.meta["sparse"][name]
        if not same and not overwrite:  # (the same recipe with --report is simply made again, with pictures)
            raise InputError(
                f"{final}: a different sparse set named {name!r} exists; use another --name or --overwrite"
            )
    if final.exists():  # made again: meta.json stops listing the old set before it goes
        update_meta(seq.root, lambda m: m.get("sparse", {}).pop(name, None))
    with atomic_path(final) as tmp:
        summary = _write_set(seq, tmp, name, spec, report, progress)
    update_meta(seq.root, lambda m: m.setdefault("sparse", {}).__setitem__(name, summary))
    return summary


def _write_set(seq, tmp: Path, name: str, spec: SparsifySpec, report: bool, progress: bool) -> dict:
    from tqdm import tqdm

    (tmp / "depth").mkdir(parents=True)
    (tmp / "validity").mkdir()
    # One read of each frame: the two iterators advance together, so tee holds at most one frame.
    for_images, for_depths = itertools.tee(seq)
    frames_iter = (f.rgb for f in for_images)
    depths_iter = (f.depth for f in for_depths)
    poses = seq.poses if spec.pattern not in SAMPLED_PATTERNS else None
    per_frame, kept, saturated, estimate, truth = [], [], 0, [], []
    frames = iter_sparsify(frames_iter, depths_iter, seq.K, poses, spec, sequence=seq, name=name)
    # The depth source is set up (and may refuse its inputs, e.g. the vio source an IMU stream) on the first
    # frame: the progress bar starts after it, so a refusal is one line.
    first = next(frames, None)
    bar = tqdm(total=len(seq), desc=f"sparsify {name}", unit="frame", disable=not progress)
    try:
        for sf in itertools.chain([first] if first is not None else [], frames):
            depth = sf.depth
            too_far = depth > MAX_DEPTH_M
            if np.any(too_far):  # beyond VOID's 16-bit range: dropped and counted, never clipped to a wrong value
                saturated += int(too_far.sum())
                depth = np.where(too_far, 0.0, depth).astype(np.float32)
            write_depth_png(tmp / "depth" / f"{sf.index:06d}.png", depth)
            write_validity_png(tmp / "validity" / f"{sf.index:06d}.png", depth > 0)
            per_frame.append(
                {
                    "frame": sf.index,
                    "requested": sf.requested,
                    "shortfall": sf.shortfall,
                    **sf.stats.to_dict(),
                    "issues": [i.kind for i in sf.issues],
                }
            )
            kept.append(sf)
            if sf.point_gt is not None:
                estimate.append(sf.point_depth)
                truth.append(sf.point_gt)
            bar.update()
    finally:  # (a refused input or an interrupt: the caller's atomic_path removes the partial folder)
        bar.close()
    issues = count_issues(kept)
    figures = summarise(
        [sf.stats for sf in kept],
        np.concatenate(estimate) if estimate else np.zeros(0),
        np.concatenate(truth) if truth else np.zeros(0),
    )
    summary = {
        "name": name,
        "pattern": spec.pattern,
        "points": int(spec.points),
        "source": spec.source,
        "provenance": PROVENANCE.get(spec.source, spec.source),
        **figures,
        "frame_issues": issues,
        "dropped_beyond_16bit_range": saturated,
    }
    settings = {
        "spec": spec.to_dict(),
        "provenance": summary["provenance"],
        "encoding": "VOID: 16-bit PNG, metres x 256; validity {0, 256}",
        "sequence_seed": int(seq.meta["config"]["seed"]),
    }
    # Plain writes: the whole folder is renamed into place only when complete.
    (tmp / "settings.json").write_text(json.dumps(settings, indent=1, sort_keys=True) + "\n")
    (tmp / "stats.json").write_text(json.dumps({"summary": summary, "frames": per_frame}, indent=1) + "\n")
    (tmp / "frames.csv").write_text(_frames_csv(per_frame))
    if report:
        write_report(tmp / "report", kept, lambda i: seq[i].rgb, overlay_every=max(len(seq) // 6, 1))
    return summary


FRAME_COLUMNS = ("frame", "points", "valid_points", "coverage", "clark_evans", "mean_nn_px", "abs_error_m", "rel_error")


def _frames_csv(per_frame: list[dict]) -> str:
    rows = [",".join(FRAME_COLUMNS)]
    for p in per_frame:
        rows.append(
            ",".join(
                "" if p[c] is None else (f"{p[c]:.6g}" if isinstance(p[c], float) else str(p[c])) for c in FRAME_COLUMNS
            )
        )
    return "\n".join(rows) + "\n"


def read_sparse(seq_dir: str | Path, name: str, index: int) -> tuple[np.ndarray, np.ndarray]:
    """(sparse depth metres, validity) of one frame of a stored sparse set."""
    folder = Path(seq_dir) / "sparse" / name
    if not folder.is_dir():
        raise InputError(f"{folder}: no sparse set named {name!r} (make it with `visynth sparsify`)")
    return read_depth_png(folder / "depth" / f"{index:06d}.png"), read_validity_png(
        folder / "validity" / f"{index:06d}.png"
    )

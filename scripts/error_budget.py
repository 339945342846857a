"""Where GA x scaffolding's error lies, per sparse set: on the surfaces that carry a sparse point or on those
that carry none, and what knowing each surface's own scale would give.

    python scripts/error_budget.py --dataset visynth:DIR --split test --sparse xivo_150_vio --sparse vins_150_vio \\
        --mono "simulated:0:scale_field=0.15,object_push=0.15" --reach 0.5 --neighbours 5

Each frame goes through `visynth eval`'s own path (eval.run.run_frame), with GA x the SML's scaffolding standing
where the SML stands (training.inputs.ScaffoldPredictor, as in scripts/scaffold_only.py), on the pixels eval scores.
A surface is one instance id of the frame (a wall, a floor, one object); it is *pointed* when a valid sparse point
lies on it. Per set it prints: frames scored; the share of the scored pixels on unpointed surfaces; GA's and GA x
scaffolding's iRMSE; the share of GA x scaffolding's squared inverse-depth error on unpointed surfaces; each pointed
surface's GA depth multiplied by the median scale of its own points (sparse over GA inverse depth), which is what a
scaffolding that knew the surfaces could do; and two oracles, each surface's GA depth multiplied by that surface's
own true scale (the median of true over GA inverse depth on its pixels), on the pointed surfaces only and on every
surface. The gap between the oracles is error that no point of the frame speaks for. The instance ids and the
oracles read the ground truth: they are bounds, not methods. Needs a visynth dataset (instance ids).

``--by-kind N`` adds, per set, the N kinds of surface (an asset's category and its material class, read from the
sequence's scene.json by scenes.assets.InstanceGroups: "curtain: fabric_colour", "floor: wood_floor", "wall:
plaster") that hold the most of GA x scaffolding's squared error on unpointed surfaces, with the FAST corners the
XIVO-like tracker's detector finds on each (its threshold, 20, no CLAHE): a kind without corners lacks texture, one
with corners and no points lacks tracks that last (scripts/track_life.py says how long they live). It also gives
the every-surface oracle by whole object (an asset's parts at one scale): how much of the monocular map's error is
one factor per object rather than per part. ``--figure PATH`` draws a few test frames under every set: the image,
its unpointed surfaces tinted red, its points in green.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from visynth.base.cli import run_command
from visynth.base.errors import InputError

FIGURE_FRAMES = 4  # --figure's rows: frames evenly spaced over the split


def surface_scales(ga_inv, gt_inv, instances, valid, surfaces) -> np.ndarray:
    """A scale map: on each surface of ``surfaces`` (instance ids), the median of true over GA inverse depth on its
    ``valid`` pixels; 1 elsewhere."""
    scales = np.ones(ga_inv.shape, np.float64)
    for surface in surfaces:
        on = valid & (instances == surface)
        if on.any():
            scales[instances == surface] = np.median(gt_inv[on] / ga_inv[on])
    return scales


def kind_sums(codes: np.ndarray, valid: np.ndarray, per_pixel: list[np.ndarray], n: int) -> np.ndarray:
    """Per kind (``codes``: each pixel's kind index, of ``n``): the scored pixels, then the sum of each map of
    ``per_pixel`` over them; an n x (1 + len(per_pixel)) array."""
    k = codes[valid]
    weights = [None] + [np.asarray(m, np.float64)[valid] for m in per_pixel]
    return np.stack([np.bincount(k, weights=w, minlength=n) for w in weights], axis=1)


def fast_corners(rgb: np.ndarray) -> np.ndarray:
    """The pixels where FAST finds a corner at the XIVO-like tracker's own threshold (sim.sparse.trackers)."""
    import cv2

    from visynth.sim.sparse.trackers import XivoParams, to_gray

    p = XivoParams()
    corners = np.zeros(rgb.shape[:2], bool)
    for k in cv2.FastFeatureDetector_create(p.fast_threshold, p.fast_nonmax).detect(to_gray(rgb)):
        corners[int(k.pt[1]), int(k.pt[0])] = True
    return corners


def frame_budget(
    source_frame, estimator, protocol, predictor, mono_cache: dict, surfaces=None, keep_masks: bool = False
) -> dict | None:
    """One frame's figures (None when GA is degenerate): the iRMSE of GA, of GA x scaffolding, of the pointed
    surfaces at their points' scale and of both oracles, and the scored pixels and squared inverse-depth error of GA
    x scaffolding on unpointed surfaces and in all. A point outside eval's depth range still marks its surface.
    ``mono_cache`` (frame name -> monocular map, as eval.run.evaluate_frames's) runs the estimator once per frame
    over all the sparse sets. ``surfaces`` (the InstanceGroups of the frame's scene) adds ``kinds``, per kind
    (name -> 5 numbers, kind_sums): the scored pixels, those unpointed, the squared error on both, and the FAST
    corners; and ``object_oracle``, the iRMSE with every whole object at its true scale (its parts together, where
    the other oracle takes each part alone). ``keep_masks`` adds the ``unpointed`` pixels and the ``points``."""
    from visynth.eval.metrics import M_TO_KM
    from visynth.eval.run import run_frame

    sample, instances = source_frame.sample, source_frame.instances
    if instances is None:
        raise InputError(f"{sample.name}: no instance ids; the error budget needs a visynth dataset")
    if sample.name not in mono_cache:
        mono_cache[sample.name] = source_frame.mono_inverse_depth(estimator)
    result = run_frame(sample, mono_cache[sample.name], protocol, predictor)
    if result.degenerate:
        return None
    valid = result.eval_valid
    gt_inv = np.zeros(valid.shape)
    gt_inv[valid] = 1.0 / sample.depth_gt_m[valid]
    ga_inv = 1.0 / protocol.clamp(result.ga_depth_m).astype(np.float64)
    sml_inv = 1.0 / protocol.clamp(result.sml_depth_m).astype(np.float64)
    points = np.asarray(sample.sparse_valid, bool)
    pointed = np.unique(instances[points])
    unpointed = valid & ~np.isin(instances, pointed)
    squared = ((sml_inv - gt_inv) / M_TO_KM) ** 2  # 1/km, squared
    out = {
        "ga": result.metrics["GA only"]["irmse"],
        "scaffold": result.metrics["GA+SML"]["irmse"],
        "pixels": int(valid.sum()),
        "unpointed_pixels": int(unpointed.sum()),
        "error": float(np.sum(squared[valid])),
        "unpointed_error": float(np.sum(squared[unpointed])),
    }
    if keep_masks:
        out["unpointed"], out["points"] = unpointed, points
    sparse_inv = np.zeros(valid.shape)
    sparse_inv[points] = 1.0 / sample.sparse_depth_m[points]
    maps = {
        "pointed_points": surface_scales(ga_inv, sparse_inv, instances, points, pointed),
        "pointed_oracle": surface_scales(ga_inv, gt_inv, instances, valid, pointed),
        "every_oracle": surface_scales(ga_inv, gt_inv, instances, valid, np.unique(instances[valid])),
    }
    if surfaces is not None:
        per_pixel = [unpointed, squared, squared * unpointed, fast_corners(sample.rgb)]
        sums = kind_sums(surfaces.kind_of[instances], valid, per_pixel, len(surfaces.kinds))
        out["kinds"] = {surfaces.kinds[k]: sums[k] for k in np.flatnonzero(sums[:, 0])}
        objects = surfaces.object_of[instances]
        maps["object_oracle"] = surface_scales(ga_inv, gt_inv, objects, valid, np.unique(objects[valid]))
    for key, scales in maps.items():
        out[key] = protocol.evaluate((1.0 / (ga_inv * scales)).astype(np.float32), sample.depth_gt_m)["irmse"]
    return out


def kind_table(text: str, scored: list[dict], top: int) -> list[str]:
    """The ``top`` kinds of surface by their share of GA x scaffolding's squared error on unpointed surfaces, and the
    oracle by whole object beside the one by surface."""
    sums: dict[str, np.ndarray] = {}
    for f in scored:
        for kind, row in f["kinds"].items():
            sums[kind] = sums.get(kind, 0.0) + row
    pixels = sum(f["pixels"] for f in scored)
    error = sum(f["error"] for f in scored)
    lines = [
        "",
        f"{text}: the {min(top, len(sums))} kinds of surface (of {len(sums)}) holding the most of its squared error "
        "on unpointed surfaces",
        "| kind | share of the scored pixels | of them on unpointed surfaces | share of GA x scaffolding's squared "
        "error | of it on unpointed surfaces | FAST corners per 10k px |",
        "|---|---|---|---|---|---|",
    ]
    for kind, (on, off, err, off_err, corners) in sorted(sums.items(), key=lambda kv: -kv[1][3])[:top]:
        lines.append(
            f"| {kind} | {100 * on / pixels:.1f} % | {100 * off / on:.0f} % | {100 * err / error:.1f} % | "
            f"{100 * off_err / error:.1f} % | {1e4 * corners / on:.1f} |"
        )
    ga, every, whole = (float(np.mean([f[k] for f in scored])) for k in ("ga", "every_oracle", "object_oracle"))
    lines.append(
        f"oracle: every whole object at its true scale (its parts together) {whole:.2f} ({100 * (whole / ga - 1):+.1f}"
        f" %), every surface {every:.2f} ({100 * (every / ga - 1):+.1f} %), GA {ga:.2f}"
    )
    return lines


def budget_figure(panels: dict[str, list], names: list[str]):
    """Rows: frames; columns: sparse sets. Each panel: the image, its unpointed surfaces tinted red, its points."""
    from matplotlib.figure import Figure

    sets = list(panels)
    fig = Figure(figsize=(3.2 * len(sets), 2.6 * len(names)), layout="constrained")
    axes = fig.subplots(len(names), len(sets), squeeze=False)
    for col, text in enumerate(sets):
        for row, (name, panel) in enumerate(zip(names, panels[text])):
            ax = axes[row, col]
            ax.set_axis_off()
            rgb, unpointed, points = panel
            if unpointed is None:  # GA degenerate on this frame
                ax.imshow(rgb)
                ax.set_title(f"{text}: GA degenerate\n{name}", fontsize=6)
                continue
            shown = rgb.astype(np.float32) / 255.0
            shown[unpointed] = 0.5 * shown[unpointed] + 0.5 * np.array([1.0, 0.0, 0.0])
            ax.imshow(shown)
            y, x = np.nonzero(points)
            ax.scatter(x, y, s=4, c="lime", linewidths=0)
            ax.set_title(
                f"{text}: {len(x)} points, {100 * unpointed.mean():.0f} % of the image unpointed\n{name}", fontsize=6
            )
    fig.suptitle("red: surfaces without a sparse point; green: the points", fontsize=9)
    return fig


def main(argv=None) -> int:
    from visynth.base.checks import positive_int, positive_number
    from visynth.base.io import claim_output
    from visynth.eval.figures import save_figure
    from visynth.eval.protocols import protocol_for
    from visynth.training.inputs import ScaffoldPredictor
    from visynth.training.mono.spec import MonoChoice
    from visynth.training.scaffold import ScaffoldOptions
    from visynth.training.sources import DatasetArg, SceneGroups, open_frames, resolve_sparse

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--dataset", required=True, help="visynth:DIR (the budget needs instance ids)")
    parser.add_argument("--split", default=None, help="a split (default: the test split)")
    parser.add_argument("--sparse", action="append", required=True, help="a stored sparse set or spec (repeatable)")
    parser.add_argument("--mono", default="simulated", help="a --mono spec (default: the stand-in)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--reach", type=float, default=0.0, help="the scaffold's reach in image widths (default 0)")
    parser.add_argument("--neighbours", type=int, default=1, help="the knots' median neighbourhood (default 1)")
    parser.add_argument(
        "--by-kind",
        type=int,
        default=0,
        metavar="N",
        help="per set, the N kinds of surface holding the most error on unpointed surfaces (default 0: no such table)",
    )
    parser.add_argument(
        "--figure",
        default=None,
        metavar="PATH",
        help=f"a PNG of {FIGURE_FRAMES} frames under every set, unpointed surfaces tinted",
    )
    args = parser.parse_args(argv)
    options = ScaffoldOptions(
        positive_number(args.reach, "--reach", allow_zero=True), positive_int(args.neighbours, "--neighbours")
    )
    top = positive_int(args.by_kind, "--by-kind", minimum=0)
    figure = None if args.figure is None else claim_output(args.figure, "--figure", "file", (".png",))
    dataset = DatasetArg.parse(args.dataset)
    if dataset.kind != "visynth":
        raise InputError(f"--dataset {args.dataset}: the error budget needs a visynth dataset (instance ids)")
    protocol = protocol_for(dataset.kind, None)
    estimator = MonoChoice.parse(args.mono, args.seed).build("cpu")
    predictor = ScaffoldPredictor(options)
    mono_cache: dict = {}  # the same frames under every sparse set
    scenes = SceneGroups(dataset.path)

    print(f"scaffolding: {options.describe()}; monocular input: {args.mono}")
    print(
        "| sparse | frames scored | pixels on unpointed surfaces | GA iRMSE [1/km] | GA x scaffolding | "
        "its squared error on unpointed surfaces | pointed surfaces at their points' scale | "
        "oracle: pointed surfaces | oracle: every surface |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    tables, panels, names = [], {}, []
    for text in args.sparse:
        stream = open_frames(dataset, resolve_sparse(dataset, text, args.split), args.split, None, args.seed)
        shown = set(np.linspace(0, len(stream) - 1, FIGURE_FRAMES).round().astype(int)) if figure else set()
        frames, panels[text], names = [], [], []
        for i, f in enumerate(stream):
            surfaces = scenes.of(f.sample.name) if top else None
            budget = frame_budget(f, estimator, protocol, predictor, mono_cache, surfaces, keep_masks=i in shown)
            frames.append(budget)
            if i in shown:
                names.append(f.sample.name)
                masks = (None, None) if budget is None else (budget["unpointed"], budget["points"])
                panels[text].append((f.sample.rgb, *masks))
        scored = [f for f in frames if f is not None]
        if not scored:
            print(f"| {text} | 0 of {len(frames)} | | | | | | | |")
            continue

        def mean(key: str) -> float:
            return float(np.mean([f[key] for f in scored]))

        ga = mean("ga")

        def change(key: str) -> str:
            return f"{mean(key):.2f} ({100 * (mean(key) / ga - 1):+.1f} %)"

        pixels = sum(f["unpointed_pixels"] for f in scored) / sum(f["pixels"] for f in scored)
        error = sum(f["unpointed_error"] for f in scored) / sum(f["error"] for f in scored)
        print(
            f"| {text} | {len(scored)} of {len(frames)} | {100 * pixels:.0f} % | {ga:.2f} | {change('scaffold')} | "
            f"{100 * error:.0f} % | "
            + " | ".join(change(k) for k in ("pointed_points", "pointed_oracle", "every_oracle"))
            + " |"
        )
        if top:
            tables += kind_table(text, scored, top)
    for line in tables:
        print(line)
    if figure is not None:
        save_figure(budget_figure(panels, names), figure, dpi=100)
        print(f"\nfigure: {figure}")
    return 0


if __name__ == "__main__":
    sys.exit(run_command("scripts/error_budget.py", main))

"""Zero-shot relative-depth evaluation of a monocular network (`visynth eval-mono`), the MiDaS protocol.

Per image, over the protocol's valid ground-truth pixels (eval.protocols: depth range, crop):

    1. the prediction p (relative inverse depth) is aligned to the ground-truth inverse depth 1/g by least
       squares, s p + t;
    2. the aligned inverse depth is floored at 1 / max_pred (so it is positive), inverted to depth and clamped to
       the protocol's prediction range;
    3. AbsRel = mean |d - g| / g (steps 1-3: training.mono.metrics, the very function train-mono's validation
       scores with, so the two agree on the same frames) and delta1 = share of pixels with max(d/g, g/d) < 1.25
       (eval.metrics); MiDaS reports the complement, the share above 1.25, given here as well (delta>1.25, per
       cent).

Beside the network, the trivial baseline: the training set's mean inverse-depth image (training.mono.dataset),
resized to the frame and aligned the same way. A network that has learned nothing about the image scores
about the baseline; the ratio of the two AbsRels is the headline figure.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import torch

from visynth.base.devices import torch_device
from visynth.base.errors import InputError
from visynth.base.io import claim_output
from visynth.eval.figures import save_figure
from visynth.eval.metrics import average_metrics, compute_metrics
from visynth.eval.protocols import EvalProtocol, protocol_for
from visynth.eval.tables import Column, Table, write_text
from visynth.training.align import DepthRange
from visynth.training.inputs import inverse_of_valid
from visynth.training.mono.checkpoint import read_baseline
from visynth.training.mono.metrics import aligned_absrel
from visynth.training.mono.spec import make_estimator
from visynth.training.sources import DatasetArg, default_split, frame_groups

NETWORK_KINDS = ("visynth", "midas_small")


@dataclass(frozen=True)
class MonoEvalConfig:
    checkpoint: str  # CKPT (a train-mono checkpoint) | visynth:CKPT | midas_small:WEIGHTS
    dataset: str  # KIND:PATH
    out: Path
    split: str | None = None
    protocol: str | None = None
    baseline: str | None = None  # a train-mono checkpoint whose mean inverse-depth image is the baseline
    max_frames: int | None = None
    figures: int = 4
    device: str = "cpu"
    runtime: str = "torch"  # what runs the network: torch | onnx (training.onnx)

    def __post_init__(self) -> None:
        from visynth.training.onnx import check_runtime

        check_runtime(self.runtime, self.device)


def parse_network(text: str) -> tuple[str, Path]:
    """'CKPT' | 'visynth:CKPT' | 'midas_small:WEIGHTS' -> (estimator kind, path)."""
    kind, sep, value = str(text).partition(":")
    if not sep or kind not in NETWORK_KINDS:
        kind, value = "visynth", str(text)
    path = Path(value).expanduser()
    if not path.is_file():
        raise InputError(f"--checkpoint {text!r}: {path}: weights file not found")
    if path.suffix == ".onnx":
        if kind != "visynth":
            raise InputError(f"--checkpoint {text!r}: an exported .onnx network is given as visynth:FILE.onnx")
        from visynth.training.onnx import read_exported

        read_exported(path, "mono")  # a foreign or an SML model fails here, before any work
    return kind, path.resolve()


def score_frame(
    pred_inv: np.ndarray, gt_depth: np.ndarray, valid: np.ndarray, protocol: EvalProtocol
) -> tuple[dict[str, float], np.ndarray] | None:
    """(metrics, aligned depth in metres) of one frame, aligned by training.mono.metrics.aligned_absrel (the score
    train-mono's validation logs) with the protocol's prediction range: its AbsRel is that function's, the other
    metrics are eval.metrics' of the same depth. None when the prediction (or the ground truth) is too flat or
    too sparse to fit a scale and shift."""
    target = inverse_of_valid(gt_depth, valid)
    absrel, fitted, depth = aligned_absrel(
        torch.from_numpy(np.asarray(pred_inv, np.float32))[None],
        torch.from_numpy(target)[None],
        torch.from_numpy(np.asarray(valid, bool))[None],
        DepthRange(protocol.min_pred_m, protocol.max_pred_m),
    )
    if not bool(fitted[0]):
        return None
    depth = depth[0].numpy()
    return {**compute_metrics(depth, gt_depth, valid), "absrel": float(absrel[0])}, depth


@dataclass
class MonoEvalResult:
    table: Table
    paths: dict = field(default_factory=dict)
    frames: int = 0
    skipped: int = 0
    flat: int = 0
    per_frame: list[dict] = field(default_factory=list)  # {"name", metric: value} of each scored frame


def _figure(rows: list[dict], path: Path, title: str) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    columns = ["image", "ground truth 1/d", "network (aligned) 1/d", "baseline (aligned) 1/d", "network |d-g|/g"]
    fig, axes = plt.subplots(len(rows), len(columns), figsize=(3.0 * len(columns), 2.4 * len(rows)), squeeze=False)
    for r, row in enumerate(rows):
        valid = row["valid"]
        inv = [np.ma.masked_where(~valid, 1.0 / np.where(valid, row["gt"], 1.0)), 1.0 / row["pred"], 1.0 / row["base"]]
        lo, hi = np.percentile(inv[0].compressed(), [2, 98]) if valid.any() else (0, 1)
        error = np.ma.masked_where(~valid, np.abs(row["pred"] - row["gt"]) / np.where(valid, row["gt"], 1.0))
        panels = [
            (row["rgb"], {}),
            (inv[0], {"cmap": "magma", "vmin": lo, "vmax": hi}),
            (inv[1], {"cmap": "magma", "vmin": lo, "vmax": hi}),
            (inv[2], {"cmap": "magma", "vmin": lo, "vmax": hi}),
            (error, {"cmap": "viridis", "vmin": 0, "vmax": 0.3}),
        ]
        for c, (image, style) in enumerate(panels):
            ax = axes[r, c]
            shown = ax.imshow(image, **style)
            ax.set_xticks([]), ax.set_yticks([])
            if r == 0:
                ax.set_title(columns[c], fontsize=9)
            if c == 4:
                fig.colorbar(shown, ax=ax, fraction=0.046)
        # Under the panels, horizontal: a frame name set along the side overran its row.
        labels = {0: row["name"], 2: f"AbsRel {row['absrel']:.3f}", 3: f"AbsRel {row['base_absrel']:.3f}"}
        for c, label in labels.items():
            axes[r, c].set_xlabel(label, fontsize=7)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path)


def run_mono_eval(config: MonoEvalConfig, progress: bool = True) -> MonoEvalResult:
    kind, weights = parse_network(config.checkpoint)  # before the heavy imports: a mistyped path fails at once
    if weights.suffix == ".onnx" and not config.baseline:
        raise InputError(
            f"--checkpoint {weights}: an exported network carries no trivial baseline; give --baseline CKPT (the "
            "train-mono checkpoint it was exported from)"
        )
    device = torch_device(config.device)
    out = claim_output(config.out, "--out")
    from tqdm import tqdm

    dataset = DatasetArg.parse(config.dataset)
    protocol = protocol_for(dataset.kind, config.protocol)
    baseline_file = Path(config.baseline).expanduser() if config.baseline else (weights if kind == "visynth" else None)
    if baseline_file is None:
        raise InputError(
            "--baseline CKPT is needed with midas_small weights: the trivial baseline is the mean "
            "inverse-depth image of a training set, which a train-mono checkpoint carries"
        )
    baseline = read_baseline(baseline_file)
    if baseline is None:
        raise InputError(f"{baseline_file}: the checkpoint carries no mean inverse-depth image (not from train-mono)")
    estimator = make_estimator(kind, weights=weights, device=device, runtime=config.runtime)
    groups = frame_groups(dataset.kind, dataset.path, config.split or default_split(dataset.kind, "test"))
    total = sum(g.length for g in groups)
    if config.max_frames is not None:
        total = min(total, config.max_frames)

    per_frame, base_frame, figure_rows, skipped, flat = [], [], [], 0, 0
    drawn = min(config.figures, total)
    shown = set(np.linspace(0, max(total - 1, 0), drawn).round().astype(int).tolist()) if drawn else set()
    bar = tqdm(total=total, desc="eval-mono", unit="frame", disable=not progress)
    index = 0
    for group in groups:
        for frame in group.frames():
            if index >= total:
                break
            sample = frame.sample
            valid = protocol.valid_mask(sample.depth_gt_m)
            pred_inv = estimator.predict(sample.rgb, name=sample.name.replace("/", "_"))
            base_inv = cv2.resize(baseline, (sample.width, sample.height), interpolation=cv2.INTER_LINEAR)
            ours = score_frame(pred_inv, sample.depth_gt_m, valid, protocol)
            theirs = score_frame(base_inv, sample.depth_gt_m, valid, protocol)
            if np.count_nonzero(valid) < 2:
                skipped += 1  # no ground truth in range: nothing to align to
            elif ours is None or theirs is None:
                flat += 1  # a constant prediction (or ground truth) has no least-squares scale
            else:
                (metrics, pred), (base_metrics, base) = ours, theirs
                per_frame.append({"name": sample.name, **metrics})
                base_frame.append(base_metrics)
                if index in shown:
                    figure_rows.append(
                        {
                            "name": sample.name,
                            "rgb": sample.rgb,
                            "gt": sample.depth_gt_m,
                            "valid": valid,
                            "pred": pred,
                            "base": base,
                            "absrel": metrics["absrel"],
                            "base_absrel": base_metrics["absrel"],
                        }
                    )
            index += 1
            bar.update()
    bar.close()
    if not per_frame and flat:
        raise InputError(
            f"{weights}: the network's prediction is constant on {flat} of {index} frames, so no scale "
            "and "
            "shift can be fitted (an untrained or collapsed network?)"
        )
    if not per_frame:
        raise InputError(
            f"{dataset}: none of the {index} frames has ground-truth depth inside the {protocol.name} "
            f"protocol's range ({protocol.min_depth_m}-{protocol.max_depth_m} m); "
            "eval-mono needs ground truth"
        )

    ours = average_metrics({k: v for k, v in f.items() if k != "name"} for f in per_frame)
    theirs = average_metrics(base_frame)
    columns = [
        Column("method", "method"),
        Column("absrel", "AbsRel", 4),
        Column("delta1", "δ<1.25", 4),
        Column("delta_error_pct", "δ>1.25 [%]", 2),
        Column("frames", "frames"),
    ]
    table = Table(
        f"Zero-shot relative depth on {dataset.kind}:{dataset.path.name} ({protocol.name} protocol; "
        "per-image LS scale and shift in inverse depth)",
        columns,
    )
    for label, summary in ((estimator.label, ours), ("trivial baseline: training mean inverse-depth image", theirs)):
        table.add(
            method=label,
            absrel=summary.means["absrel"],
            delta1=summary.means["delta1"],
            delta_error_pct=100 * (1 - summary.means["delta1"]),
            frames=summary.n_scored,
        )
    ratio = ours.means["absrel"] / theirs.means["absrel"]
    table.notes.append(f"network / baseline AbsRel = {ratio:.3f}")
    if flat:
        table.notes.append(
            f"{flat} frame(s) with a constant prediction (or ground truth) could not be aligned and were skipped"
        )
    if skipped:
        table.notes.append(f"{skipped} frame(s) without ground truth in range were skipped")
    paths = table.write(out, "results", ratio=ratio, checkpoint=str(weights), baseline=str(baseline_file))
    per_frame_columns = [Column("name", "frame"), Column("absrel", "AbsRel", 4), Column("delta1", "δ<1.25", 4)]
    frames_table = Table(
        "per frame",
        per_frame_columns,
        [{"name": f["name"], "absrel": f["absrel"], "delta1": f["delta1"]} for f in per_frame],
    )
    write_text(out / "frames.csv", frames_table.to_csv())
    paths["frames"] = out / "frames.csv"
    if figure_rows:
        paths["figure"] = _figure(figure_rows, out / "figures" / "mono.png", table.title)
    write_text(
        out / "config.json",
        json.dumps(
            {
                "checkpoint": str(weights),
                "kind": kind,
                "dataset": str(dataset),
                "protocol": protocol.name,
                "split": config.split,
                "baseline": str(baseline_file),
            },
            indent=1,
        )
        + "\n",
    )
    return MonoEvalResult(table, paths, len(per_frame), skipped, flat, per_frame)

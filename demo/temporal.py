"""The demo's temporal part (issue 25): a second evaluation of the training-condition test set with causal
temporal GA, and, in the report, the temporal table (per-frame against temporal GA), an animation of one
held-out sequence (RGB | GA depth | GA+SML depth | GA+SML error) and the GA scale over time.

The pipeline calls ``temporal_eval`` from its eval stage; the report calls ``report_lines``. Both read and
write under DIR/eval/ only, through the same `visynth eval` code (eval.run)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import matplotlib
import matplotlib.pyplot as plt
import numpy as np
from PIL import Image

from visynth.demo.evaluate import demo_eval
from visynth.eval.figures import save_figure
from visynth.sim.sequence.reader import load_sequence
from visynth.training.temporal import TemporalGA

DEFAULT_TEMPORAL_GA = "window:10"
ANIMATION_FRAMES = 40  # at most, of the first held-out sequence
ANIMATION_WIDTH = 160  # pixels per panel


# The test set also run with temporal GA and animated: the VIO shift, whose points come with the VIO's own poses
# (vio/<set>/trajectory.tum), which the `window` mode carries earlier frames' points by.
TEMPORAL_TEST_SET = "vio_shift"


def temporal_ga_text(demo) -> str:
    return str(demo.settings.get("temporal_ga", DEFAULT_TEMPORAL_GA))


def temporal_folder(demo, key: str) -> Path:
    return demo.path("eval", f"{key}_temporal_ga")


def per_frame_folder(demo, key: str) -> Path:
    """The per-frame run temporal GA is compared with: the first training seed's (its checkpoint is the one
    ``temporal_eval`` is given)."""
    return demo.eval_dir(key, demo.train_seeds()[0])


def temporal_eval(demo, test, checkpoint: Path, sparse: str, dataset: Path, progress: bool) -> dict:
    """The test set evaluated with temporal GA (and the temporal metrics), in DIR/eval/<key>_temporal_ga/."""
    return demo_eval(
        demo,
        dataset=dataset,
        sparse=sparse,
        checkpoint=checkpoint,
        folder=temporal_folder(demo, test.key),
        figures=0,
        draw=demo.train_seeds()[0],  # the per-frame run's (per_frame_folder)
        temporal_ga=TemporalGA.parse(temporal_ga_text(demo)),
        progress=progress,
        desc=f"eval {test.key} (temporal GA)",
    )


# ------------------------------------------------------------------------------------------- the report


def _frames_csv(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def scale_figure(per_frame: Path, temporal: Path, ga_text: str):
    """The applied GA scale over the frames of each held-out sequence, per-frame against temporal GA."""
    matplotlib.use("Agg")
    fig, ax = plt.subplots(figsize=(8, 3))
    for path, label, style in ((per_frame, "per-frame GA", "-"), (temporal, f"temporal GA ({ga_text})", "-")):
        rows = [r for r in _frames_csv(path) if r.get("scored") == "True" and r.get("ga_scale")]
        by_sequence: dict[str, list[float]] = {}
        for r in rows:
            by_sequence.setdefault(r["name"].rpartition("/")[0], []).append(float(r["ga_scale"]))
        x0 = 0
        for i, (sequence, scales) in enumerate(by_sequence.items()):
            ax.plot(
                range(x0, x0 + len(scales)),
                scales,
                style,
                color="C0" if label.startswith("per") else "C3",
                lw=1.2,
                label=label if i == 0 else None,
            )
            x0 += len(scales) + 2
    ax.set_xlabel("scored frame (sequences one after another)")
    ax.set_ylabel("GA scale s")
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    return fig


def animation(demo, key: str, out: Path) -> Path | None:
    """An animated GIF of the first held-out sequence from the first seed's DIR/eval/<key>/seed<k>/predictions/:
    RGB | GA depth | GA+SML depth | GA+SML error (inverse depth, 1/km); None when the run kept no predictions."""
    predictions = sorted((per_frame_folder(demo, key) / "predictions").glob("*.npz"))
    if not predictions:
        return None
    first = None
    frames = []
    test = next(t for t in demo.test_sets() if t.key == key)
    dataset = demo.dataset_dir(test.dataset)
    for path in predictions:
        with np.load(path) as data:
            name = str(data["name"])
            sequence, _, index = name.rpartition("/")
            if first is None:
                first = sequence
            if sequence != first or "sml_depth_m" not in data:
                continue
            frames.append((int(index), data["ga_depth_m"], data["sml_depth_m"], data["gt_depth_m"]))
        if len(frames) >= ANIMATION_FRAMES:
            break
    if not frames:
        return None
    seq = load_sequence(Path(dataset) / first)  # frame names hold the sequence's path below the dataset
    inverse = lambda d: np.where(d > 0, 1.0 / np.maximum(d, 1e-6), 0.0)  # noqa: E731
    top = max(float(np.percentile(inverse(f[3])[f[3] > 0], 99)) for f in frames)
    images = []
    for index, ga, sml, gt in frames:
        error = np.where(gt > 0, 1000.0 * (inverse(gt) - inverse(sml)), np.nan)
        panels = [
            seq[index].rgb,
            colorize(inverse(ga), 0.0, top, "turbo"),
            colorize(inverse(sml), 0.0, top, "turbo"),
            colorize(error, -100.0, 100.0, "RdBu_r"),
        ]
        height = int(round(panels[0].shape[0] * ANIMATION_WIDTH / panels[0].shape[1]))
        strip = np.concatenate(
            [np.asarray(Image.fromarray(p).resize((ANIMATION_WIDTH, height), Image.NEAREST)) for p in panels], axis=1
        )
        images.append(Image.fromarray(strip))
    out.parent.mkdir(parents=True, exist_ok=True)
    fps = float(seq.fps) if seq.fps > 0 else 10.0
    images[0].save(out, save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)
    return out


def colorize(values: np.ndarray, low: float, high: float, cmap: str) -> np.ndarray:
    """H x W values -> H x W x 3 uint8 through a matplotlib colour map; NaN is grey."""
    scaled = np.clip((np.asarray(values, np.float64) - low) / max(high - low, 1e-12), 0.0, 1.0)
    rgb = (255 * matplotlib.colormaps[cmap](np.nan_to_num(scaled, nan=0.0))[..., :3]).astype(np.uint8)
    rgb[~np.isfinite(values)] = 128
    return rgb


def report_lines(demo, key: str, figure) -> list[str]:
    """The report's temporal section for the test set ``key``: table, animation, scale plot (empty when the run
    has no temporal results)."""
    per_frame = per_frame_folder(demo, key) / "results.json"
    temporal = temporal_folder(demo, key) / "results.json"
    if not (per_frame.is_file() and temporal.is_file()):
        return []
    runs = [json.loads(per_frame.read_text()), json.loads(temporal.read_text())]
    if any("temporal" not in r for r in runs):
        return []
    ga_text = runs[1]["temporal"]["temporal_ga"]["text"]
    lines = [
        "## Temporal consistency",
        "",
        "Consecutive held-out frames, scored with ground-truth poses (docs/evaluation.md, *Temporal "
        "consistency*): TAE as Video Depth Anything's benchmark defines it (AbsRel x 100 of a frame's depth "
        "carried into the next against that frame's, on co-visible, non-occluded pixels), iTAE in 1/km, and the "
        "jitter of the applied GA scale (sd of d log s / dt). Temporal GA is causal (online): "
        f"`--temporal-ga {ga_text}`.",
        "",
        "| GA | method | iRMSE [1/km] | TAE [%] | iTAE [1/km] | GA log-scale jitter [1/s] | pairs |",
        "|---|---|---|---|---|---|---|",
    ]
    for label, run in (("per frame", runs[0]), (ga_text, runs[1])):
        overall = run["temporal"]["overall"]
        for method, values in overall.items():
            if not isinstance(values, dict):
                continue
            irmse = run["summaries"][method]["means"]["irmse"]
            lines.append(
                f"| {label} | {method} | {irmse:.2f} | {_num(values['tae'], 3)} | {_num(values['itae'], 2)} | "
                f"{_num(overall['ga_log_scale_jitter'], 3)} | {values['pairs']} |"
            )
    lines.append("")
    gif = animation(demo, key, demo.path("figures", "sequence.gif"))
    if gif is not None:
        lines += [
            "One held-out sequence: RGB | GA depth | GA+SML depth (inverse depth, one range) | GA+SML error "
            "(1/km, red: farther than the truth).",
            "",
            figure(gif, "held-out sequence"),
            "",
        ]
    fig = scale_figure(per_frame.parent / "frames.csv", temporal.parent / "frames.csv", ga_text)
    png = save_figure(fig, demo.path("figures", "ga_scale.png"), dpi=110)  # (the report's figures' resolution)
    plt.close(fig)
    lines += ["The GA scale over time, per-frame against temporal GA:", "", figure(png, "GA scale over time"), ""]
    return lines


def _num(value, decimals: int) -> str:
    return "—" if value is None else f"{value:.{decimals}f}"

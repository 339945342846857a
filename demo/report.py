"""The demo's report: DIR/report.md (figures as files beside it) and DIR/report.html, the same text with every
figure embedded as a base64 data URI, so the page opens offline and holds no external reference.

Every number in report.md is formatted by ``number`` from DIR/metrics.json (which demo.pipeline copies from each
evaluation's results.json) or from the stage records under DIR/stages/; nothing is typed in by hand.
"""

from __future__ import annotations

import base64
import csv
import json
import math
import re
from pathlib import Path

import markdown
import matplotlib
import matplotlib.pyplot as plt
import numpy as np

from visynth.base.io import atomic_write
from visynth.demo.settings import read_json, sequences_of
from visynth.demo.temporal import TEMPORAL_TEST_SET
from visynth.demo.temporal import report_lines as temporal_lines
from visynth.eval.figures import save_figure
from visynth.eval.metrics import METRIC_KEYS, METRIC_UNITS
from visynth.eval.reference_numbers import REFERENCE_ROWS
from visynth.eval.tables import METRIC_HEADERS
from visynth.sim.dataset.info import contact_sheet
from visynth.sim.sequence.reader import load_sequence
from visynth.sim.sparse.store import read_sparse

DECIMALS = {"mae": 2, "rmse": 2, "imae": 2, "irmse": 2, "iabsrel": 3, "absrel": 3, "delta1": 3}
# The paper's rows shown beside each test set, by (table, dataset, method, training set); never comparable with a
# stand-in run, and labelled so.
PAPER_ROWS = {
    "training_condition": ("Table I", "tartanair", 150, "vins", "DPT-Hybrid", "TartanAir"),
    "sparsity_shift": ("Table II", "void", 150, "void", "DPT-Hybrid", "VOID"),
    "vio_shift": ("Table II", "void", 150, "void", "DPT-Hybrid", "VOID"),  # VOID: XIVO, a real VIO
    "renderer_shift": ("Table II", "void", 150, "void", "DPT-Hybrid", "TartanAir (zero-shot)"),
}


def number(value, decimals: int = 2) -> str:
    """The one formatter of the report's numbers (metrics, percentages, seconds)."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "—"
    return f"{value:.{decimals}f}"


# ------------------------------------------------------------------------------------------- figures


def save_png(fig, path: Path, dpi: int = 110) -> Path:
    save_figure(fig, path, dpi=dpi)
    plt.close(fig)
    return path


def _figure(*size):
    matplotlib.use("Agg")
    return plt.subplots(*size[:2], figsize=size[2], squeeze=False)


def imu_check_figure(errors, name: str):
    fig, axes = _figure(1, 3, (12, 3.2))
    t = errors.t_end - errors.t_end[0]
    for ax, values, title in zip(
        axes[0],
        (errors.rotation_rad, errors.position_m, errors.velocity_m_s),
        ("rotation error [rad]", "position error [m]", "velocity error [m/s]"),
    ):
        ax.semilogy(t, np.maximum(values, 1e-12), ".-", lw=1)
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("interval end [s]")
    fig.suptitle(f"GTSAM preintegration between frames vs ground truth ({name})", fontsize=10)
    fig.tight_layout()
    return fig


def training_curves_figure(logs: dict):
    """train/loss per step (and per epoch) from Lightning's CSV logs, one colour per training seed
    (``logs``: seed -> metrics.csv)."""
    fig, axes = _figure(1, 1, (6, 3.4))
    ax = axes[0][0]
    for k, (seed, metrics_csv) in enumerate(logs.items()):
        steps, losses, epoch_steps, epoch_losses = [], [], [], []
        with open(metrics_csv, newline="") as f:
            for row in csv.DictReader(f):
                if row.get("train/loss_step"):
                    steps.append(int(row["step"]))
                    losses.append(float(row["train/loss_step"]))
                if row.get("train/loss_epoch"):
                    epoch_steps.append(int(row["step"]))
                    epoch_losses.append(float(row["train/loss_epoch"]))
        colour = f"C{k % 10}"
        ax.plot(steps, losses, ".-", lw=1, color=colour, alpha=0.5, label=f"seed {seed}: logged steps")
        ax.plot(epoch_steps, epoch_losses, "o-", lw=2, color=colour, label=f"seed {seed}: epoch mean")
    ax.set_xlabel("step")
    ax.set_ylabel("L1 + 0.5 gradient loss, inverse depth")
    ax.set_yscale("log")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def sparse_overlay_figure(sequence: Path, sets: list[tuple[str, str]]):
    """The middle frame of a sequence with each sparse set's points, coloured by depth."""
    seq = load_sequence(sequence)
    k = len(seq) // 2
    rgb = seq[k].rgb
    fig, axes = _figure(1, len(sets), (4.2 * len(sets), 3.6))
    for ax, (name, title) in zip(axes[0], sets):
        depth, valid = read_sparse(sequence, name, k)
        rows, cols = np.nonzero(valid)
        ax.imshow(rgb)
        points = ax.scatter(cols, rows, c=depth[rows, cols], s=9, cmap="turbo", edgecolors="k", linewidths=0.3)
        fig.colorbar(points, ax=ax, fraction=0.04, label="depth [m]")
        ax.set_title(f"{title}\n{name}: {len(rows)} points", fontsize=8)
        ax.axis("off")
    fig.tight_layout()
    return fig


# ------------------------------------------------------------------------------------------- text


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    return ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"] + [
        "| " + " | ".join(r) + " |" for r in rows
    ]


def metric_header() -> list[str]:
    out = []
    for key in METRIC_KEYS:
        unit = METRIC_UNITS[key]
        out.append(METRIC_HEADERS[key] + (f" [{unit}]" if unit and unit != "fraction" else ""))
    return out


def ours_row(method: str, summary: dict) -> list[str]:
    """A row of one of our results: 'ours', method, images, then every metric (the test reads these back)."""
    means = summary.get("means", {})
    return ["ours", method, str(summary.get("n_scored", 0))] + [number(means.get(k), DECIMALS[k]) for k in METRIC_KEYS]


def paper_rows(test_key: str) -> list[list[str]]:
    table, dataset, points, sparsifier, model, trained = PAPER_ROWS[test_key]
    out = []
    for row in REFERENCE_ROWS:
        if (row.dataset, row.points, row.sparsifier, row.depth_model) != (dataset, points, sparsifier, model):
            continue
        if not row.table.startswith(f"{table} ") or row.method not in ("GA only", "GA+SML"):
            continue
        if row.method == "GA+SML" and row.training_set != trained:
            continue
        if row.method == "GA+SML" and (row.sml_inputs, row.regress) != (("ga_depth", "scaffolding"), ("scale",)):
            continue
        label = f"PAPER {row.table}: {row.setting()}"
        out.append(
            [label, row.method, str(row.samples or "—")]
            + [number(row.metrics.get(k), DECIMALS[k]) if k in row.metrics else "—" for k in METRIC_KEYS]
        )
    return out


def _geometry(demo) -> tuple[list[str], dict]:
    """Train and test image geometry from the sequences' meta.json; says plainly whether they agree."""

    def describe(seqs):
        found = set()
        for s in seqs:
            k = json.loads((s / "meta.json").read_text())["intrinsics"]
            hfov = 2 * math.degrees(math.atan(k["width"] / (2 * k["fx"])))
            vfov = 2 * math.degrees(math.atan(k["height"] / (2 * k["fy"])))
            found.add((k["width"], k["height"], round(hfov, 2), round(vfov, 2)))
        return found

    groups = {
        "training": describe(sequences_of(demo, "data", "train")),
        "test (MuJoCo)": describe(sequences_of(demo, "data", "test")),
    }
    if (demo.dataset_dir("blender") / "manifest.json").is_file():
        groups["test (Blender)"] = describe(sequences_of(demo, "blender"))
    lines = []
    for what, found in groups.items():
        shown = "; ".join(
            f"{w} x {h} px, horizontal FOV {number(hf, 1)}°, vertical {number(vf, 1)}°"
            for w, h, hf, vf in sorted(found)
        )
        lines.append(f"- {what}: {shown}")
    all_found = set().union(*groups.values())
    crop = demo.settings["train"]["data"].get("train_size")
    if len(all_found) == 1:
        w, h, _, _ = next(iter(all_found))
        same = list(crop) == [h, w] if crop else True
        lines.append(
            "- The SML is evaluated at the resolution and field of view it was trained at"
            + ("." if same else f", except that training crops {crop[0]} x {crop[1]} px windows of the frames.")
        )
    else:
        lines.append(
            "- **The geometries differ** (listed above): the SML is evaluated at a resolution or field of "
            "view it was not trained at."
        )
    return lines, groups


def _eval_config(demo, key: str) -> dict:
    return json.loads(demo.path(demo_results(demo, key)).read_text()).get("config", {})


def demo_results(demo, key: str) -> str:
    return demo.rel(demo.eval_dir(key, demo.train_seeds()[0]) / "results.json")


def reduction_text(entry: dict) -> str:
    """'12.3 ± 1.1 %' (the iRMSE reduction's mean and sd over the training seeds, in percent)."""
    sd = entry.get("irmse_reduction_sd")
    return f"{number(abs(100 * entry['irmse_reduction']), 1)}" + (
        f" ± {number(100 * sd, 1)} %" if sd is not None else " %"
    )


def change_text(entry: dict) -> str:
    """'-12.3 ± 1.1 %': GA+SML's iRMSE change against GA, signed, mean and sd over the training seeds, from an entry
    with ``irmse_reduction`` (and ``irmse_reduction_sd``): a test set of metrics.json, or one of its scenes."""
    sd = entry.get("irmse_reduction_sd")
    return f"{-100 * entry['irmse_reduction']:+.1f}" + (f" ± {100 * sd:.1f}" if sd is not None else "") + " %"


def scene_se_text(entry: dict) -> str:
    """'± 2.3 pt over 6 held-out scenes': the standard error that which scenes are held out puts on the change."""
    se, n = entry.get("irmse_reduction_scene_se"), len(entry.get("scenes", {}))
    return "" if se is None else f"± {100 * se:.1f} pt over {n} held-out scenes"


def scenes_text(entry: dict) -> str:
    """'indoor_0004 -12.3 ± 0.4 %, ...': the change per held-out scene (empty for a degenerate set)."""
    if entry.get("degenerate"):
        return ""
    return ", ".join(f"{scene} {change_text(s)}" for scene, s in entry.get("scenes", {}).items())


def verdict_text(entry: dict) -> str:
    """What a test set says: degenerate when GA itself fails (never better or worse), else the change."""
    frames = f"{entry['frames_scored']} of {entry['frames_total']} frames scored"
    if entry.get("degenerate"):
        return f"**degenerate**: GA itself fails ({entry['degenerate']}), so the SML's change is not a result"
    if "irmse_reduction" not in entry:
        return f"not measured ({frames})"
    r = entry["irmse_reduction"]
    se = scene_se_text(entry)
    scenes = f"; standard error {se}" if se else ""
    return (
        f"GA+SML {'lowers' if r > 0 else 'raises'} iRMSE against GA by {reduction_text(entry)} "
        f"({'better' if r > 0 else 'worse'} than GA alone; {frames}, GA iAbsRel {number(entry['ga_iabsrel'], 3)}"
        f"{scenes})"
    )


def build_markdown(demo, metrics: dict, times) -> tuple[str, list[Path]]:
    """report.md's text and the figure files it links (relative to DIR)."""

    stages = {
        name: read_json(demo.path("stages", f"{name}.json"), f"{name} stage record")
        for name in ("data", "sparse", "imu", "train", "eval")
    }
    sets = metrics["test_sets"]
    figures: list[Path] = []
    fig_dir = demo.path("figures")

    def figure(path: Path, alt: str) -> str:
        figures.append(path)
        return f"![{alt}]({demo.rel(path)})"

    first = _eval_config(demo, next(iter(sets)))
    mono = first.get("mono", {})
    # Each seed scored under its own stand-in draw (Demo.mono), as its evaluation recorded.
    drawn_per_seed = mono.get("stand_in") and any(len({r.get("mono") for r in e["seeds"]}) > 1 for e in sets.values())
    lines = ["# visynth demo: synthetic data → SML → metric depth beyond global alignment", ""]
    if mono.get("stand_in"):
        lines.append(
            f"**Monocular input: the `simulated` stand-in** ({mono.get('label')}) — a relative inverse depth "
            f"made from ground truth with a seeded error model (`--mono {metrics['mono']}`"
            + (" in training" if drawn_per_seed else "")
            + "; "
            "training.mono.simulated.SimulatedErrors); no monocular network ran. Give real weights with "
            "`--mono midas_small:WEIGHTS` (see *Scale it up*)."
        )
    else:
        lines.append(f"**Monocular input: {mono.get('label')}** (`--mono {demo.config.mono}`).")
    identity = metrics["identity"]
    lines += ["", f"Profile `{identity['profile']}`, seed {identity['seed']}, output folder `{demo.out}`.", ""]

    head = sets.get("training_condition", {})
    seeds = metrics.get("seeds", [])
    trained_on = ", ".join(f"`{name}`" for name in stages["train"].get("sparse", []))
    if "irmse_reduction" in head:
        ga = head["methods"]["GA only"]
        verb = "lowers" if head["irmse_reduction"] > 0 else "raises"
        lines += [
            "## Result",
            "",
            f"The SML is trained on the mix of {trained_on} (one source drawn per sample) with {len(seeds)} "
            f"training seed(s) {seeds}; each change below is the mean ± sd over the seeds"
            + (
                ", each seed scored under its own draw of the stand-in's errors (seed k under draw k), so the sd "
                "holds the draw's spread too; GA's figures are the mean over those draws."
                if drawn_per_seed
                else "."
            ),
            "",
            f"On held-out scenes under the training condition, GA+SML **{verb} iRMSE against GA by "
            f"{reduction_text(head)}** (GA {number(ga['means']['irmse'])} 1/km) over "
            f"{head['frames_scored']} of {head['frames_total']} frames scored, GA's own iAbsRel "
            f"{number(head['ga_iabsrel'], 3)}. Obtained by `visynth eval` on the test split of the dataset below: "
            "the scenes of the test split are never in the training split; per-image metrics on the same pixels, "
            "averaged over images.",
            "",
        ]
        for key, entry in sets.items():
            if key == "training_condition":
                continue
            lines.append(f"- Under the {entry['condition']}: " + verdict_text(entry) + ".")
        if not stages["data"].get("blender"):
            lines.append(
                "- Renderer shift: **skipped** — bpy (Blender as a Python module) is not installed "
                "(`pip install visynth[blender]`)."
            )
        lines.append("")

    geometry, _ = _geometry(demo)
    lines += ["## Train and test geometry", ""] + geometry + [""]

    lines += [
        "## GA vs GA+SML per test set",
        "",
        "Rows marked PAPER are the paper's numbers (Wofk et al., ICRA 2023) for the nearest setting, shown for "
        "scale only: they were measured on TartanAir / VOID with DPT-Hybrid at 640 x 480"
        + (
            ", not on these scenes with a stand-in, so they are **not comparable**."
            if mono.get("stand_in")
            else ", not on these scenes, so they are **not comparable**."
        ),
        "",
    ]
    header = ["source", "method", "images"] + metric_header()
    for key, entry in sets.items():
        points = entry.get("points_per_frame")
        lines += [
            f"### {entry['title']}",
            "",
            f"The {entry['condition']}. Sparse set `{entry['sparse']}` on the test split's kept frames: "
            f"{number(points, 1)} valid points per frame (mean); {entry['frames_scored']} of "
            f"{entry['frames_total']} frames scored; GA's own iAbsRel {number(entry['ga_iabsrel'], 3)}. "
            + verdict_text(entry)[0].upper()
            + verdict_text(entry)[1:]
            + ".",
            "",
        ]
        rows = []
        for run in entry["seeds"]:  # seed k's GA and GA+SML, under its own stand-in draw
            rows += [ours_row(f"{method} seed {run['seed']}", summary) for method, summary in run["methods"].items()]
        lines += _table(header, rows + paper_rows(key)) + [""]
        if scenes_text(entry):
            lines += [
                "Per held-out scene (frames scored, GA's iRMSE, the points' hull coverage, the change): "
                + "; ".join(
                    f"{scene} ({s['frames']} frames, {number(s['ga_irmse'])}, {number(s.get('coverage'))}) "
                    f"{change_text(s)}"
                    for scene, s in entry["scenes"].items()
                )
                + ".",
                "",
            ]
        results = demo.path(entry["results"])
        lines.append(
            f"Numbers from `{demo.rel(results.parent.parent)}/seed*/results.json`; per-frame values in "
            f"`{demo.rel(results.parent / 'frames.csv')}`."
        )
        errors = results.parent / "figures" / "frames.png"
        if errors.is_file():
            lines += ["", figure(errors, f"error maps, {entry['title']}")]
        lines.append("")

    lines += temporal_lines(demo, TEMPORAL_TEST_SET, figure)

    lines += ["## Data", ""]
    sheet = contact_sheet(demo.dataset_dir("data"), fig_dir / "contact_sheet.png", max_sequences=4)
    figures_line = figure(fig_dir / "contact_sheet.png", "contact sheet")
    lines += [
        f"The MuJoCo dataset ({stages['data']['datasets']['data']['sequences']} sequences; contact sheet of "
        f"{len(sheet)}):",
        "",
        figures_line,
        "",
    ]

    test_seq = sequences_of(demo, "data", "test")[0]
    recipes = demo.recipes()
    save_png(
        sparse_overlay_figure(
            test_seq, [(recipes["vins"].name, "training condition"), (recipes["xivo"].name, "sparsity shift")]
        ),
        fig_dir / "sparse.png",
    )
    lines += [
        "Sparse depth on a test frame (VINS-style from ground truth; XIVO-style, depth from the VIO). The point "
        "count of each test set is given once, with its set, under *GA vs GA+SML per test set*.",
        "",
        figure(fig_dir / "sparse.png", "sparse overlays"),
        "",
    ]

    imu = stages["imu"]
    check = imu["check"]
    allan = imu["allan"]
    lines += [
        "## IMU",
        "",
        f"GTSAM preintegration of the recorded IMU over {check['intervals']} frame intervals of "
        f"`{imu['sequence']}`, against ground truth: rotation error "
        f"mean {check['rotation_rad']['mean']:.3e} rad (max {check['rotation_rad']['max']:.3e}), position "
        f"mean {check['position_m']['mean']:.3e} m (max {check['position_m']['max']:.3e}), velocity mean "
        f"{check['velocity_m_s']['mean']:.3e} m/s (max {check['velocity_m_s']['max']:.3e}).",
        "",
        figure(demo.path("imu", "check.png"), "IMU check"),
        "",
        f"Allan fit of a {number(allan['minutes'], 0)}-minute still recording of the same IMU preset at "
        f"{number(allan['rate_hz'], 0)} Hz, against the preset (Kalibr units):",
        "",
    ]
    rows = []
    for sensor in ("gyro", "accel"):
        for what in ("noise_density", "random_walk"):
            fitted, preset = allan["fit"][sensor][what], allan["preset"][sensor][what]
            rows.append(
                [
                    sensor,
                    what.replace("_", " "),
                    f"{fitted:.4e}",
                    f"{preset:.4e}",
                    number(100 * (fitted / preset - 1), 1) if preset else "—",
                ]
            )
    lines += _table(["sensor", "quantity", "fitted", "preset", "difference [%]"], rows)
    lines += ["", figure(demo.path("imu", "allan.png"), "Allan deviation"), ""]

    train = stages["train"]
    lines += ["## Training", "", f"`visynth train` on the mix of {trained_on}, once per training seed:", ""]
    logs = {}
    for run in train["runs"]:
        lines.append(
            f"- seed {run['seed']}: {run['global_step']} optimiser steps (Lightning's epoch counter at the end: "
            f"{run['epoch']}); checkpoint `{run['checkpoint']}`"
        )
        # Lightning's log_dir is the CSV logger's own version folder (train/seed<k>/csv/version_N).
        found = sorted(demo.path(run["log_dir"]).glob("metrics.csv")) if run.get("log_dir") else []
        if found:
            logs[run["seed"]] = found[-1]
    lines.append("")
    if logs:
        save_png(training_curves_figure(logs), fig_dir / "training.png")
        lines += [figure(fig_dir / "training.png", "training curves"), ""]

    total = sum(t.wall_s for t in times) or float("nan")
    lines += [
        "## Runtime",
        "",
        "Wall-clock and CPU seconds per stage (CPU: this process and its finished workers). A stage marked "
        "'earlier run' was done by a run this one resumed. On a machine shared with other jobs the wall time "
        "is longer than the CPU time would suggest.",
        "",
    ]
    rows = [
        [
            t.stage,
            number(t.wall_s, 1),
            number(t.cpu_s, 1),
            number(100 * t.wall_s / total, 1),
            "earlier run" if t.skipped else "this run",
        ]
        for t in times
    ]
    rows.append(["total", number(total, 1), number(sum(t.cpu_s for t in times), 1), "100.0", ""])
    lines += _table(["stage", "wall [s]", "CPU [s]", "share of wall [%]", "done by"], rows) + [""]

    lines += ["## Commands and configs", "", "The demo runs the code behind these commands:", "", "```"]
    for name in ("data", "blender"):
        if name in stages["data"]["datasets"]:
            lines.append(stages["data"]["datasets"][name]["command"])
    lines += [recipe.command("SEQ") for recipe in recipes.values()]
    evals = [run["command"] for runs in stages["eval"].values() for run in runs.values()]
    lines += imu["commands"] + [train["command"]] + evals + ["```", ""]
    for name in ("data", "blender", "train"):
        path = demo.config_file(name)
        if path.is_file():
            lines += [f"`{demo.rel(path)}`:", "", "```yaml", path.read_text().rstrip(), "```", ""]

    lines += [
        "## Scale it up",
        "",
        "- **Real monocular depth**: `visynth demo --mono midas_small:midas_v21_small_256.pt` (MiDaS v2.1 small "
        "weights), or `--mono hf:FOLDER` for a DPT model from Hugging Face; the report then says which.",
        "- **A TartanAir-style pretraining set**: `visynth dataset build --preset tartanair-style --out "
        "data/tartanair-style --executor ray` (240 sequences, 72 000 frames at 640 x 480), then "
        "`visynth train --config training/configs/tartanair.yaml` with the paper's settings.",
        "- **A GPU**: `trainer: {accelerator: auto}` trains in mixed precision at 384 x 384 with batch 256 across "
        "GPUs (DDP); `visynth bench pipeline` times each stage on it.",
        "- **Real data**: `visynth eval --dataset void:/data/void_release --sparse 150` and `--dataset "
        "nyuv2:nyu_depth_v2_labeled.mat --sparse uniform:500` put the paper's rows beside yours, comparable.",
        "",
    ]
    return "\n".join(lines), figures


_IMAGE = re.compile(r"!\[([^\]]*)\]\(([^)]+)\)")


def markdown_to_html(text: str, root: Path, title: str) -> str:
    """report.md as one HTML page, each image inlined as a data URI (no external reference)."""

    def inline(match: re.Match) -> str:
        data = base64.b64encode((root / match.group(2)).read_bytes()).decode()
        kind = "gif" if match.group(2).endswith(".gif") else "png"  # the temporal section's animation is a GIF
        return f"![{match.group(1)}](data:image/{kind};base64,{data})"

    body = markdown.markdown(_IMAGE.sub(inline, text), extensions=["tables", "fenced_code"])
    style = (
        "body{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;line-height:1.4}"
        "table{border-collapse:collapse;font-size:13px}td,th{border:1px solid #bbb;padding:3px 6px}"
        "img{max-width:100%}pre{background:#f4f4f4;padding:8px;overflow-x:auto;font-size:12px}"
    )
    return (
        f'<!DOCTYPE html>\n<html><head><meta charset="utf-8"><title>{title}</title><style>{style}</style></head>'
        f"<body>\n{body}\n</body></html>\n"
    )


def write_report(demo, metrics: dict, times) -> tuple[Path, Path]:
    text, _ = build_markdown(demo, metrics, times)
    md, html = demo.path("report.md"), demo.path("report.html")
    atomic_write(md, text)
    atomic_write(html, markdown_to_html(text, demo.out, "visynth demo report"))
    return md, html

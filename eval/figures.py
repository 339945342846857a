"""Pictures: the paper's per-frame row layout and the sparsity-study plots (matplotlib, no display needed).

Row layout (the paper's figures, e.g. fig:vis_tartanair and fig:vcu_samples):

    RGB | sparse | scaffolding | regressed scales | GA depth | SML depth | ground truth | GA error | SML error

- depth panels show inverse depth (1/m), brighter = closer, one colour range per row shared by sparse, GA, SML and
  ground truth (the 2nd-98th percentile of the ground truth's valid inverse depth);
- scale panels (scaffolding, regressed scales) share a diverging range centred at 1 (no change);
- error panels show the signed inverse-depth error z* - z^ in 1/km, diverging red / blue centred at 0 and shared
  by GA and SML: red = positive = the prediction is farther than the ground truth, blue = closer (the paper's
  convention); pixels without valid ground truth are grey.

Without an SML (``--checkpoint none``) the regressed-scales, SML-depth and SML-error panels are left out.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib import colormaps, colors, ticker
from matplotlib.figure import Figure

from visynth.base.io import atomic_path
from visynth.eval.metrics import M_TO_KM

DEPTH_CMAP = "magma"
SCALE_CMAP = "PuOr_r"
ERROR_CMAP = "RdBu_r"
INVALID_GREY = (0.6, 0.6, 0.6, 1.0)


@dataclass(frozen=True)
class FigureFrame:
    """One row: everything in metres / plain scales, H x W; the SML fields are None for a GA-only run."""

    name: str
    rgb: np.ndarray
    sparse_depth_m: np.ndarray  # 0 = no point
    scaffolding: np.ndarray
    ga_depth_m: np.ndarray
    gt_depth_m: np.ndarray
    eval_valid: np.ndarray  # the pixels the metrics score
    scales: np.ndarray | None = None
    sml_depth_m: np.ndarray | None = None
    caption: str = ""

    @property
    def has_sml(self) -> bool:
        return self.sml_depth_m is not None


def inverse_depth(depth_m: np.ndarray) -> np.ndarray:
    """1/d in 1/m with 0 where there is no depth."""
    depth_m = np.asarray(depth_m, np.float64)
    out = np.zeros(depth_m.shape)
    positive = depth_m > 0
    out[positive] = 1.0 / depth_m[positive]
    return out


def signed_inverse_error_per_km(
    pred_depth_m: np.ndarray, gt_depth_m: np.ndarray, valid: np.ndarray
) -> np.ma.MaskedArray:
    """z* - z^ in 1/km (ground truth minus prediction, as in eval.metrics' units); masked outside ``valid``.

    Positive where the prediction is farther than the ground truth (drawn red), negative where it is closer (blue).
    """
    valid = np.asarray(valid, bool) & (np.asarray(gt_depth_m) > 0) & (np.asarray(pred_depth_m) > 0)
    error = np.zeros(np.shape(gt_depth_m))
    gt, pred = np.asarray(gt_depth_m, np.float64)[valid], np.asarray(pred_depth_m, np.float64)[valid]
    error[valid] = 1.0 / (M_TO_KM * gt) - 1.0 / (M_TO_KM * pred)
    return np.ma.masked_array(error, mask=~valid)


def _columns(has_sml: bool) -> list[str]:
    columns = [
        "RGB",
        "sparse",
        "scaffolding",
        "regressed scales",
        "GA depth",
        "SML depth",
        "ground truth",
        "GA error",
        "SML error",
    ]
    if not has_sml:
        columns = [c for c in columns if c not in ("regressed scales", "SML depth", "SML error")]
    return columns


def _robust_max(values: Sequence[np.ndarray], percentile: float, floor: float) -> float:
    finite = [np.abs(np.ma.compressed(np.ma.masked_invalid(v))) for v in values]
    finite = [v for v in finite if v.size]
    if not finite:
        return floor
    return max(float(np.percentile(np.concatenate(finite), percentile)), floor)


def pipeline_figure(frames: Sequence[FigureFrame], title: str = ""):
    """A matplotlib Figure with one row per frame in the paper's layout, with colour bars per row."""
    if not frames:
        raise ValueError("pipeline_figure needs at least one frame")
    has_sml = frames[0].has_sml
    columns = _columns(has_sml)
    height, width = frames[0].gt_depth_m.shape
    panel_w = 1.9
    panel_h = panel_w * height / width + 0.55
    fig = Figure(
        figsize=(panel_w * len(columns), panel_h * len(frames) + (0.4 if title else 0.0)), layout="constrained"
    )
    if title:
        fig.suptitle(title, fontsize=9)
    axes = np.asarray(fig.subplots(len(frames), len(columns), squeeze=False))
    for r, frame in enumerate(frames):
        row = dict(zip(columns, axes[r]))
        gt_inv = inverse_depth(frame.gt_depth_m)
        shown = gt_inv[frame.eval_valid] if np.any(frame.eval_valid) else gt_inv[gt_inv > 0]
        lo, hi = np.percentile(shown, [2, 98]) if shown.size else (0.0, 1.0)
        depth_norm = colors.Normalize(vmin=float(lo), vmax=float(max(hi, lo + 1e-6)))
        depth_cmap = _cmap(DEPTH_CMAP)

        row["RGB"].imshow(frame.rgb)
        sparse_ax = row["sparse"]
        sparse_ax.imshow(np.zeros((height, width)), cmap="gray", vmin=0, vmax=1)
        rows_, cols_ = np.nonzero(frame.sparse_depth_m > 0)
        sparse_ax.scatter(
            cols_,
            rows_,
            c=inverse_depth(frame.sparse_depth_m)[rows_, cols_],
            cmap=depth_cmap,
            norm=depth_norm,
            s=max(4.0, 6.0 * width / 640),
            linewidths=0,
        )
        sparse_ax.set_xlim(-0.5, width - 0.5)
        sparse_ax.set_ylim(height - 0.5, -0.5)
        sparse_ax.text(0.02, 0.02, f"{len(rows_)} points", color="white", fontsize=6, transform=sparse_ax.transAxes)

        scale_maps = [frame.scaffolding] + ([frame.scales] if has_sml else [])
        spread = _robust_max([m - 1.0 for m in scale_maps], 99.0, 1e-3)
        scale_norm = colors.TwoSlopeNorm(vcenter=1.0, vmin=1.0 - spread, vmax=1.0 + spread)
        scale_im = row["scaffolding"].imshow(frame.scaffolding, cmap=SCALE_CMAP, norm=scale_norm)
        if has_sml:
            row["regressed scales"].imshow(frame.scales, cmap=SCALE_CMAP, norm=scale_norm)

        depth_im = row["GA depth"].imshow(inverse_depth(frame.ga_depth_m), cmap=depth_cmap, norm=depth_norm)
        if has_sml:
            row["SML depth"].imshow(inverse_depth(frame.sml_depth_m), cmap=depth_cmap, norm=depth_norm)
        gt_shown = np.ma.masked_array(gt_inv, mask=gt_inv <= 0)
        row["ground truth"].imshow(gt_shown, cmap=depth_cmap, norm=depth_norm)

        errors = {"GA error": signed_inverse_error_per_km(frame.ga_depth_m, frame.gt_depth_m, frame.eval_valid)}
        if has_sml:
            errors["SML error"] = signed_inverse_error_per_km(frame.sml_depth_m, frame.gt_depth_m, frame.eval_valid)
        limit = _robust_max(list(errors.values()), 99.0, 1e-3)
        error_norm = colors.TwoSlopeNorm(vcenter=0.0, vmin=-limit, vmax=limit)
        error_cmap = _cmap(ERROR_CMAP, bad=INVALID_GREY)
        for key, error in errors.items():
            error_im = row[key].imshow(error, cmap=error_cmap, norm=error_norm)
            rms = float(np.sqrt(np.mean(np.ma.compressed(error) ** 2))) if error.count() else float("nan")
            row[key].text(
                0.02,
                0.02,
                f"iRMSE {rms:.2f}",
                fontsize=6,
                transform=row[key].transAxes,
                bbox={"facecolor": "white", "alpha": 0.7, "pad": 1, "linewidth": 0},
            )

        for c, (name, ax) in enumerate(row.items()):
            ax.set_xticks([])
            ax.set_yticks([])
            if r == 0:
                ax.set_title(name, fontsize=8)
        axes[r][0].set_ylabel(frame.caption or frame.name, fontsize=6)
        scale_axes = [row["scaffolding"]] + ([row["regressed scales"]] if has_sml else [])
        depth_axes = [row["GA depth"]] + ([row["SML depth"]] if has_sml else []) + [row["ground truth"]]
        error_axes = list(row[k] for k in errors)
        for image, group, label in (
            (depth_im, depth_axes, "inverse depth [1/m] (brighter = closer)"),
            (scale_im, scale_axes, "scale (1 = unchanged)"),
            (error_im, error_axes, "z* − ẑ [1/km] (red: farther than GT)"),
        ):
            bar = fig.colorbar(image, ax=group, location="bottom", shrink=0.9, aspect=30, pad=0.01)
            bar.ax.tick_params(labelsize=6)
            bar.set_label(label, fontsize=6)
    return fig


def _cmap(name: str, bad=None):
    cmap = colormaps[name]
    return cmap.with_extremes(bad=bad) if bad is not None else cmap


def save_figure(fig, path: str | os.PathLike, dpi: int = 150) -> Path:
    path = Path(path)
    with atomic_path(path) as tmp:  # the temporary name keeps the suffix: savefig picks the format from it
        fig.savefig(tmp, dpi=dpi)
    return path


# ------------------------------------------------------------------------------------------------ study plots


def error_vs_density_figure(
    series: dict[str, dict[str, list[tuple[float, float]]]], metric_label: str, title: str = ""
):
    """``series[pattern][method] = [(points per frame, error), ...]``: one line per pattern and method
    (GA dashed, GA+SML solid), error against density on a log x axis."""
    fig = Figure(figsize=(6.0, 4.0), layout="constrained")
    ax = fig.subplots()
    palette = _palette(len(series))
    for colour, (pattern, by_method) in zip(palette, series.items()):
        for method, points in by_method.items():
            points = sorted(p for p in points if np.isfinite(p[1]))
            if not points:
                continue
            x, y = zip(*points)
            ax.plot(
                x,
                y,
                marker="o",
                color=colour,
                linestyle="--" if method == "GA only" else "-",
                label=f"{pattern} · {method}",
            )
    ax.set_xscale("log")
    ax.xaxis.set_major_formatter(ticker.ScalarFormatter())
    ax.xaxis.set_minor_formatter(ticker.NullFormatter())
    ax.set_xlabel("sparse points per frame (mean)")
    ax.set_ylabel(metric_label)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    if title:
        ax.set_title(title, fontsize=9)
    return fig


def coverage_vs_error_figure(
    points: dict[str, dict[str, list[tuple[float, float]]]], metric_label: str, title: str = ""
):
    """``points[pattern][method] = [(hull coverage, error), ...]`` per frame: a scatter, GA hollow, GA+SML filled."""
    fig = Figure(figsize=(6.0, 4.0), layout="constrained")
    ax = fig.subplots()
    palette = _palette(len(points))
    for colour, (pattern, by_method) in zip(palette, points.items()):
        for method, values in by_method.items():
            values = [v for v in values if np.isfinite(v[1])]
            if not values:
                continue
            x, y = zip(*values)
            filled = method != "GA only"
            ax.scatter(
                x,
                y,
                s=14,
                color=colour if filled else "none",
                edgecolors=colour,
                linewidths=0.8,
                label=f"{pattern} · {method}",
            )
    ax.set_xlabel("convex-hull coverage of the sparse points (fraction of the image)")
    ax.set_ylabel(metric_label)
    ax.set_xlim(-0.02, 1.02)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    if title:
        ax.set_title(title, fontsize=9)
    return fig


def _palette(n: int):
    cmap = colormaps["tab10"]
    return [cmap(i % 10) for i in range(max(n, 1))]


def transfer_heatmap_figure(
    rows: Sequence[str],
    columns: Sequence[str],
    means: np.ndarray,
    sds: np.ndarray,
    failed: Sequence[bool] = (),
    title: str = "",
):
    """The transfer matrix: ``means[i, j]`` (iRMSE change against GA, %) of the SML trained on ``rows[i]`` and
    tested on ``columns[j]``, annotated mean +- sd; gains green, losses red, a test set where GA itself fails
    (``failed[j]``) grey and marked, since a change there says nothing."""
    from matplotlib.colors import TwoSlopeNorm
    from matplotlib.figure import Figure

    means = np.asarray(means, np.float64)
    sds = np.asarray(sds, np.float64)
    failed = list(failed) or [False] * len(columns)
    shown = np.where(np.array(failed)[None, :], np.nan, means)
    limit = float(np.nanmax(np.abs(shown))) if np.isfinite(shown).any() else 1.0
    limit = max(limit, 1.0)
    fig = Figure(figsize=(1.9 * len(columns) + 2.2, 0.75 * len(rows) + 2.2), layout="constrained")
    ax = fig.subplots()
    image = ax.imshow(
        np.ma.masked_invalid(shown), cmap=_cmap("RdYlGn_r", bad="0.85"), norm=TwoSlopeNorm(0.0, -limit, limit)
    )
    for i in range(len(rows)):
        for j in range(len(columns)):
            if failed[j]:
                text = "GA fails"
            elif not np.isfinite(means[i, j]):
                text = "—"
            else:
                text = f"{means[i, j]:+.1f} %" + (f"\n± {sds[i, j]:.1f}" if np.isfinite(sds[i, j]) else "")
            ax.text(j, i, text, ha="center", va="center", fontsize=8)
    ax.set_xticks(range(len(columns)), list(columns), fontsize=7)
    ax.set_yticks(range(len(rows)), list(rows), fontsize=8)
    ax.set_xlabel("tested on")
    ax.set_ylabel("trained on")
    fig.colorbar(image, ax=ax, shrink=0.8, label="iRMSE change against GA [%]")
    if title:
        ax.set_title(title, fontsize=9)
    return fig

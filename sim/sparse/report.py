"""Pictures of sparse depth: points over the RGB frames (coloured by depth) and the statistics plots.

Figures are built with matplotlib's object API on an Agg canvas (no pyplot state, no display needed) and
written atomically. matplotlib (about 0.6 s) is imported when a figure is made, not with the module: every
command that reads or writes a sparse set imports this module through ``sim.sparse.store``, and only a report
draws.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from visynth.base.io import atomic_path
from visynth.sim.sparse.sparsify import SparseFrame

if TYPE_CHECKING:
    from matplotlib.figure import Figure


def _figure(**kwargs) -> Figure:
    from matplotlib.figure import Figure

    return Figure(**kwargs)


def _save(fig: Figure, path: Path, dpi: int) -> Path:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    path = Path(path)
    FigureCanvasAgg(fig)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi)
    return path


def depth_range(frames: Sequence[SparseFrame]) -> tuple[float, float]:
    """The colour range shared by all overlays (2nd to 98th percentile of every point's depth)."""
    depths = np.concatenate([f.point_depth for f in frames]) if frames else np.zeros(0)
    depths = depths[depths > 0]
    if len(depths) == 0:
        return 0.1, 10.0
    lo, hi = np.percentile(depths, [2, 98])
    return float(lo), float(max(hi, lo * 1.01))


def overlay_figure(
    rgb: np.ndarray, frame: SparseFrame, vmin: float | None = None, vmax: float | None = None, cmap: str = "turbo"
) -> Figure:
    """The frame at its own resolution (100 px per inch) with its sparse points on top, coloured by depth
    (a log scale when the range spans a decade or more), and a colour bar to the right."""
    h, w = rgb.shape[:2]
    if vmin is None or vmax is None:
        vmin, vmax = depth_range([frame])
    fig_w, fig_h = w + 90, h + 24  # pixels at dpi 100: room for the colour bar and the title
    fig = _figure(figsize=(fig_w / 100, fig_h / 100))
    ax = fig.add_axes((0, 0, w / fig_w, h / fig_h))
    ax.imshow(rgb, interpolation="nearest")
    from matplotlib.colors import LogNorm, Normalize

    norm = LogNorm(vmin, vmax) if vmax >= 10 * vmin else Normalize(vmin, vmax)
    marker = max(4.0, w / 60.0)
    points = ax.scatter(
        frame.cols, frame.rows, c=frame.point_depth, s=marker, cmap=cmap, norm=norm, edgecolors="black", linewidths=0.3
    )
    ax.set_xlim(-0.5, w - 0.5)
    ax.set_ylim(h - 0.5, -0.5)
    ax.set_axis_off()
    fig.text(
        0.01,
        1 - 4 / fig_h,
        f"frame {frame.index}: {len(frame.ids)} points, coverage {frame.stats.coverage:.2f}",
        fontsize=8,
        va="top",
    )
    cax = fig.add_axes(((w + 12) / fig_w, 0.05, 12 / fig_w, 0.8 * h / fig_h))
    fig.colorbar(points, cax=cax, label="depth [m]")
    cax.tick_params(labelsize=7)
    return fig


def statistics_figure(frames: Sequence[SparseFrame]) -> Figure:
    """Per-frame points, coverage, nearest-neighbour distance, Clark–Evans ratio and depth error, and the
    depth histogram over all frames."""
    index = np.array([f.index for f in frames])
    series = {
        "points": [f.stats.points for f in frames],
        "coverage (convex hull / image)": [f.stats.coverage for f in frames],
        "mean nearest neighbour [px]": [f.stats.mean_nn_px for f in frames],
        "Clark–Evans ratio (1 = random)": [f.stats.clark_evans for f in frames],
    }
    fig = _figure(figsize=(12, 6.5), layout="constrained")
    axes = fig.subplots(2, 3)
    for ax, (title, values) in zip(axes.flat, series.items()):
        ax.plot(index, np.asarray(values, dtype=float), lw=1)
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("frame")
    axes.flat[3].axhline(1.0, color="grey", lw=0.8, ls="--")
    ax = axes.flat[4]
    ax.plot(index, [f.stats.abs_error_m for f in frames], lw=1, label="mean abs [m]")
    ax.plot(index, [f.stats.rel_error for f in frames], lw=1, label="mean rel")
    ax.set_title("depth error against ground truth", fontsize=9)
    ax.set_xlabel("frame")
    ax.legend(fontsize=8)
    ax = axes.flat[5]
    if frames:
        edges = np.asarray(frames[0].stats.depth_bins_m)
        counts = np.sum([f.stats.depth_histogram for f in frames], axis=0)
        ax.stairs(counts, edges, fill=True)
        ax.set_xscale("log")
    ax.set_title("depth histogram, all frames", fontsize=9)
    ax.set_xlabel("depth [m]")
    return fig


def write_report(
    out_dir: str | os.PathLike,
    frames: Sequence[SparseFrame],
    image_of: Callable[[int], np.ndarray],
    overlay_every: int = 10,
    dpi: int = 100,
) -> list[Path]:
    """``statistics.png`` plus ``overlay/<frame>.png`` for every ``overlay_every``-th frame;
    ``image_of(index)`` returns that frame's RGB. Returns the written paths."""
    out = Path(out_dir)
    written = [_save(statistics_figure(frames), out / "statistics.png", dpi)]
    vmin, vmax = depth_range(frames)
    for frame in frames[:: max(int(overlay_every), 1)]:
        written.append(
            _save(
                overlay_figure(image_of(frame.index), frame, vmin, vmax),
                out / "overlay" / f"{frame.index:06d}.png",
                dpi,
            )
        )
    return written

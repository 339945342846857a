"""Figures in the paper's row layout, the study plots, and the table writers."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from visynth.eval.figures import (
    ERROR_CMAP,
    FigureFrame,
    coverage_vs_error_figure,
    error_vs_density_figure,
    pipeline_figure,
    save_figure,
    signed_inverse_error_per_km,
)
from visynth.eval.tables import Column, Table, metric_columns, read_csv_rows

PAPER_ROW = [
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


def test_signed_error_is_gt_minus_prediction_in_per_km():
    gt = np.array([[1.0, 1.0, 2.0, 0.0]])
    pred = np.array([[2.0, 0.5, 2.0, 1.0]])
    valid = np.array([[True, True, True, True]])
    error = signed_inverse_error_per_km(pred, gt, valid)
    # 1/0.001 - 1/0.002 = 500 (prediction farther: positive, red); 1000 - 2000 = -1000 (closer: negative, blue)
    assert error[0, 0] == pytest.approx(500.0) and error[0, 1] == pytest.approx(-1000.0)
    assert error[0, 2] == 0.0
    assert bool(error.mask[0, 3]) and not error.mask[0, :3].any()  # no ground truth: masked (grey)


def _frame(rng, h=24, w=32, with_sml=True):
    gt = rng.uniform(1.0, 4.0, (h, w)).astype(np.float32)
    gt[0] = 0.0
    ga = (gt * 1.1).astype(np.float32)
    ga[0] = 3.0
    valid = gt > 0
    sparse = np.zeros_like(gt)
    sparse[5, 5], sparse[10, 20], sparse[20, 8] = gt[5, 5], gt[10, 20], gt[20, 8]
    return FigureFrame(
        name="f",
        rgb=rng.integers(0, 255, (h, w, 3), dtype=np.uint8),
        sparse_depth_m=sparse,
        scaffolding=np.ones((h, w), np.float32) * 1.05,
        ga_depth_m=ga,
        gt_depth_m=gt,
        eval_valid=valid,
        scales=np.full((h, w), 0.95, np.float32) if with_sml else None,
        sml_depth_m=(gt * 0.95).astype(np.float32) if with_sml else None,
    )


def test_pipeline_figure_has_the_paper_layout_and_centred_error_colours(tmp_path):
    rng = np.random.default_rng(0)
    frames = [_frame(rng), _frame(rng)]
    fig = pipeline_figure(frames, "title")
    panels = [ax for ax in fig.axes if ax.get_title() or ax.images or ax.collections]
    first_row = [ax.get_title() for ax in fig.axes[: len(PAPER_ROW)]]
    assert first_row == PAPER_ROW
    # 9 panels per row plus a depth, a scale and an error colour bar per row
    assert len(fig.axes) == 2 * len(PAPER_ROW) + 2 * 3
    assert len(panels) >= 2 * len(PAPER_ROW)
    row = dict(zip(PAPER_ROW, fig.axes[: len(PAPER_ROW)]))
    ga_error, sml_error = row["GA error"].images[0], row["SML error"].images[0]
    assert ga_error.cmap.name.startswith(ERROR_CMAP)
    norm = ga_error.norm
    assert norm.vcenter == 0.0 and norm.vmin == pytest.approx(-norm.vmax)
    assert sml_error.norm is norm  # GA and SML errors share one colour scale
    red, blue = ga_error.cmap(norm(norm.vmax)), ga_error.cmap(norm(norm.vmin))
    assert red[0] > red[2] and blue[2] > blue[0]  # positive (farther than GT) red, negative blue
    # GA is 1.1 x too far everywhere scored: positive error, red; the row without ground truth is masked.
    data = ga_error.get_array()
    assert bool(data.mask[0].all()) and float(data[1:].min()) > 0
    assert float(sml_error.get_array()[1:].max()) < 0  # SML 0.95 x: too close, blue
    depth_norms = {id(row[k].images[0].norm) for k in ("GA depth", "SML depth", "ground truth")}
    assert len(depth_norms) == 1  # one inverse-depth colour scale per row
    assert row["scaffolding"].images[0].norm.vcenter == 1.0
    path = save_figure(fig, tmp_path / "rows.png")
    assert path.stat().st_size > 0


def test_ga_only_figure_drops_the_sml_panels():
    fig = pipeline_figure([_frame(np.random.default_rng(1), with_sml=False)])
    titles = [ax.get_title() for ax in fig.axes if ax.get_title()]
    assert titles == [c for c in PAPER_ROW if c not in ("regressed scales", "SML depth", "SML error")]


def test_study_plots_draw_one_series_per_pattern_and_method():
    series = {
        "uniform": {"GA only": [(10, 50.0), (40, 45.0)], "GA+SML": [(10, 40.0), (40, 30.0)]},
        "vins": {"GA only": [(8, 60.0)], "GA+SML": [(8, float("nan"))]},
    }
    fig = error_vs_density_figure(series, "iRMSE [1/km]")
    lines = fig.axes[0].get_lines()
    assert len(lines) == 3  # the all-NaN series is left out
    styles = {line.get_label(): line.get_linestyle() for line in lines}
    assert styles["uniform · GA only"] == "--" and styles["uniform · GA+SML"] == "-"
    assert list(lines[0].get_xdata()) == [10, 40]
    scatter = coverage_vs_error_figure({"uniform": {"GA only": [(0.5, 1.0), (0.7, 2.0)]}}, "iRMSE")
    assert scatter.axes[0].collections[0].get_offsets().shape == (2, 2)


def test_tables_round_as_the_paper_and_keep_full_precision(tmp_path):
    table = Table("t", [Column("method", "method")] + metric_columns(("imae", "iabsrel")), notes=["a note"])
    table.add(method="GA only", imae=75.744999, iabsrel=0.10349)
    table.add(method="GA+SML", imae=float("nan"), iabsrel=None)
    markdown = table.to_markdown()
    assert "| GA only | 75.74 | 0.103 |" in markdown and "| GA+SML | — | — |" in markdown
    assert "iMAE [1/km]" in markdown and "- a note" in markdown
    paths = table.write(tmp_path, "r")
    rows = read_csv_rows(paths["csv"])
    assert float(rows[0]["imae"]) == 75.744999 and rows[1]["imae"] == ""
    payload = json.loads(paths["json"].read_text())
    assert payload["rows"][1]["imae"] is None and math.isclose(payload["rows"][0]["iabsrel"], 0.10349)


class _BrokenFigure:
    """A figure whose save writes half a file, then fails (a full disk, a killed backend)."""

    def savefig(self, path, dpi):
        with open(path, "wb") as f:
            f.write(b"\x89PNG half")
        raise OSError("disk full")


def test_figures_and_tables_are_written_through_base_io(tmp_path):
    with pytest.raises(OSError, match="disk full"):
        save_figure(_BrokenFigure(), tmp_path / "figure.png")
    assert list(tmp_path.iterdir()) == []  # base.io.atomic_path removed the half-written temporary file
    fig = error_vs_density_figure({"vins": {"ours": [(50, 0.2), (150, 0.1)]}}, "AbsRel")
    path = save_figure(fig, tmp_path / "density.png")
    assert path.read_bytes()[:4] == b"\x89PNG" and [p.name for p in tmp_path.iterdir()] == ["density.png"]

"""Metrics and protocols against values worked out by hand (the arithmetic is written beside each number)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from visynth.base.errors import InputError
from visynth.eval.metrics import METRIC_KEYS, average_metrics, compute_metrics
from visynth.eval.protocols import NYUV2, TARTANAIR, VOID, get_protocol

# Four pixels, metres.
PRED = np.array([[2.0, 1.0], [4.0, 0.5]])
GT = np.array([[1.0, 2.0], [4.0, 1.0]])
ALL = np.ones((2, 2), bool)


def test_compute_metrics_by_hand():
    m = compute_metrics(PRED, GT, ALL)
    assert set(m) == set(METRIC_KEYS)
    # errors d - g = +1, -1, 0, -0.5 m = +1000, -1000, 0, -500 mm
    assert m["mae"] == pytest.approx((1000 + 1000 + 0 + 500) / 4, abs=1e-9)  # 625 mm
    assert m["rmse"] == pytest.approx(math.sqrt((1000**2 + 1000**2 + 0 + 500**2) / 4), abs=1e-9)  # 750 mm
    # inverse depth 1/d = 0.5, 1, 0.25, 2 and 1/g = 1, 0.5, 0.25, 1 (1/m); differences -0.5, +0.5, 0, +1 1/m,
    # i.e. -500, +500, 0, +1000 1/km
    assert m["imae"] == pytest.approx((500 + 500 + 0 + 1000) / 4, abs=1e-9)  # 500 1/km
    assert m["irmse"] == pytest.approx(math.sqrt((500**2 + 500**2 + 0 + 1000**2) / 4), abs=1e-9)  # 612.37 1/km
    # |1/d - 1/g| / (1/g) = 0.5/1, 0.5/0.5, 0/0.25, 1/1 = 0.5, 1, 0, 1
    assert m["iabsrel"] == pytest.approx((0.5 + 1 + 0 + 1) / 4, abs=1e-12)  # 0.625
    # |d - g| / g = 1/1, 1/2, 0/4, 0.5/1
    assert m["absrel"] == pytest.approx((1 + 0.5 + 0 + 0.5) / 4, abs=1e-12)  # 0.5
    # max(d/g, g/d) = 2, 2, 1, 2: only the third is below 1.25
    assert m["delta1"] == pytest.approx(0.25, abs=1e-12)
    assert m["rmse"] == pytest.approx(750.0) and m["irmse"] == pytest.approx(612.3724356957945)


def test_units_scale_as_mm_and_per_km():
    # A 1 cm error at 1 m: 10 mm; inverse 1/1.01 - 1 = -0.00990099 1/m = -9.90099 1/km.
    m = compute_metrics(np.array([1.01]), np.array([1.0]), np.array([True]))
    assert m["mae"] == pytest.approx(10.0, rel=1e-9) and m["rmse"] == pytest.approx(10.0, rel=1e-9)
    assert m["imae"] == pytest.approx(1000 * (1 - 1 / 1.01), rel=1e-9)  # 9.90099 1/km
    assert m["iabsrel"] == pytest.approx(1 - 1 / 1.01, rel=1e-9)


def test_valid_mask_selects_pixels():
    pred = np.array([[2.0, 1.0, 123.0], [4.0, 0.5, 0.0]])  # the last column is invalid, even a 0 prediction
    gt = np.array([[1.0, 2.0, 7.0], [4.0, 1.0, 0.0]])
    valid = np.array([[True, True, False], [True, True, False]])
    assert compute_metrics(pred, gt, valid) == pytest.approx(compute_metrics(PRED, GT, ALL))


def test_average_is_over_images_not_pixels():
    first = compute_metrics(PRED, GT, ALL)  # MAE 625 mm over 4 pixels
    second = compute_metrics(np.array([1.1]), np.array([1.0]), np.array([True]))  # MAE 100 mm over 1 pixel
    empty = compute_metrics(np.ones(3), np.ones(3), np.zeros(3, bool))
    assert all(math.isnan(v) for v in empty.values())
    summary = average_metrics([first, second, empty])
    # per-image mean (625 + 100) / 2 = 362.5; a pixel-weighted mean would be (2500 + 100) / 5 = 520
    assert summary.means["mae"] == pytest.approx(362.5)
    assert summary.means["delta1"] == pytest.approx((0.25 + 1.0) / 2)
    assert (summary.n_images, summary.n_empty, summary.n_scored) == (3, 1, 2)
    assert all(math.isnan(v) for v in average_metrics([empty]).means.values())
    with pytest.raises(InputError, match="lack"):
        average_metrics([{"mae": 1.0}])


def test_bad_inputs_are_refused():
    with pytest.raises(InputError, match="NaN, inf or non-positive"):
        compute_metrics(np.array([np.nan, 1.0]), np.array([1.0, 1.0]), np.array([True, True]))
    with pytest.raises(InputError, match="ground truth has 1"):
        compute_metrics(np.array([1.0, 1.0]), np.array([0.0, 1.0]), np.array([True, True]))
    with pytest.raises(InputError, match="one shape"):
        compute_metrics(np.ones(3), np.ones(4), np.ones(4, bool))
    with pytest.raises(InputError, match="bool"):
        compute_metrics(np.ones(3), np.ones(3), np.ones(3))


def test_void_protocol_range_and_clamp():
    # Strict range 0.2 < g < 5.0.
    gt = np.array([[0.1, 0.2, 0.2001, 4.9999, 5.0, 6.0, 0.0]])
    np.testing.assert_array_equal(VOID.valid_mask(gt), [[False, False, True, True, False, False, False]])
    # Two pixels count (g = 1 and 4; g = 6 and g = 0 do not). Predictions 0.05 and 10 clamp to 0.1 and 8.0.
    pred = np.array([[0.05, 10.0], [3.0, 3.0]])
    gt = np.array([[1.0, 4.0], [6.0, 0.0]])
    m = VOID.evaluate(pred, gt)
    # errors 0.1 - 1 = -0.9 m = -900 mm, 8 - 4 = +4 m = +4000 mm
    assert m["mae"] == pytest.approx((900 + 4000) / 2)  # 2450 mm
    assert m["rmse"] == pytest.approx(math.sqrt((900**2 + 4000**2) / 2))  # 2899.14 mm
    # inverse: 1/0.1 - 1/1 = 9 1/m = 9000 1/km; 1/8 - 1/4 = -0.125 1/m = -125 1/km
    assert m["imae"] == pytest.approx((9000 + 125) / 2)  # 4562.5 1/km
    assert m["irmse"] == pytest.approx(math.sqrt((9000**2 + 125**2) / 2))
    # 9 / (1/1) = 9 and 0.125 / (1/4) = 0.5
    assert m["iabsrel"] == pytest.approx((9 + 0.5) / 2)


def test_extra_valid_mask_and_nan_predictions():
    gt = np.array([[1.0, 2.0]])
    m = VOID.evaluate(np.array([[1.5, 99.0]]), gt, valid=np.array([[True, False]]))
    assert m["mae"] == pytest.approx(500.0)  # only |1.5 - 1| = 0.5 m counts
    with pytest.raises(InputError, match="NaN"):
        VOID.evaluate(np.array([[np.nan, 2.0]]), gt)
    with pytest.raises(InputError, match="one shape"):
        VOID.evaluate(np.ones((2, 2)), gt)


def test_tartanair_protocol():
    gt = np.array([[45.0, 55.0, 0.15, 10.0]])
    pred = np.array([[100.0, 1.0, 1.0, 0.01]])
    # g = 45 counts (< 50), 55 and 0.15 do not; predictions 100 -> 80 and 0.01 -> 0.1
    m = TARTANAIR.evaluate(pred, gt)
    assert m["mae"] == pytest.approx((35_000 + 9_900) / 2)  # |80 - 45| = 35 m, |0.1 - 10| = 9.9 m
    assert m["imae"] == pytest.approx((abs(1000 / 80 - 1000 / 45) + abs(1000 / 0.1 - 1000 / 10)) / 2)


def test_nyuv2_protocol_scores_the_centre_crop():
    assert NYUV2.crop_box(480, 640) == (32, 448, 32, 608)  # KBNet's 416 x 576: (480-416)//2, (640-576)//2
    assert NYUV2.crop_box(416, 576) == (0, 416, 0, 576)
    gt = np.ones((480, 640))
    pred = np.full((480, 640), 1.25)  # 250 mm everywhere inside
    pred[:32, :] = pred[448:, :] = pred[:, :32] = pred[:, 608:] = 7.0  # the white border, not scored
    m = NYUV2.evaluate(pred, gt)
    assert m["mae"] == pytest.approx(250.0) and m["rmse"] == pytest.approx(250.0)
    assert NYUV2.valid_mask(gt).sum() == 416 * 576
    gt[100, 100] = 5.5  # beyond the 5 m range it shares with VOID
    assert NYUV2.valid_mask(gt).sum() == 416 * 576 - 1
    with pytest.raises(InputError, match="416 x 576"):
        NYUV2.valid_mask(np.ones((400, 600)))


def test_protocol_lookup():
    assert get_protocol("void") is VOID
    with pytest.raises(InputError, match="choices: void, nyuv2, tartanair, synthetic"):
        get_protocol("kitti")
    custom = get_protocol("synthetic", max_depth_m=10.0, max_pred_m=12.0, crop_hw=[20, 30])
    assert (custom.min_depth_m, custom.max_depth_m, custom.max_pred_m, custom.crop_hw) == (0.2, 10.0, 12.0, (20, 30))
    assert get_protocol("synthetic").max_depth_m == 50.0
    with pytest.raises(InputError, match="fixed by its source"):
        get_protocol("void", max_depth_m=10.0)
    with pytest.raises(InputError, match=r"synthetic protocol settings: unknown key\(s\) \[.max_depth.\]"):
        get_protocol("synthetic", max_depth=10.0)
    with pytest.raises(InputError, match="must be below"):
        get_protocol("synthetic", min_depth_m=5.0, max_depth_m=1.0)
    with pytest.raises(InputError, match="min_pred_m"):
        get_protocol("synthetic", min_pred_m=0.0)

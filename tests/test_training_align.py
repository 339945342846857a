import numpy as np
import pytest
import torch

from visynth.base.errors import InputError
from visynth.training import align
from visynth.training.align import AlignStatus


def _frame(rng, shape=(24, 32), n_points=40, scale=2.5, shift=0.3, noise=0.0):
    z = rng.uniform(0.1, 3.0, shape)
    mask = np.zeros(shape, bool)
    mask.flat[rng.choice(mask.size, n_points, replace=False)] = True
    target = np.where(mask, scale * z + shift + noise * rng.normal(size=shape), 0.0)
    return z, target, mask


def test_recovers_known_scale_and_shift():
    rng = np.random.default_rng(0)
    z, target, mask = _frame(rng, scale=2.5, shift=0.3)
    scale, shift = align.fit_scale_shift(z, target, mask)
    assert scale == pytest.approx(2.5, rel=1e-12)
    assert shift == pytest.approx(0.3, rel=1e-12)
    fit = align.fit_global_alignment(z.astype(np.float32), target.astype(np.float32), mask)
    assert fit.status == AlignStatus.OK and fit.n_points == 40
    assert float(fit.scale) == pytest.approx(2.5, rel=1e-5)


def test_equals_vi_depth_normal_equations_and_lstsq_on_noisy_data():
    rng = np.random.default_rng(1)
    z, target, mask = _frame(rng, noise=0.2)
    # VI-Depth compute_scale_and_shift_ls, written out.
    a00, a01, a11 = np.sum(mask * z * z), np.sum(mask * z), np.sum(mask)
    b0, b1 = np.sum(mask * z * target), np.sum(mask * target)
    det = a00 * a11 - a01 * a01
    expected = ((a11 * b0 - a01 * b1) / det, (-a01 * b0 + a00 * b1) / det)
    design = np.column_stack([z[mask], np.ones(mask.sum())])
    lstsq = np.linalg.lstsq(design, target[mask], rcond=None)[0]
    got = align.fit_scale_shift(z, target, mask)
    np.testing.assert_allclose(got, expected, rtol=1e-10)
    np.testing.assert_allclose(got, lstsq, rtol=1e-10)


def test_batched_numpy_and_torch_equal_per_frame():
    rng = np.random.default_rng(2)
    frames = [_frame(rng, scale=s, shift=t, noise=0.05) for s, t in ((1.0, 0.0), (3.0, -0.2), (0.5, 0.7))]
    z, target, mask = (np.stack(parts) for parts in zip(*frames))
    mask[1] = False  # one frame without points: flagged, identity
    batch = align.fit_global_alignment(z, target, mask)
    assert batch.scale.shape == (3,)
    for i in range(3):
        single = align.fit_global_alignment(z[i], target[i], mask[i])
        assert float(batch.scale[i]) == pytest.approx(float(single.scale), rel=1e-12)
        assert float(batch.shift[i]) == pytest.approx(float(single.shift), rel=1e-12, abs=1e-15)
        assert batch.status[i] == single.status
    assert batch.status.tolist() == [AlignStatus.OK, AlignStatus.TOO_FEW_POINTS, AlignStatus.OK]
    assert batch.counts() == {"OK": 2, "TOO_FEW_POINTS": 1, "SINGULAR": 0}

    fit_t = align.fit_global_alignment_torch(*(torch.from_numpy(a) for a in (z, target, mask)))
    np.testing.assert_allclose(fit_t.scale.numpy(), batch.scale, rtol=1e-12)
    np.testing.assert_allclose(fit_t.shift.numpy(), batch.shift, rtol=1e-12, atol=1e-15)
    assert fit_t.status.tolist() == batch.status.tolist()
    assert fit_t.n_points.tolist() == batch.n_points.tolist()

    # Leading batch dims of any rank.
    nested = align.fit_global_alignment(
        z.reshape(1, 3, *z.shape[1:]), target.reshape(1, 3, *z.shape[1:]), mask.reshape(1, 3, *z.shape[1:])
    )
    assert nested.scale.shape == (1, 3)
    np.testing.assert_allclose(nested.scale[0], batch.scale)


@pytest.mark.parametrize("n_points", [0, 1, 2])
def test_fewer_than_three_points_fall_back_to_identity(n_points):
    rng = np.random.default_rng(3)
    z, target, mask = _frame(rng, n_points=n_points)
    assert align.fit_scale_shift(z, target, mask) == (1.0, 0.0)
    fit = align.fit_global_alignment(z, target, mask)
    assert fit.status == AlignStatus.TOO_FEW_POINTS and bool(fit.fallback)
    fit_t = align.fit_global_alignment_torch(*(torch.from_numpy(a) for a in (z, target, mask)))
    assert int(fit_t.status) == AlignStatus.TOO_FEW_POINTS
    assert float(fit_t.scale) == 1.0 and float(fit_t.shift) == 0.0


def test_three_points_are_enough():
    z = np.zeros((4, 4))
    target = np.zeros((4, 4))
    mask = np.zeros((4, 4), bool)
    z[0, 0], z[1, 2], z[3, 3] = 1.0, 2.0, 4.0
    target[0, 0], target[1, 2], target[3, 3] = 0.5, 0.8, 1.4  # v = 0.3 z + 0.2
    mask[[0, 1, 3], [0, 2, 3]] = True
    scale, shift = align.fit_scale_shift(z, target, mask)
    assert (scale, shift) == (pytest.approx(0.3), pytest.approx(0.2))


def test_all_points_with_one_z_are_singular():
    rng = np.random.default_rng(4)
    z, target, mask = _frame(rng)
    z[mask] = 1.7
    fit = align.fit_global_alignment(z, target, mask)
    assert fit.status == AlignStatus.SINGULAR
    assert (float(fit.scale), float(fit.shift)) == (1.0, 0.0)
    fit_t = align.fit_global_alignment_torch(*(torch.from_numpy(a) for a in (z, target, mask)))
    assert int(fit_t.status) == AlignStatus.SINGULAR and float(fit_t.scale) == 1.0


def test_target_outside_the_mask_is_never_read():
    rng = np.random.default_rng(5)
    z, target, mask = _frame(rng)
    with np.errstate(divide="ignore"):
        target = np.where(mask, target, 1.0 / np.zeros_like(target))  # 1/0 = inf where there is no point
    assert align.fit_scale_shift(z, target, mask) == (pytest.approx(2.5), pytest.approx(0.3))
    fit_t = align.fit_global_alignment_torch(*(torch.from_numpy(a) for a in (z, target, mask)))
    assert float(fit_t.scale) == pytest.approx(2.5)


def test_bad_input_raises_input_error():
    rng = np.random.default_rng(6)
    z, target, mask = _frame(rng)
    with pytest.raises(InputError, match="same shape"):
        align.fit_scale_shift(z, target[:, :-1], mask[:, :-1])
    bad = z.copy()
    bad[3, 3] = np.nan
    with pytest.raises(InputError, match="pred .* NaN/inf"):
        align.fit_scale_shift(bad, target, mask)
    bad = target.copy()
    bad[mask.nonzero()[0][0], mask.nonzero()[1][0]] = np.inf
    with pytest.raises(InputError, match="target .* NaN/inf"):
        align.fit_scale_shift(z, bad, mask)
    with pytest.raises(InputError, match="mask"):
        align.fit_scale_shift(z, target, mask * 2)
    with pytest.raises(InputError, match="one H x W frame"):
        align.fit_scale_shift(z[None], target[None], mask[None])
    zt, tt, mt = (torch.from_numpy(a) for a in (z, target, mask))
    with pytest.raises(InputError, match="same shape"):
        align.fit_global_alignment_torch(zt, tt[:, :-1], mt)
    with pytest.raises(InputError, match="pred .* NaN/inf"):
        align.fit_global_alignment_torch(torch.full_like(zt, float("nan")), tt, mt)


def test_apply_clamps_to_the_prediction_range():
    pred = np.array([[[0.0, 1.0], [2.0, 100.0]], [[0.0, 1.0], [2.0, 3.0]]], np.float32)
    out = align.apply_scale_shift(pred, np.array([1.0, 2.0]), np.array([0.0, 0.1]))
    assert out.dtype == np.float32
    # VOID: depth 0.1 .. 8 m -> inverse depth 0.125 .. 10 1/m.
    np.testing.assert_allclose(out[0], [[0.125, 1.0], [2.0, 10.0]])
    np.testing.assert_allclose(out[1], [[0.125, 2.1], [4.1, 6.1]], rtol=1e-6)
    out_t = align.apply_scale_shift_torch(torch.from_numpy(pred), torch.tensor([1.0, 2.0]), torch.tensor([0.0, 0.1]))
    np.testing.assert_allclose(out_t.numpy(), out, rtol=1e-6)
    wide = align.apply_scale_shift(pred[0], 1.0, 0.0, align.TARTANAIR_PREDICTION_RANGE)
    np.testing.assert_allclose(wide, [[1 / 80.0, 1.0], [2.0, 10.0]])


def test_global_align_end_to_end_on_metric_sparse_depth():
    rng = np.random.default_rng(7)
    true_depth = rng.uniform(0.5, 4.0, (30, 40))
    z = (1.0 / true_depth - 0.05) / 0.4  # affine-distorted inverse depth from a monocular model
    sparse = np.zeros_like(true_depth)
    idx = rng.choice(sparse.size, 60, replace=False)
    sparse.flat[idx] = true_depth.flat[idx]
    sparse.flat[idx[:5]] = 7.0  # beyond VOID's valid 0.2 .. 5 m: dropped, as VI-Depth does
    inverse, valid = align.sparse_inverse_depth(sparse)
    assert valid.sum() == 55 and np.all(inverse[~valid] == 0)
    np.testing.assert_allclose(inverse[valid], 1.0 / sparse[valid], rtol=1e-6)
    aligned, fit = align.global_align(z, inverse, valid)
    assert float(fit.scale) == pytest.approx(0.4, rel=1e-5) and float(fit.shift) == pytest.approx(0.05, rel=1e-4)
    np.testing.assert_allclose(aligned, 1.0 / true_depth, rtol=1e-5)


def test_sparse_inverse_depth_validity_and_errors():
    depth = np.array([[0.0, 0.2, 0.3], [5.0, 4.9, 1.0]])
    validity = np.array([[1, 1, 1], [1, 1, 0]])
    inverse, valid = align.sparse_inverse_depth(depth, validity)
    assert valid.tolist() == [[False, False, True], [False, True, False]]  # strictly inside 0.2 .. 5
    with pytest.raises(InputError, match="NaN/inf"):
        align.sparse_inverse_depth(np.array([[np.nan, 1.0]]))
    with pytest.raises(InputError, match="validity map"):
        align.sparse_inverse_depth(depth, validity[:, :2])
    with pytest.raises(InputError, match="min_depth < max_depth"):
        align.DepthRange(5.0, 1.0)


def test_huber_variant_ignores_gross_outliers():
    rng = np.random.default_rng(8)
    z, target, mask = _frame(rng, n_points=80, scale=1.5, shift=0.2)
    rows, cols = np.nonzero(mask)
    target[rows[:20], cols[:20]] += rng.uniform(1.0, 3.0, 20)  # 25 % bad tracks
    plain = align.fit_global_alignment(z, target, mask)
    robust = align.fit_scale_shift_huber(z, target, mask)
    assert abs(float(plain.scale) - 1.5) > 0.05  # least squares is pulled away ...
    assert float(robust.scale) == pytest.approx(1.5, rel=1e-4)  # ... the robust fit is not
    assert float(robust.shift) == pytest.approx(0.2, rel=1e-3)
    few = align.fit_scale_shift_huber(z, target, np.zeros_like(mask))
    assert few.status == AlignStatus.TOO_FEW_POINTS and float(few.scale) == 1.0

import math

import pytest
import torch

from visynth.base.errors import InputError
from visynth.training.losses import gradient_matching, l1_inverse_depth, sml_loss


def _example():
    """pred = 0; target [[1, 2, 4], [1, 1, inf]] with the inf pixel invalid (no ground truth)."""
    target = torch.tensor([[[1.0, 2.0, 4.0], [1.0, 1.0, math.inf]]])
    mask = torch.tensor([[[True, True, True], [True, True, False]]])
    return torch.zeros_like(target), target, mask


def test_hand_computed_example():
    pred, target, mask = _example()
    # L1: (1 + 2 + 4 + 1 + 1) / 5 valid pixels.
    assert l1_inverse_depth(pred, target, mask).item() == pytest.approx(9 / 5)
    # Residual R = [[-1, -2, -4], [-1, -1, .]].
    # Level 0: x-differences 1, 2 (row 0), 0 (row 1; the pair with the invalid pixel is skipped);
    #          y-differences 0, 1 (column 2 is skipped): (3 + 1) / 5 = 0.8.
    assert gradient_matching(pred, target, mask, scales=1).item() == pytest.approx(0.8)
    # Level 1 (stride 2): [[-1, -4]], M = 2: 3 / 2 = 1.5.  Level 2 (stride 4): [[-1]], no pairs: 0.
    assert gradient_matching(pred, target, mask).item() == pytest.approx((0.8 + 1.5 + 0.0) / 3)
    terms = sml_loss(pred, target, mask)
    assert terms.total.item() == pytest.approx(9 / 5 + 0.5 * 2.3 / 3)
    assert terms.depth.item() == pytest.approx(9 / 5) and terms.gradient.item() == pytest.approx(2.3 / 3)


def test_reduction_is_over_all_valid_pixels_of_the_batch():
    pred = torch.zeros(2, 2, 2)
    target = torch.tensor([[[1.0, 1.0], [1.0, 1.0]], [[3.0, 9.0], [9.0, 9.0]]])
    mask = torch.tensor([[[True, True], [True, True]], [[True, False], [False, False]]])
    # (4 * 1 + 3) / 5, not the mean of per-image means (1 + 3) / 2.
    assert l1_inverse_depth(pred, target, mask).item() == pytest.approx(7 / 5)


def test_gradient_term_ignores_a_constant_offset_but_l1_does_not():
    target = torch.rand(2, 16, 16) + 0.5
    mask = torch.rand(2, 16, 16) > 0.3
    pred = target + 0.25
    assert gradient_matching(pred, target, mask).item() == pytest.approx(0.0, abs=1e-7)
    assert l1_inverse_depth(pred, target, mask).item() == pytest.approx(0.25, rel=1e-5)


def test_channel_dim_float_mask_and_gradients():
    pred, target, mask = _example()
    pred = pred[:, None].clone().requires_grad_(True)
    terms = sml_loss(pred, target[:, None], mask[:, None].float())
    assert terms.total.item() == pytest.approx(9 / 5 + 0.5 * 2.3 / 3)
    terms.total.backward()
    assert torch.isfinite(pred.grad).all()
    assert pred.grad[0, 0, 1, 2].item() == 0.0  # the invalid pixel gets no gradient
    # Hand value at pixel (0, 0): d|R|/dpred = sign(-1) / 5 from L1; from the gradient term, level 0:
    # pairs (0,0)-(0,1): d|R01 - R00| / dR00 = -sign(-1) = +1; (0,0)-(1,0): R10 - R00 = 0 -> sign 0;
    # level 1: pair (0,0)-(0,2): +1, over M = 2. Gradient term: (1/5 + 1/2) / 3, weighted by 0.5.
    assert pred.grad[0, 0, 0, 0].item() == pytest.approx(-1 / 5 + 0.5 * (1 / 5 + 1 / 2) / 3)


def test_no_valid_pixel_gives_zero_that_backpropagates():
    pred = torch.rand(1, 8, 8, requires_grad=True)
    target = torch.full((1, 8, 8), math.inf)
    terms = sml_loss(pred, target, torch.zeros(1, 8, 8, dtype=torch.bool))
    assert terms.total.item() == 0.0
    terms.total.backward()
    assert torch.all(pred.grad == 0)


def test_half_precision_inputs_are_summed_in_float32():
    target = torch.full((1, 64, 64), 300.0, dtype=torch.float16)
    pred = torch.zeros_like(target)
    mask = torch.ones(1, 64, 64, dtype=torch.bool)
    loss = l1_inverse_depth(pred, target, mask)  # 4096 * 300 overflows float16
    assert loss.dtype == torch.float32 and loss.item() == pytest.approx(300.0)


def test_bad_shapes_raise_input_error():
    pred, target, mask = _example()
    with pytest.raises(InputError, match="same shape"):
        sml_loss(pred, target[:, :1], mask)
    with pytest.raises(InputError, match="one channel"):
        sml_loss(torch.zeros(1, 2, 3, 3), torch.zeros(1, 2, 3, 3), torch.ones(1, 2, 3, 3))
    with pytest.raises(InputError, match="at least 1 scale"):
        gradient_matching(pred, target, mask, scales=0)

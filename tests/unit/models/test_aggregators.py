"""Temporal aggregators: the values of max and mean by hand, duplicates, and the contract for any draw."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from bevlab.models import MaskedMax, MaskedMean, ReferenceOnly
from bevlab.testing import check_aggregator


@st.composite
def clips(draw, max_frames: int = 5):
    b = draw(st.integers(1, 2))
    t = draw(st.integers(1, max_frames))
    c = draw(st.integers(1, 3))
    h, w = draw(st.integers(1, 4)), draw(st.integers(1, 4))
    seed = draw(st.integers(0, 2**31 - 1))
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(b, t, c, h, w, generator=g, dtype=torch.float64) * 10 - 3  # signed, mostly negative
    mask = torch.rand(b, t, 1, h, w, generator=g) < draw(st.floats(0.0, 1.0))
    perm = torch.randperm(t, generator=g)
    return x, mask, perm


@settings(max_examples=60, deadline=None)
@given(clips(), st.integers(0, 4))
def test_max_invariant_to_duplicated_frames(clip, which):
    x, mask, _ = clip
    j = which % x.shape[1]
    dup_x = torch.cat([x, x[:, j : j + 1]], dim=1)
    dup_mask = torch.cat([mask, mask[:, j : j + 1]], dim=1)
    assert torch.equal(MaskedMax()(x, mask), MaskedMax()(dup_x, dup_mask))


@settings(max_examples=60, deadline=None)
@given(clips())
def test_mean_is_the_average_over_exactly_the_frames_that_see_each_cell(clip):
    x, mask, _ = clip
    out = MaskedMean()(x, mask).numpy()
    xn, mn = x.numpy(), mask.numpy()
    b, t, c, h, w = xn.shape
    for i in range(b):
        for y in range(h):
            for z in range(w):
                seen = [n for n in range(t) if mn[i, n, 0, y, z]]
                expected = np.mean([xn[i, n, :, y, z] for n in seen], axis=0) if seen else np.zeros(c)
                np.testing.assert_allclose(out[i, :, y, z], expected, rtol=1e-12, atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(clips())
def test_max_is_the_maximum_over_the_frames_that_see_each_cell(clip):
    x, mask, _ = clip
    out = MaskedMax()(x, mask)
    inf = torch.tensor(float("-inf"), dtype=x.dtype)
    expected = torch.where(mask, x, inf).amax(1)
    seen = mask.any(1).expand_as(expected)
    assert torch.equal(out[seen], expected[seen])  # negative features stay negative (no multiply-by-0)
    assert torch.equal(out[~seen], torch.zeros_like(out[~seen]))


@settings(max_examples=30, deadline=None)
@given(clips())
def test_max_gradients_are_those_of_the_masked_copy(clip):
    """The additive-bias MaskedMax trains like ``masked_fill(-inf).amax``: same values, same gradients."""
    x, mask, _ = clip
    a, b = x.clone().requires_grad_(), x.clone().requires_grad_()
    weights = torch.randn(x.shape[0], *x.shape[2:], dtype=x.dtype)
    (MaskedMax()(a, mask) * weights).sum().backward()
    masked = b.masked_fill(~mask, float("-inf")).amax(1)
    (torch.where(mask.any(1), masked, torch.zeros((), dtype=x.dtype)) * weights).sum().backward()
    assert torch.equal(a.grad, b.grad)


@settings(max_examples=30, deadline=None)
@given(st.sampled_from([MaskedMax, MaskedMean]), st.integers(0, 2**31 - 1), st.integers(1, 4))
def test_the_contract_holds_for_any_draw(agg, seed, channels):
    """The generic rules (shapes, symmetry, masking, gradients) are bevlab.testing.check_aggregator's."""
    check_aggregator(agg, channels, seed=seed, frames=(1, 4))


def test_reference_only_takes_one_frame():
    x = torch.randn(2, 1, 3, 4, 4)
    mask = torch.rand(2, 1, 1, 4, 4) < 0.5
    out = ReferenceOnly()(x, mask)
    assert torch.equal(out, torch.where(mask[:, 0], x[:, 0], torch.zeros(())))
    assert ReferenceOnly.reference_only and not MaskedMax.reference_only
    with pytest.raises(ValueError, match="reference frame only"):
        ReferenceOnly()(torch.randn(2, 3, 3, 4, 4), torch.ones(2, 3, 1, 4, 4, dtype=torch.bool))
    with pytest.raises(ValueError, match="expected x b t c h w and mask b t 1 h w"):
        MaskedMax()(torch.randn(2, 3, 3, 4, 4), torch.ones(2, 3, 4, 4, dtype=torch.bool))


@settings(max_examples=40, deadline=None)
@given(clips())
def test_max_at_inference_equals_the_autograd_path_in_both_memory_formats(clip):
    x, mask, _ = clip
    weights = torch.randn(x.shape[0], *x.shape[2:], dtype=x.dtype)
    grads = []
    for frames in (x, x.permute(0, 1, 3, 4, 2).contiguous().permute(0, 1, 4, 2, 3)):  # channels-last frames
        with_grad = frames.clone().requires_grad_()
        expected = MaskedMax()(with_grad, mask)
        (expected * weights).sum().backward()
        grads.append(with_grad.grad)
        with torch.inference_mode():
            assert torch.equal(MaskedMax()(frames, mask), expected.detach())
    assert torch.equal(grads[0], grads[1])

"""Focal loss against hand-computed values; class weights from frequencies; the multi-term objective's
weights."""

from __future__ import annotations

import logging
import math

import pytest
import torch

from bevlab.losses import (
    BEVSegmentationLoss,
    ClassWeights,
    LossWeights,
    alpha_from_frequencies,
    class_weights_from_frequencies,
    focal_loss,
    positive_weights_from_frequencies,
)
from bevlab.models.network import BEVNetOutput


def by_hand(
    logit: float, target: int, alpha: float | None, gamma: float = 2.0, negative: float | None = None
) -> float:
    """Focal loss of one element; ``alpha`` weighs a positive, ``negative`` (default ``1 - alpha``) a
    negative."""
    p = 1 / (1 + math.exp(-logit))
    p_t = p if target else 1 - p
    if alpha is None:
        a_t = 1.0
    else:
        a_t = alpha if target else (1 - alpha if negative is None else negative)
    return -a_t * (1 - p_t) ** gamma * math.log(p_t)


def test_focal_loss_matches_the_formula():
    logits = torch.tensor([[[[2.0, -1.0]], [[0.5, -3.0]]]], dtype=torch.float64)  # 1 2 1 2
    targets = torch.tensor([[[[1, 0]], [[0, 1]]]], dtype=torch.bool)
    weight = torch.tensor([[[[1.0, 0.25]]]], dtype=torch.float64)  # 1 1 1 2, broadcast over classes
    alpha = torch.tensor([0.7, 0.2], dtype=torch.float64)
    got = focal_loss(logits, targets, weight, ClassWeights(alpha, 1 - alpha), gamma=2.0)
    terms = [
        (1.0, by_hand(2.0, 1, 0.7)),
        (0.25, by_hand(-1.0, 0, 0.7)),
        (1.0, by_hand(0.5, 0, 0.2)),
        (0.25, by_hand(-3.0, 1, 0.2)),
    ]
    expected = sum(w * v for w, v in terms) / sum(w for w, _ in terms)
    assert got.item() == pytest.approx(expected, rel=1e-10)
    no_alpha = focal_loss(logits, targets, weight, None, gamma=0.0)  # gamma 0, no alpha: weighted BCE
    bce = torch.nn.functional.binary_cross_entropy_with_logits(logits, targets.double(), reduction="none")
    w = weight.expand_as(bce)
    assert no_alpha.item() == pytest.approx(float((bce * w).sum() / w.sum()), rel=1e-10)


def test_focal_loss_weighs_positives_and_negatives_by_class():
    logits = torch.tensor([[[[2.0, -1.0]], [[0.5, -3.0]]]], dtype=torch.float64)  # 1 2 1 2
    targets = torch.tensor([[[[1, 0]], [[0, 1]]]], dtype=torch.bool)
    weight = torch.ones(1, 1, 1, 2, dtype=torch.float64)
    cw = ClassWeights(torch.tensor([3.0, 10.0]), torch.tensor([1.0, 0.5]))
    got = focal_loss(logits, targets, weight, cw, gamma=2.0)
    expected = (
        by_hand(2.0, 1, 3.0)
        + by_hand(-1.0, 0, 3.0, negative=1.0)
        + by_hand(0.5, 0, 10.0, negative=0.5)
        + by_hand(-3.0, 1, 10.0)
    ) / 4
    assert got.item() == pytest.approx(expected, rel=1e-10)


def test_focal_loss_with_nothing_to_learn_is_zero_and_differentiable():
    logits = torch.randn(1, 2, 3, 3, requires_grad=True)
    loss = focal_loss(logits, torch.zeros(1, 2, 3, 3, dtype=torch.bool), torch.zeros(1, 1, 3, 3))
    loss.backward()
    assert loss.item() == 0 and torch.equal(logits.grad, torch.zeros_like(logits))


def test_alpha_from_frequencies(caplog):
    names = ("a", "b", "c")
    alpha = alpha_from_frequencies(names, {"a": 0.5, "b": 0.01, "c": 0.9}, power=1.0, limits=(0.0, 1.0))
    assert alpha.tolist() == pytest.approx([0.5, 0.99, 0.1])
    sqrt = alpha_from_frequencies(names, [0.5, 0.2, 0.9])  # odds sqrt((1 - f) / f)
    assert sqrt.tolist() == pytest.approx([0.5, 2 / 3, 0.25], abs=1e-6)
    assert alpha_from_frequencies(names, [0.5, 1e-9, 0.9]).tolist()[1] == pytest.approx(0.95)  # clamped
    with caplog.at_level(logging.WARNING, logger="bevlab.losses"):
        assert alpha_from_frequencies(names, None).tolist() == [0.5, 0.5, 0.5]
        assert alpha_from_frequencies(names, {"a": 0.1}).tolist()[1:] == [0.5, 0.5]
    assert "no class frequencies" in caplog.text and "no class frequency for b, c" in caplog.text
    with pytest.raises(ValueError, match="2 values for 3 classes"):
        alpha_from_frequencies(names, [0.1, 0.2])
    with pytest.raises(ValueError, match=r"class_frequencies\['a'\] must be a fraction"):
        alpha_from_frequencies(names, {"a": 2.0, "b": 0.1, "c": 0.1})


def test_positive_weights_grow_as_classes_get_rarer(caplog):
    names = ("drivable", "crossing", "car", "pedestrian")
    freqs = {"drivable": 0.4, "crossing": 0.04, "car": 0.01, "pedestrian": 1e-5}
    w = positive_weights_from_frequencies(names, freqs, power=0.5, max_weight=40.0)
    # (f_max / f) ** 0.5: 1, sqrt(10), sqrt(40), sqrt(40000) = 200 -> capped at 40
    assert w.tolist() == pytest.approx([1.0, math.sqrt(10), math.sqrt(40), 40.0], rel=1e-6)
    assert positive_weights_from_frequencies(names, freqs, power=0.0).tolist() == [1.0] * 4
    full = positive_weights_from_frequencies(names, freqs, power=1.0, max_weight=1e9)
    # power 1: every class's positives weigh as much in total as the most frequent class's
    totals = [wc * freqs[n] for wc, n in zip(full.tolist(), names, strict=True)]
    assert totals == pytest.approx([0.4] * 4, rel=1e-4)
    with caplog.at_level(logging.WARNING, logger="bevlab.losses"):
        assert positive_weights_from_frequencies(names, None).tolist() == [1.0] * 4
        assert positive_weights_from_frequencies(names, {"drivable": 0.1, "car": 0.001}).tolist() == (
            pytest.approx([1.0, 1.0, 100**0.6, 1.0])
        )
    assert "no class frequency for crossing, pedestrian" in caplog.text
    with pytest.raises(ValueError, match="max_weight >= 1"):
        positive_weights_from_frequencies(names, freqs, max_weight=0.5)


def test_class_weighting_schemes():
    names, freqs = ("a", "b"), {"a": 0.5, "b": 0.02}
    frequency = class_weights_from_frequencies("frequency", names, freqs)
    assert frequency.positive.tolist() == pytest.approx([1.0, 25**0.6], rel=1e-6)  # default power 0.6
    assert frequency.negative.tolist() == [1.0, 1.0]
    balance = class_weights_from_frequencies("balance", names, freqs)
    alpha = alpha_from_frequencies(names, freqs, power=0.5)
    assert torch.equal(balance.positive, alpha) and torch.allclose(balance.negative, 1 - alpha)
    assert class_weights_from_frequencies("none", names, freqs) is None
    with pytest.raises(ValueError, match="class weighting must be one of"):
        class_weights_from_frequencies("inverse", names, freqs)


def _bev_batch():
    """One sample, 2 static classes + occlusion on a 1 x 4 grid: cells visible, occluded, outside FOV,
    invalid."""
    labels = torch.tensor([[[[1, 0, 1, 1]], [[0, 1, 0, 0]], [[0, 1, 0, 0]]]], dtype=torch.bool)
    return {
        "labels": labels,
        "fov": torch.tensor([[[1, 1, 0, 1]]], dtype=torch.bool),
        "visible": torch.tensor([[[1, 0, 0, 1]]], dtype=torch.bool),
        "valid": torch.tensor([[[1, 1, 1, 0]]], dtype=torch.bool),
        "ref_index": torch.tensor([0]),
    }


def test_bev_term_down_weights_occluded_cells_but_not_the_occlusion_map():
    batch = _bev_batch()
    logits = torch.tensor(
        [[[[0.3, -0.2, 5.0, 5.0]], [[-1.0, 0.4, 5.0, 5.0]], [[0.1, 0.9, 5.0, 5.0]]]], dtype=torch.float64
    )
    loss = BEVSegmentationLoss(2, 0, True, class_weights=None, gamma=2.0, occluded_weight=0.1)
    terms = loss(BEVNetOutput(logits, None, None, torch.zeros(1, 1, dtype=torch.long)), batch)
    # cell 0 visible (w 1), cell 1 occluded (0.1 for static classes, 1 for occlusion), cells 2-3 ignored
    parts = [
        (1.0, by_hand(0.3, 1, None)),
        (0.1, by_hand(-0.2, 0, None)),
        (1.0, by_hand(-1.0, 0, None)),
        (0.1, by_hand(0.4, 1, None)),
        (1.0, by_hand(0.1, 0, None)),
        (1.0, by_hand(0.9, 1, None)),
    ]
    expected = sum(w * v for w, v in parts) / sum(w for w, _ in parts)
    assert terms["bev"].item() == pytest.approx(expected, rel=1e-10)
    assert terms["loss"].item() == pytest.approx(expected, rel=1e-10)  # no image terms without image outputs
    fov_setting = BEVSegmentationLoss(2, 0, True, occluded_weight=1.0)(
        BEVNetOutput(logits, None, None, torch.zeros(1, 1, dtype=torch.long)), batch
    )
    assert fov_setting["bev"].item() == pytest.approx(sum(v for _, v in parts) / len(parts), rel=1e-10)


def test_image_terms_and_their_weights():
    from bevlab.testing import random_clip

    names = ("drivable_area", "walkway", "car", "occlusion")
    batch = random_clip(2, 3, (32, 48), None, names, seed=1)
    g = torch.Generator().manual_seed(0)
    out = BEVNetOutput(
        torch.randn(2, 4, 196, 200, generator=g),
        torch.randn(2, 2, 3, 8, 12, generator=g),  # two frames encoded, 2 static + occlusion
        torch.randn(2, 1, 8, 12, generator=g),
        torch.tensor([[0, 2], [1, 2]]),
    )
    weights = LossWeights(bev=1.0, image_static=2.0, image_objects=20.0, image_occlusion=0.5)
    terms = BEVSegmentationLoss(2, 1, True, weights=weights)(out, batch)
    assert set(terms) == {"bev", "image_static", "image_objects", "image_occlusion", "loss"}
    total = (
        terms["bev"]
        + 2 * terms["image_static"]
        + 20 * terms["image_objects"]
        + 0.5 * terms["image_occlusion"]
    )
    assert terms["loss"].item() == pytest.approx(total.item())
    # the static term reads the labels of exactly the encoded frames
    labels = batch["image_labels"][torch.tensor([[0], [1]]), out.frames].flatten(0, 1)
    mask = batch["image_mask"][torch.tensor([[0], [1]]), out.frames].flatten(0, 1).float()
    logits = torch.nn.functional.interpolate(
        out.image_static.flatten(0, 1), size=labels.shape[-2:], mode="bilinear", align_corners=False
    )
    occluded = labels[:, 3:4]
    expected = focal_loss(logits[:, :2], labels[:, :2], torch.where(occluded, 0.1, 1.0) * mask)
    assert terms["image_static"].item() == pytest.approx(expected.item(), rel=1e-6)
    with pytest.raises(ValueError, match="occluded_weight must be in"):
        BEVSegmentationLoss(2, 1, True, occluded_weight=2.0)

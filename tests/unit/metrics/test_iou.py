"""The IoU protocol against hand-computed counts (dataset-level sums, regions, thresholds, missing
classes)."""

from __future__ import annotations

import math

import pytest
import torch
from rich.console import Console

from bevlab.data.protocol import OCCLUSION, STATIC_CLASSES
from bevlab.metrics import BEVIoU, class_thresholds, iou_table


def logit(p: float) -> float:
    return math.log(p / (1 - p))


def _sample(pred: list[list[float]], truth: list[list[int]], fov, visible, valid):
    """One sample of K classes on a 1 x n grid: probabilities, truth, masks."""
    p = torch.tensor(pred, dtype=torch.float64).clamp(1e-6, 1 - 1e-6)
    return (
        torch.logit(p)[None, :, None, :],
        torch.tensor(truth, dtype=torch.bool)[None, :, None, :],
        torch.tensor([fov], dtype=torch.bool)[:, None, :],
        torch.tensor([visible], dtype=torch.bool)[:, None, :],
        torch.tensor([valid], dtype=torch.bool)[:, None, :],
    )


def test_dataset_level_sums_not_a_mean_of_images():
    m = BEVIoU(["a"])
    # image 1: TP 1, FP 0, FN 0 (IoU 1); image 2: TP 1, FP 3, FN 0 (IoU 0.25); dataset: 2 / 5, not 0.625
    m.update(*_sample([[0.9, 0.1, 0.1, 0.1]], [[1, 0, 0, 0]], [1, 1, 1, 1], [1, 1, 1, 1], [1, 1, 1, 1]))
    m.update(*_sample([[0.9, 0.9, 0.9, 0.9]], [[1, 0, 0, 0]], [1, 1, 1, 1], [1, 1, 1, 1], [1, 1, 1, 1]))
    out = m.compute()
    assert out["iou/a"].item() == pytest.approx(2 / 5)
    assert (m.tp.item(), m.fp.item(), m.fn.item(), m.gt.item()) == (2, 3, 0, 2)


def test_regions_visible_and_fov_and_ignore():
    # cells: 0 visible TP, 1 occluded FN, 2 occluded FP, 3 outside FOV FP, 4 invalid FN, 5 visible FN
    sample = _sample(
        [[0.9, 0.1, 0.9, 0.9, 0.1, 0.2]],
        [[1, 1, 0, 0, 1, 1]],
        fov=[1, 1, 1, 0, 1, 1],
        visible=[1, 0, 0, 0, 1, 1],
        valid=[1, 1, 1, 1, 0, 1],
    )
    vis, fov = BEVIoU(["a"], "visible"), BEVIoU(["a"], "fov")
    vis.update(*sample)
    fov.update(*sample)
    assert vis.compute()["iou/a"].item() == pytest.approx(1 / 2)  # TP 1, FN 1 (cell 5)
    assert fov.compute()["iou/a"].item() == pytest.approx(1 / 4)  # TP 1, FN 2 (1, 5), FP 1 (2)


def test_occlusion_is_scored_on_the_fov_in_both_settings():
    sample = _sample(
        [[0.9, 0.9, 0.1], [0.9, 0.9, 0.1]],
        [[1, 0, 0], [0, 1, 1]],
        fov=[1, 1, 1],
        visible=[1, 0, 0],
        valid=[1, 1, 1],
    )
    m = BEVIoU(["a", OCCLUSION], "visible")
    m.update(*sample)
    out = m.compute()
    assert out["iou/a"].item() == pytest.approx(1.0)  # only cell 0 counts
    assert out["iou/occlusion"].item() == pytest.approx(1 / 3)  # TP cell 1, FP cell 0, FN cell 2


def test_per_class_thresholds():
    sample = _sample([[0.6, 0.4], [0.6, 0.4]], [[1, 1], [1, 1]], [1, 1], [1, 1], [1, 1])
    m = BEVIoU(["a", "b"], thresholds={"a": 0.3, "b": 0.7})
    m.update(*sample)
    out = m.compute()
    assert out["iou/a"].item() == 1.0 and out["iou/b"].item() == 0.0
    assert class_thresholds(["a", "b"], [0.2, 0.8]).tolist() == pytest.approx([0.2, 0.8])
    with pytest.raises(ValueError, match="unknown classes"):
        class_thresholds(["a"], {"z": 0.5})
    with pytest.raises(ValueError, match=r"lie in \(0, 1\)"):
        class_thresholds(["a"], 1.0)
    strict = BEVIoU(["a"])  # sigmoid > 0.5, strictly
    strict.update(*_sample([[0.5, 0.5]], [[1, 0]], [1, 1], [1, 1], [1, 1]))
    assert strict.tp.item() == 0 and strict.fn.item() == 1


def test_a_class_without_ground_truth_is_left_out_of_the_means():
    names = (*STATIC_CLASSES, OCCLUSION)
    k = len(names)
    m = BEVIoU(names)
    truth = [[1, 0]] * k
    truth[1] = [0, 0]  # ped_crossing: no ground truth, two false positives
    m.update(*_sample([[0.9, 0.9]] * k, truth, [1, 1], [1, 1], [1, 1]))
    out = m.compute()
    assert math.isnan(out["iou/ped_crossing"].item())
    assert out["iou/drivable_area"].item() == 0.5
    assert out["mean"].item() == 0.5 and out["4-Mean"].item() == 0.5 and out["7-Mean"].item() == 0.5
    assert "14-Mean" not in out
    console = Console(record=True, width=200)
    fov = BEVIoU(names, "fov")
    fov.update(*_sample([[0.9, 0.9]] * k, truth, [1, 1], [1, 1], [1, 1]))
    console.print(iou_table([m, fov], split="val"))
    text = " ".join(console.export_text().split())
    assert "split 'val'" in text and "visible" in text and "n/a (no GT)" in text
    assert "no ground truth (left out of the means): ped_crossing" in text
    assert "7-Mean (7 classes)" in text and "50.0" in text


def test_shape_errors_and_reset():
    m = BEVIoU(["a", "b"])
    with pytest.raises(ValueError, match="expected logits and labels b 2 h w"):
        m.update(
            torch.zeros(1, 3, 2, 2),
            torch.zeros(1, 3, 2, 2, dtype=torch.bool),
            *[torch.ones(1, 2, 2).bool()] * 3,
        )
    with pytest.raises(ValueError, match="setting must be one of"):
        BEVIoU(["a"], setting="occluded")
    m.update(*_sample([[0.9], [0.9]], [[1], [1]], [1], [1], [1]))
    m.reset()
    with pytest.warns(UserWarning, match="called before the ``update``"):
        assert m.tp.sum() == 0 and math.isnan(m.compute()["mean"].item())

"""BEV pictures: the paper's TP/FN/FP colours, far at the top, class colours, panels, PNG files."""

from __future__ import annotations

import cv2
import numpy as np
import torch

from bevlab.viz import (
    FN_COLOUR,
    FP_COLOUR,
    TP_COLOUR,
    colour_labels,
    confusion_map,
    prediction_panel,
    save_png,
)
from bevlab.viz.bev import IGNORED_COLOUR, TN_COLOUR, class_colour


def test_confusion_colours_and_far_at_the_top():
    pred = np.array([[1, 1, 0, 0], [0, 0, 0, 1]], dtype=bool)  # row 0 is the nearest row
    truth = np.array([[1, 0, 1, 0], [0, 0, 0, 1]], dtype=bool)
    region = np.array([[1, 1, 1, 1], [1, 0, 1, 1]], dtype=bool)
    rgb = confusion_map(pred, truth, region)
    near = rgb[1]  # displayed at the bottom
    assert [tuple(c) for c in near] == [TP_COLOUR, FP_COLOUR, FN_COLOUR, TN_COLOUR]
    assert tuple(rgb[0, 1]) == IGNORED_COLOUR and tuple(rgb[0, 3]) == TP_COLOUR


def test_class_colours_paint_in_order():
    masks = torch.zeros(2, 2, 2, dtype=torch.bool)
    masks[0] = True
    masks[1, 0, 0] = True
    rgb = colour_labels(masks, ["drivable_area", "car"])
    assert tuple(rgb[1, 0]) == class_colour("car") and tuple(rgb[0, 1]) == class_colour("drivable_area")
    assert class_colour("some_new_class") == class_colour("some_new_class")


def test_panel_and_png(tmp_path):
    logits = torch.full((3, 10, 12), -5.0)
    logits[0, :5] = 5.0
    labels = torch.zeros(3, 10, 12, dtype=torch.bool)
    labels[0, :5] = True
    panel = prediction_panel(
        logits, labels, torch.ones(10, 12, dtype=torch.bool), ["a", "b", "c"], columns=3, min_tile=40
    )
    tile = 40 if 40 % 12 == 0 else 12 * -(-40 // 12)
    assert panel.shape == (2 * (tile * 10 // 12 + 2), 3 * (tile + 2), 3)
    path = save_png(tmp_path / "sub" / "panel.png", panel)
    back = cv2.cvtColor(cv2.imread(str(path)), cv2.COLOR_BGR2RGB)
    assert np.array_equal(back, panel)
    # the class "a" tile (third): predicted = truth on the near half -> only TP and TN
    third = panel[: tile * 10 // 12, 2 * (tile + 2) : 2 * (tile + 2) + tile]
    colours = {tuple(c) for c in third[20:].reshape(-1, 3)}
    assert colours <= {TP_COLOUR, TN_COLOUR}

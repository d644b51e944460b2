"""Visualisation of BEV maps (reusable by ``bevlab viz`` and prediction writers)."""

from bevlab.viz.bev import (
    CLASS_COLOURS,
    FN_COLOUR,
    FP_COLOUR,
    TP_COLOUR,
    class_colour,
    colour_labels,
    confusion_map,
    prediction_panel,
    save_png,
)

__all__ = [
    "CLASS_COLOURS",
    "FN_COLOUR",
    "FP_COLOUR",
    "TP_COLOUR",
    "class_colour",
    "colour_labels",
    "confusion_map",
    "prediction_panel",
    "save_png",
]

"""Visualisation: BEV maps, TP/FN/FP overlays, camera projections, sample pictures and videos.

Shared by ``bevlab viz``, ``bevlab predict``'s writer and the task's validation pictures.
"""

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
from bevlab.viz.camera import camera_overlay, own_img_from_bev, project_to_image
from bevlab.viz.sample import PredictionFiles, Sample, batch_samples, sample_picture
from bevlab.viz.video import write_video

__all__ = [
    "CLASS_COLOURS",
    "FN_COLOUR",
    "FP_COLOUR",
    "TP_COLOUR",
    "PredictionFiles",
    "Sample",
    "batch_samples",
    "camera_overlay",
    "class_colour",
    "colour_labels",
    "confusion_map",
    "own_img_from_bev",
    "prediction_panel",
    "project_to_image",
    "sample_picture",
    "save_png",
    "write_video",
]

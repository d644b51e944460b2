"""Label generation: exact rasterisation, visibility masks, the label files and ``bevlab prepare``.

See docs/labels.md for the formats and :mod:`bevlab.data.protocol` for the bit layouts.
"""

from bevlab.data.labels.io import read_label, write_label
from bevlab.data.labels.manifest import Manifest, SceneStats, read_manifest, read_stats
from bevlab.data.labels.rasterise import rasterise_polygons, rasterise_quads
from bevlab.data.labels.reader import LabelReader, detect_label_format
from bevlab.data.labels.render import CameraKeyframe, CameraLabels, render_camera_labels
from bevlab.data.labels.visibility import horizontal_fov_mask, occlusion_mask, true_fov_mask

__all__ = [
    "CameraKeyframe",
    "CameraLabels",
    "LabelReader",
    "Manifest",
    "SceneStats",
    "detect_label_format",
    "horizontal_fov_mask",
    "occlusion_mask",
    "rasterise_polygons",
    "rasterise_quads",
    "read_label",
    "read_manifest",
    "read_stats",
    "render_camera_labels",
    "true_fov_mask",
    "write_label",
]

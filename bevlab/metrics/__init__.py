"""The IoU protocol of docs/protocol.md, "Metric".

One implementation, used by training, test and the ablation tables.
"""

from bevlab.metrics.bands import DEFAULT_BANDS, DepthBand, parse_bands
from bevlab.metrics.iou import MEAN_GROUPS, SETTINGS, BEVIoU, class_thresholds
from bevlab.metrics.results import RESULTS_FORMAT, iou_results, read_results, write_results
from bevlab.metrics.table import iou_table, results_table

__all__ = [
    "BEVIoU",
    "DEFAULT_BANDS",
    "DepthBand",
    "MEAN_GROUPS",
    "RESULTS_FORMAT",
    "SETTINGS",
    "class_thresholds",
    "iou_results",
    "iou_table",
    "parse_bands",
    "read_results",
    "results_table",
    "write_results",
]

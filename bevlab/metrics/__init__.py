"""The IoU protocol of SPEC §2 (one implementation, used by training, test and the ablation tables)."""

from bevlab.metrics.iou import MEAN_GROUPS, SETTINGS, BEVIoU, class_thresholds
from bevlab.metrics.table import iou_table

__all__ = ["BEVIoU", "MEAN_GROUPS", "SETTINGS", "class_thresholds", "iou_table"]

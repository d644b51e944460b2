"""LightningModules (thin wrappers around the pure-torch networks of :mod:`bevlab.models`)."""

from bevlab.tasks.segmentation import BEVSegmentationTask

__all__ = ["BEVSegmentationTask"]

"""LightningModules (thin wrappers around the pure-torch networks of :mod:`bevlab.models`) and callbacks."""

from bevlab.tasks.prediction_writer import BEVPredictionWriter
from bevlab.tasks.segmentation import BEVSegmentationTask

__all__ = ["BEVPredictionWriter", "BEVSegmentationTask"]

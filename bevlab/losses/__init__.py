"""Losses: the focal loss with per-class alpha and the multi-term BEV segmentation objective."""

from bevlab.losses.focal import alpha_from_frequencies, focal_loss
from bevlab.losses.segmentation import BEVSegmentationLoss, LossWeights

__all__ = ["BEVSegmentationLoss", "LossWeights", "alpha_from_frequencies", "focal_loss"]

"""Losses: the focal loss with per-class weights, the class-weighting schemes and the training objective.

The objective is the multi-term BEV segmentation loss (:class:`BEVSegmentationLoss`).
"""

from bevlab.losses.focal import (
    CLASS_WEIGHTINGS,
    ClassWeighting,
    ClassWeights,
    alpha_from_frequencies,
    class_weights_from_frequencies,
    focal_loss,
    positive_weights_from_frequencies,
)
from bevlab.losses.segmentation import BEVSegmentationLoss, LossWeights

__all__ = [
    "CLASS_WEIGHTINGS",
    "BEVSegmentationLoss",
    "ClassWeighting",
    "ClassWeights",
    "LossWeights",
    "alpha_from_frequencies",
    "class_weights_from_frequencies",
    "focal_loss",
    "positive_weights_from_frequencies",
]

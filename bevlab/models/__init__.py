"""Plain ``nn.Module`` components (no Lightning) and the network that composes them (:class:`BEVNet`)."""

from bevlab.models.aggregators import MaskedMax, MaskedMean, ReferenceOnly
from bevlab.models.backbones import DeepLabV3PlusResNet50, ResNetBackbone
from bevlab.models.base import (
    Backbone,
    BackboneOutput,
    BEVDecoder,
    ImageBranch,
    TemporalAggregator,
)
from bevlab.models.bev_decoder import ResidualBEVDecoder
from bevlab.models.image_branch import ImageDecoder, StaticObjectImageBranch
from bevlab.models.network import BEVNet, BEVNetOutput, FrameEncoding

__all__ = [
    "Backbone",
    "BackboneOutput",
    "BEVDecoder",
    "BEVNet",
    "BEVNetOutput",
    "DeepLabV3PlusResNet50",
    "FrameEncoding",
    "ImageBranch",
    "ImageDecoder",
    "MaskedMax",
    "MaskedMean",
    "ReferenceOnly",
    "ResidualBEVDecoder",
    "ResNetBackbone",
    "StaticObjectImageBranch",
    "TemporalAggregator",
]

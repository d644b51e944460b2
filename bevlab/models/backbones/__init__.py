"""Backbones: shared image encoders at output stride 8 with a stride-4 skip.

They implement the extension point :class:`~bevlab.models.Backbone`.
"""

from bevlab.models.backbones.deeplab import DeepLabV3PlusResNet50
from bevlab.models.backbones.resnet import ResNetBackbone
from bevlab.models.backbones.weights import read_state_dict

__all__ = ["DeepLabV3PlusResNet50", "ResNetBackbone", "read_state_dict"]

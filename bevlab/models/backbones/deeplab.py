"""The paper's backbone: DeepLabV3+ encoder on ResNet-50 at output stride 8 (ASPP + stride-4 skip).

torchvision (its ASPP) is imported when the backbone is built, not with this module (see
:mod:`bevlab.models.backbones.resnet`).
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from typing import Any

import torch
import torch.nn.functional as F

from bevlab.models.backbones.resnet import _ResNetBase, resnet_trunk
from bevlab.models.backbones.weights import load_into, no_weights, read_state_dict
from bevlab.models.base import BackboneOutput
from bevlab.models.layers import conv_bn_relu


@functools.cache
def _aspp_class() -> type:
    """``_ASPP``: torchvision's ASPP (same parameter names, so its weights load), trainable on one image.

    On a single image the image-pooling branch's BatchNorm sees one value per channel, so it uses its running
    statistics then. Made on first use (it subclasses a torchvision class).
    """
    from torchvision.models.segmentation.deeplabv3 import ASPP

    class _ASPP(ASPP):
        __doc__ = _aspp_class.__doc__

        def forward(self, x: torch.Tensor) -> torch.Tensor:
            if not (self.training and x.shape[0] == 1):
                return super().forward(x)
            *branches, pooling = self.convs
            out = [branch(x) for branch in branches]
            _, conv, bn, relu = pooling
            y = conv(F.adaptive_avg_pool2d(x, 1))
            y = relu(F.batch_norm(y, bn.running_mean, bn.running_var, bn.weight, bn.bias, False, 0.0, bn.eps))
            out.append(F.interpolate(y, size=x.shape[-2:], mode="bilinear", align_corners=False))
            return self.project(torch.cat(out, dim=1))

    _ASPP.__qualname__ = _ASPP.__name__  # picklable as bevlab.models.backbones.deeplab._ASPP
    return _ASPP


def __getattr__(
    name: str,
) -> Any:  # ``_ASPP`` resolves (e.g. when unpickling a model) without importing first
    if name == "_ASPP":
        return _aspp_class()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


class DeepLabV3PlusResNet50(_ResNetBase):
    """ResNet-50 dilated to output stride 8 with ASPP, and DeepLabV3+'s projected stride-4 skip.

    The ASPP gives 256 channels at stride 8; the skip is DeepLabV3+'s projection of the stride-4 low-level
    features.

    Args:
        out_channels: ASPP channels (the paper: 256).
        skip_channels: projection of ``layer1`` (256 channels at stride 4) for the skip (DeepLabV3+: 48).
        atrous_rates: ASPP rates (12, 24, 36 at output stride 8, as torchvision's DeepLabV3).
        weights: None (random), a local state-dict file (of this backbone, of a torchvision ResNet-50 or of a
            torchvision DeepLabV3-ResNet50) or a torchvision weight name: ``ResNet50_Weights.IMAGENET1K_V2``
            (trunk only) or ``DeepLabV3_ResNet50_Weights.COCO_WITH_VOC_LABELS_V1`` (trunk and ASPP).
        frozen_stages: 0 trains everything; ``k`` freezes the stem (1) and ``layer1..layer{k-1}``.
        freeze_bn: keep the BatchNorm layers frozen (default True, as the authors did: a batch holds the
            frames of one or two clips, too few and too alike for batch statistics).
    """

    def __init__(
        self,
        out_channels: int = 256,
        skip_channels: int = 48,
        atrous_rates: Sequence[int] = (12, 24, 36),
        weights: str | None = None,
        frozen_stages: int = 0,
        freeze_bn: bool = True,
    ) -> None:
        """Build the dilated trunk, the ASPP and the skip projection, then load ``weights`` if any."""
        super().__init__()
        self.stages = 4
        self.trunk, channels = resnet_trunk("resnet50", 4)
        self.aspp = _aspp_class()(channels[-1], tuple(atrous_rates), out_channels)
        self.project_skip = conv_bn_relu(channels[0], skip_channels, 1)
        self.out_channels = out_channels
        self.skip_channels = skip_channels
        if not no_weights(weights):
            state, source = read_state_dict(weights)
            load_into(self, state, source, self._translate, ("trunk.",))
        self._init_common(frozen_stages, freeze_bn)

    @staticmethod
    def _translate(key: str) -> str | None:
        if key.startswith("backbone."):  # torchvision DeepLabV3
            return "trunk." + key[len("backbone.") :]
        if key.startswith("classifier.0."):  # its ASPP
            return "aspp." + key[len("classifier.0.") :]
        if key.startswith(("classifier.", "aux_classifier.", "fc.")):
            return None
        return "trunk." + key  # torchvision ResNet-50

    def forward(self, images: torch.Tensor) -> BackboneOutput:  # n 3 h w
        """``n 3 h w`` images -> ASPP features (``out_channels``, stride 8) and the skip (stride 4)."""
        x, skip = self._trunk(images)  # n 2048 h/8 w/8, n 256 h/4 w/4
        return BackboneOutput(self.aspp(x), self.project_skip(skip))

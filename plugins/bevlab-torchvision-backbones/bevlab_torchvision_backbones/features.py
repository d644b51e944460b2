"""torchvision encoders with a ``features`` trunk (MobileNetV2/V3, EfficientNet) as bevlab backbones."""

from __future__ import annotations

import torch
from torch import nn

from bevlab.models.backbones.weights import (
    freeze_batchnorm,
    keep_frozen_bn,
    load_into,
    no_weights,
    read_state_dict,
)
from bevlab.models.base import Backbone, BackboneOutput
from bevlab.models.layers import conv_bn_relu

SUPPORTED = (
    "mobilenet_v2",
    "mobilenet_v3_small",
    "mobilenet_v3_large",
    *(f"efficientnet_b{i}" for i in range(8)),
    "efficientnet_v2_s",
    "efficientnet_v2_m",
    "efficientnet_v2_l",
)
"""torchvision model names whose ``features`` trunk this backbone wraps."""

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


def block_strides(features: nn.Sequential, probe: int = 64) -> list[tuple[int, int]]:
    """``(output stride, channels)`` after every block of a trunk (measured on a ``probe``-pixel square)."""
    was_training = features.training
    features.eval()
    out = []
    x = torch.zeros(1, 3, probe, probe)
    with torch.no_grad():
        for block in features:
            x = block(x)
            out.append((probe // x.shape[-1], x.shape[1]))
    features.train(was_training)
    return out


def dilate(blocks: nn.Sequential) -> None:
    """Turn the strided convolutions of ``blocks`` into stride 1 and dilate every later spatial convolution.

    So the output keeps the input's stride (the DeepLab trick; the weights stay valid).
    """
    dilation = 1
    for conv in (m for m in blocks.modules() if isinstance(m, nn.Conv2d)):
        if conv.stride != (1, 1):
            conv.stride = (1, 1)
            conv_dilation, dilation = dilation, dilation * 2  # the strided conv keeps the previous dilation
        else:
            conv_dilation = dilation
        if conv.kernel_size != (1, 1):
            conv.dilation = (conv_dilation, conv_dilation)
            conv.padding = tuple(conv_dilation * (k - 1) // 2 for k in conv.kernel_size)


class TorchvisionFeaturesBackbone(Backbone):
    """A torchvision MobileNet or EfficientNet trunk at output stride 8, with the last stride-4 block as skip.

    The trunk keeps its blocks up to stride 8, plus ``extra_stages`` more downsampling stages (stride 16, then
    32) run dilated at stride 8: deeper features at the same resolution. ImageNet normalisation is inside.

    Args:
        name: a torchvision model name, one of :data:`SUPPORTED` (e.g. ``mobilenet_v3_large``).
        extra_stages: 0 (blocks up to stride 8), 1 (also the stride-16 blocks) or 2 (the whole trunk).
        out_channels: 1x1 conv + BN + ReLU projection of the stride-8 features (None: the trunk's own).
        skip_channels: the same for the stride-4 skip (None: the trunk's own).
        weights: None (random init), a local state-dict file (of this backbone or of the torchvision model)
            or a torchvision weight name such as ``MobileNet_V3_Large_Weights.IMAGENET1K_V1``.
        freeze_bn: keep the trunk's BatchNorm layers frozen (meant for pretrained weights).
    """

    def __init__(
        self,
        name: str = "mobilenet_v3_large",
        extra_stages: int = 1,
        out_channels: int | None = 64,
        skip_channels: int | None = None,
        weights: str | None = None,
        freeze_bn: bool = False,
    ) -> None:
        """Build the trunk (dilated after stride 8) and the projections, then load ``weights`` if any.

        Raises:
            ValueError: an unknown ``name``, or ``extra_stages`` not 0, 1 or 2.
        """
        super().__init__()
        if name not in SUPPORTED:
            raise ValueError(
                f"TorchvisionFeaturesBackbone: unknown name {name!r}; choose one of {list(SUPPORTED)}"
            )
        if extra_stages not in (0, 1, 2):
            raise ValueError(
                f"TorchvisionFeaturesBackbone: extra_stages must be 0, 1 or 2, got {extra_stages}"
            )
        import torchvision  # here, not at import: it takes seconds, which 'bevlab fit --help' should not pay

        features = torchvision.models.get_model(name, weights=None).features
        strides = block_strides(features)
        last = 8 * 2**extra_stages
        self.skip_index = max(i for i, (s, _) in enumerate(strides) if s == 4)
        stride8 = max(i for i, (s, _) in enumerate(strides) if s == 8)
        end = max(i for i, (s, _) in enumerate(strides) if s <= last)
        self.features = features[: end + 1]
        dilate(self.features[stride8 + 1 :])
        trunk_out, trunk_skip = strides[end][1], strides[self.skip_index][1]
        self.project = conv_bn_relu(trunk_out, out_channels, 1) if out_channels else nn.Identity()
        self.project_skip = conv_bn_relu(trunk_skip, skip_channels, 1) if skip_channels else nn.Identity()
        self.out_channels = out_channels or trunk_out
        self.skip_channels = skip_channels or trunk_skip
        self.register_buffer("mean", torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(IMAGENET_STD).view(1, 3, 1, 1), persistent=False)
        if not no_weights(weights):
            state, source = read_state_dict(weights)
            load_into(self, state, source, self._translate_torchvision, ("features.",))
        if freeze_bn:
            freeze_batchnorm(self.features)

    def _translate_torchvision(self, key: str) -> str | None:
        """Map torchvision keys (``features.<i>...``, ``classifier...``) to this module's (None: not kept)."""
        parts = key.split(".")
        if parts[0] != "features" or int(parts[1]) >= len(self.features):
            return None
        return key

    def train(self, mode: bool = True):
        """Set the train or eval mode, keeping frozen BatchNorm layers in eval mode."""
        super().train(mode)
        keep_frozen_bn(self)
        return self

    def forward(self, images: torch.Tensor) -> BackboneOutput:  # n 3 h w
        """``n 3 h w`` RGB in [0, 1] -> features (``out_channels``, stride 8) and skip (stride 4)."""
        x = (images - self.mean) / self.std
        skip = x
        for i, block in enumerate(self.features):
            x = block(x)
            if i == self.skip_index:
                skip = x  # n cs h/4 w/4
        return BackboneOutput(self.project(x), self.project_skip(skip))  # n c h/8 w/8

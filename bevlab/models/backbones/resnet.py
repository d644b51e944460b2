"""ResNet backbones at output stride 8 (torchvision trunks; stages past stride 8 are dilated).

torchvision is imported when a trunk is built, not with this module: importing it costs seconds (it loads
torch's compiler stack), which ``bevlab fit --help`` should not pay.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch
from torch import nn

from bevlab.models.backbones.weights import (
    freeze,
    freeze_batchnorm,
    keep_frozen_bn,
    load_into,
    no_weights,
    read_state_dict,
)
from bevlab.models.base import Backbone, BackboneOutput
from bevlab.models.layers import conv_bn_relu

if TYPE_CHECKING:
    from torchvision.models.resnet import ResNet

RESNETS: dict[str, tuple[int, ...]] = {
    "resnet18": (64, 128, 256, 512),
    "resnet34": (64, 128, 256, 512),
    "resnet50": (256, 512, 1024, 2048),
    "resnet101": (256, 512, 1024, 2048),
}
"""torchvision ResNet builder name -> channels of its four stages."""
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


def _dilate_basic_stage(stage: nn.Sequential, dilation: int, previous: int) -> None:
    """Turn a stride-2 stage of BasicBlocks into a stride-1 dilated one.

    torchvision dilates Bottleneck stages itself (``replace_stride_with_dilation``), not BasicBlock ones.
    """
    from torchvision.models.resnet import BasicBlock

    for i, block in enumerate(stage):
        assert isinstance(block, BasicBlock)
        for j, conv in enumerate((block.conv1, block.conv2)):
            d = previous if (i == 0 and j == 0) else dilation
            conv.stride, conv.dilation, conv.padding = (1, 1), (d, d), (d, d)
        if block.downsample is not None:
            block.downsample[0].stride = (1, 1)
        block.stride = 1


def resnet_trunk(name: str, stages: int) -> tuple[ResNet, tuple[int, ...]]:
    """A torchvision ResNet (random init) keeping ``stages`` (2..4) stages at output stride 8.

    Unused stages, the pooling and the classifier are replaced by ``nn.Identity`` (their weights are dropped).
    Returns the trunk and the channels of each kept stage.
    """
    if name not in RESNETS:
        raise ValueError(f"ResNet backbone: unknown name {name!r}; choose one of {sorted(RESNETS)}")
    if stages not in (2, 3, 4):
        raise ValueError(f"ResNet backbone: stages must be 2, 3 or 4 (stride 8 after stage 2), got {stages}")
    import torchvision

    build, channels = getattr(torchvision.models, name), RESNETS[name]
    bottleneck = channels[-1] == 2048
    if bottleneck:
        trunk = build(weights=None, replace_stride_with_dilation=[False, True, True])
    else:
        trunk = build(weights=None)
        _dilate_basic_stage(trunk.layer3, 2, 1)
        _dilate_basic_stage(trunk.layer4, 4, 2)
    for i in range(stages + 1, 5):
        setattr(trunk, f"layer{i}", nn.Identity())
    trunk.avgpool = nn.Identity()
    trunk.fc = nn.Identity()
    return trunk, channels[:stages]


class _ResNetBase(Backbone):
    """Shared parts: ImageNet normalisation, weights, freezing, and the stride-4 skip of ``layer1``."""

    trunk: ResNet
    stages: int

    def _normalise(self, images: torch.Tensor) -> torch.Tensor:
        return (images - self.mean) / self.std

    def _init_common(self, frozen_stages: int, freeze_bn: bool) -> None:
        self.register_buffer("mean", torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(IMAGENET_STD).view(1, 3, 1, 1), persistent=False)
        if not 0 <= frozen_stages <= self.stages + 1:
            raise ValueError(
                f"{type(self).__name__}: frozen_stages must be in 0..{self.stages + 1} "
                f"(1 = stem, 2 = stem + layer1, ...), got {frozen_stages}"
            )
        t = self.trunk
        groups = [nn.ModuleList([t.conv1, t.bn1])] + [
            getattr(t, f"layer{i}") for i in range(1, self.stages + 1)
        ]
        for group in groups[:frozen_stages]:
            freeze(group)
        if freeze_bn:  # the trunk's (pretrained) BatchNorm; new layers (projections, ASPP) train theirs
            freeze_batchnorm(self.trunk)

    def _trunk(self, images: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        t = self.trunk
        x = t.maxpool(t.relu(t.bn1(t.conv1(self._normalise(images)))))  # n c h/4 w/4
        skip = t.layer1(x)  # n c1 h/4 w/4
        x = t.layer2(skip)  # n c2 h/8 w/8
        x = t.layer4(t.layer3(x))  # identities past `stages`
        return x, skip

    def train(self, mode: bool = True):
        super().train(mode)
        keep_frozen_bn(self)
        return self

    @staticmethod
    def _translate_torchvision(key: str) -> str | None:
        return None if key.startswith("fc.") else f"trunk.{key}"


class ResNetBackbone(_ResNetBase):
    """A torchvision ResNet truncated after ``stages`` stages, at output stride 8.

    ``resnet18`` with ``stages=2`` is the light CPU backbone (128 channels at stride 8, 64 at stride 4);
    ``resnet50`` with ``stages=4`` (layers 3-4 dilated) is the paper's "ResNet" row.

    Args:
        name: ``resnet18`` | ``resnet34`` | ``resnet50`` | ``resnet101``.
        stages: stages kept (2: up to layer2; 3, 4: dilated so that the output stays at stride 8).
        out_channels: 1x1 conv + BN + ReLU projection of the stride-8 features (None: the trunk's own).
        skip_channels: the same for the stride-4 ``layer1`` skip (None: the trunk's own).
        weights: None (random init), a local state-dict file (of this backbone or of a torchvision ResNet) or
            a torchvision weight name such as ``ResNet18_Weights.IMAGENET1K_V1``.
        frozen_stages: 0 trains everything; ``k`` freezes the stem (1) and ``layer1..layer{k-1}``.
        freeze_bn: keep every BatchNorm layer of the trunk frozen (statistics and affine parameters); meant
            for pretrained weights (with random init a frozen BatchNorm stays the identity).
    """

    def __init__(
        self,
        name: str = "resnet18",
        stages: int = 2,
        out_channels: int | None = 64,
        skip_channels: int | None = None,
        weights: str | None = None,
        frozen_stages: int = 0,
        freeze_bn: bool = False,
    ) -> None:
        """Build the trunk and the projections, then load ``weights`` if any."""
        super().__init__()
        self.stages = stages
        self.trunk, channels = resnet_trunk(name, stages)
        self.project = conv_bn_relu(channels[-1], out_channels, 1) if out_channels else nn.Identity()
        self.project_skip = conv_bn_relu(channels[0], skip_channels, 1) if skip_channels else nn.Identity()
        self.out_channels = out_channels or channels[-1]
        self.skip_channels = skip_channels or channels[0]
        if not no_weights(weights):
            state, source = read_state_dict(weights)
            load_into(self, state, source, self._translate_torchvision, ("trunk.",))
        self._init_common(frozen_stages, freeze_bn)

    def forward(self, images: torch.Tensor) -> BackboneOutput:  # n 3 h w
        """``n 3 h w`` images -> features ``n out_channels h/8 w/8`` and skip ``n skip_channels h/4 w/4``."""
        x, skip = self._trunk(images)
        return BackboneOutput(self.project(x), self.project_skip(skip))

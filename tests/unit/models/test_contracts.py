"""bevlab's own components pass the contract checkers of bevlab.testing (the ones plugin authors use)."""

from __future__ import annotations

import functools

import pytest

from bevlab.geometry import BEVGrid
from bevlab.models import (
    DeepLabV3PlusResNet50,
    MaskedMax,
    MaskedMean,
    ReferenceOnly,
    ResidualBEVDecoder,
    ResNetBackbone,
    StaticObjectImageBranch,
)
from bevlab.testing import check_aggregator, check_backbone, check_bev_decoder, check_image_branch


@pytest.mark.parametrize("aggregator", [MaskedMax, MaskedMean, ReferenceOnly])
@pytest.mark.parametrize("seed", range(3))
def test_aggregators(aggregator, seed):
    check_aggregator(aggregator, channels=3, seed=seed)


@pytest.mark.parametrize(
    "backbone",
    [
        functools.partial(ResNetBackbone, "resnet18", 2, out_channels=16),
        functools.partial(
            ResNetBackbone, "resnet18", 3, out_channels=None, skip_channels=16, frozen_stages=2
        ),
        functools.partial(DeepLabV3PlusResNet50, out_channels=16, skip_channels=8),
    ],
    ids=["resnet18-2", "resnet18-3-frozen", "deeplab"],
)
def test_backbones(backbone):
    check_backbone(backbone, image_sizes=((32, 48), (40, 24)))


def test_image_branch():
    check_image_branch(functools.partial(StaticObjectImageBranch, channels=8))
    check_image_branch(
        functools.partial(StaticObjectImageBranch, channels=8, object_channels=4), num_static=1
    )


@pytest.mark.parametrize("grid", [BEVGrid(-8.0, 8.0, 1.0, 17.0, 0.5), BEVGrid(-10.0, 12.0, 2.0, 20.5, 0.5)])
@pytest.mark.parametrize("coord_conv", [True, False])
def test_bev_decoder(grid, coord_conv):
    decoder = functools.partial(
        ResidualBEVDecoder, channels=16, blocks=2, up_channels=8, coord_conv=coord_conv
    )
    check_bev_decoder(decoder, grid=grid)

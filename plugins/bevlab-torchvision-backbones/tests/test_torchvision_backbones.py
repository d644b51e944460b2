"""TorchvisionFeaturesBackbone: bevlab's backbone contract, channels, dilation, weights, training."""

from __future__ import annotations

import functools

import pytest
import torch
import torchvision
from torchvision.models import WeightsEnum

pytest.importorskip(
    "bevlab_torchvision_backbones",
    reason="not installed: pip install -e plugins/bevlab-torchvision-backbones",
)

from bevlab_torchvision_backbones import TorchvisionFeaturesBackbone  # noqa: E402

from bevlab.testing import check_backbone, fit_steps  # noqa: E402

# shipped configs by name: bevlab's quickstart and this package's overlay (installed or from a clone)
QUICKSTART, OVERLAY = "quickstart", "bevlab_torchvision_backbones:mobilenet"

# trunk channels (stride 4 skip; stride 8 with 0, 1, 2 extra stages), from the architectures' papers
CHANNELS = {
    "mobilenet_v3_small": (16, (24, 48, 576)),  # its stride-4 block is the first one after the stem
    "mobilenet_v3_large": (24, (40, 112, 960)),
    "mobilenet_v2": (24, (32, 96, 1280)),
    "efficientnet_b0": (24, (40, 112, 1280)),
}


@pytest.mark.parametrize("name", sorted(CHANNELS))
@pytest.mark.parametrize("extra_stages", [0, 1, 2])
def test_the_backbone_contract_and_the_trunk_channels(name, extra_stages):
    build = functools.partial(TorchvisionFeaturesBackbone, name, extra_stages, out_channels=None)
    check_backbone(build, image_sizes=((32, 48),))
    net = build()
    skip, out = CHANNELS[name]
    assert (net.skip_channels, net.out_channels) == (skip, out[extra_stages])


def test_projections():
    check_backbone(
        functools.partial(TorchvisionFeaturesBackbone, "mobilenet_v3_small", out_channels=16, skip_channels=8)
    )


@pytest.mark.parametrize("extra_stages", [1, 2])
def test_the_dilated_trunk_is_the_strided_one_sampled_densely(extra_stages):
    """A trous: with strided convolutions made stride 1 and later ones dilated, every other output cell is the
    strided trunk's output exactly (MobileNetV2: no squeeze-excitation, whose global pooling would differ).
    """
    torch.manual_seed(0)
    strided = torchvision.models.mobilenet_v2().features
    for m in strided.modules():  # BatchNorm statistics of real activations (random init fades them to ~0)
        if isinstance(m, torch.nn.BatchNorm2d):
            m.momentum = None
    with torch.no_grad():
        strided.train()(torch.randn(4, 3, 64, 96))
    strided.eval()
    dilated = TorchvisionFeaturesBackbone("mobilenet_v2", extra_stages, out_channels=None).eval()
    end = len(dilated.features)
    dilated.features.load_state_dict(strided[:end].state_dict())
    x = torch.rand(1, 3, 64, 96)
    with torch.no_grad():
        expected = strided[:end]((x - dilated.mean) / dilated.std)  # 1 c 64/s 96/s, s = 16 or 32
        got = dilated(x).features  # 1 c 8 12
    step = 2**extra_stages
    assert got.shape[-2:] == (8, 12) and expected.shape[-2:] == (8 // step, 12 // step)
    assert expected.abs().max() > 1
    torch.testing.assert_close(got[..., ::step, ::step], expected, rtol=1e-4, atol=1e-4)


def test_weights_from_a_local_torchvision_file_and_by_name(tmp_path, monkeypatch):
    reference = torchvision.models.mobilenet_v3_large()
    path = tmp_path / "mobilenet.pth"
    torch.save(reference.state_dict(), path)
    net = TorchvisionFeaturesBackbone("mobilenet_v3_large", weights=str(path))
    assert torch.equal(net.features[0][0].weight, reference.features[0][0].weight)
    assert torch.equal(
        net.features[12].block[1][1].running_var, reference.features[12].block[1][1].running_var
    )
    # a torchvision weight name: torchvision's download is faked (no internet in tests)
    monkeypatch.setattr(WeightsEnum, "get_state_dict", lambda self, *a, **k: reference.state_dict())
    named = TorchvisionFeaturesBackbone(
        "mobilenet_v3_large", weights="MobileNet_V3_Large_Weights.IMAGENET1K_V1"
    )
    assert torch.equal(named.features[5].block[0][0].weight, reference.features[5].block[0][0].weight)
    with pytest.raises(ValueError, match="shape of features.0.0.weight"):
        TorchvisionFeaturesBackbone("mobilenet_v2", weights=str(path))


def test_clear_errors():
    with pytest.raises(ValueError, match="unknown name 'mobilenet_v4'"):
        TorchvisionFeaturesBackbone("mobilenet_v4")
    with pytest.raises(ValueError, match="extra_stages must be 0, 1 or 2"):
        TorchvisionFeaturesBackbone(extra_stages=3)


def test_the_quickstart_trains_with_the_overlay(tmp_path):
    cli = fit_steps([QUICKSTART, OVERLAY], tmp_path, steps=2)
    backbone = cli.model.net.backbone
    assert cli.trainer.global_step == 2
    assert isinstance(backbone, TorchvisionFeaturesBackbone) and backbone.out_channels == 64
    assert len(backbone.features) == 13  # mobilenet_v3_large up to its stride-16 blocks

"""AttentionAggregator: bevlab's aggregator contract, the attention by hand, registration, and training."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

pytest.importorskip(
    "bevlab_attention_aggregator", reason="not installed: pip install -e plugins/bevlab-attention-aggregator"
)

import bevlab_attention_aggregator  # noqa: E402
from bevlab_attention_aggregator import AttentionAggregator  # noqa: E402

from bevlab.config_files import find_config  # noqa: E402
from bevlab.models import MaskedMean  # noqa: E402
from bevlab.testing import check_aggregator, fit_steps  # noqa: E402

# shipped configs by name: bevlab's quickstart and this package's overlay (installed or from a clone)
QUICKSTART, OVERLAY = "quickstart", "bevlab_attention_aggregator:attention"


def trained(channels: int, seed: int = 0, **kwargs) -> AttentionAggregator:
    """An aggregator with random scoring weights (a fresh one is the masked mean, which proves little)."""
    torch.manual_seed(seed)
    agg = AttentionAggregator(channels, **kwargs)
    for p in agg.parameters():
        torch.nn.init.normal_(p, std=0.5)
    return agg


@pytest.mark.parametrize(
    "kwargs", [{}, {"kernel_size": 1}, {"context": False}, {"hidden": 3, "kernel_size": 5}]
)
@pytest.mark.parametrize("seed", range(2))
def test_the_aggregator_contract(kwargs, seed):
    check_aggregator(lambda c: trained(c, seed, **kwargs), channels=3, seed=seed)
    check_aggregator(AttentionAggregator, channels=3, seed=seed)


def test_starts_as_the_masked_mean():
    x = torch.randn(2, 4, 3, 5, 6)
    mask = torch.rand(2, 4, 1, 5, 6) < 0.5
    torch.testing.assert_close(AttentionAggregator(3)(x, mask), MaskedMean()(x, mask))


def test_the_attention_by_hand():
    """1x1 scoring network in numpy: s_f = w2 . relu(W1 [x_f, x_f - mean] + b1) + b2, softmax over the frames
    that see each cell.
    """
    agg = trained(2, seed=3, kernel_size=1).double()
    g = torch.Generator().manual_seed(0)
    x = torch.randn(2, 3, 2, 3, 4, generator=g, dtype=torch.float64) * 2 - 1
    mask = torch.rand(2, 3, 1, 3, 4, generator=g) < 0.6
    with torch.no_grad():
        out = agg(x, mask).numpy()
    w1 = agg.score[0].weight[:, :, 0, 0].detach().numpy()
    b1 = agg.score[0].bias.detach().numpy()
    w2 = agg.score[2].weight[0, :, 0, 0].detach().numpy()
    b2 = agg.score[2].bias.detach().numpy()
    xn, mn = x.numpy(), mask.numpy()[:, :, 0]
    for i in range(2):
        for r in range(3):
            for c in range(4):
                seen = [f for f in range(3) if mn[i, f, r, c]]
                if not seen:
                    np.testing.assert_array_equal(out[i, :, r, c], 0)
                    continue
                feats = np.stack([xn[i, f, :, r, c] for f in seen])  # s 2
                mean = feats.mean(0)
                scores = np.array(
                    [w2 @ np.maximum(w1 @ np.concatenate([v, v - mean]) + b1, 0) + b2[0] for v in feats]
                )
                weights = np.exp(scores - scores.max()) / np.exp(scores - scores.max()).sum()
                np.testing.assert_allclose(out[i, :, r, c], weights @ feats, rtol=1e-10, atol=1e-12)


def test_clear_errors():
    with pytest.raises(ValueError, match="kernel_size must be odd"):
        AttentionAggregator(4, kernel_size=2)
    with pytest.raises(ValueError, match="expected x b t c h w and mask b t 1 h w"):
        AttentionAggregator(4)(torch.randn(1, 2, 4, 3, 3), torch.ones(1, 2, 3, 3, dtype=torch.bool))


def test_bevlab_plugins_lists_it(capsys):
    from bevlab.cli import main

    assert main(["plugins", "--json"]) == 0
    listing = json.loads(capsys.readouterr().out)
    found = [c for c in listing["components"]["aggregators"] if c["name"] == "AttentionAggregator"]
    assert found and found[0]["origin"] == "bevlab-attention-aggregator" and not found[0]["ambiguous"]
    assert any(
        p["distribution"] == "bevlab-attention-aggregator" and p["error"] is None for p in listing["plugins"]
    )


def test_the_overlay_ships_in_the_package():
    """In the package (so in its wheel), where the name OVERLAY finds it."""
    package = Path(bevlab_attention_aggregator.__file__).parent
    assert find_config(OVERLAY) == package / "configs" / "attention.yaml"


def test_the_quickstart_trains_with_the_overlay(tmp_path):
    cli = fit_steps([QUICKSTART, OVERLAY], tmp_path, steps=2)
    net = cli.model.net
    assert cli.trainer.global_step == 2
    for agg in (net.aggregator8, net.aggregator4):
        assert isinstance(agg, AttentionAggregator) and agg.score[0].kernel_size == (3, 3)
    assert net.aggregator8.score[-1].weight.abs().sum() > 0  # the scoring network trained (it starts at 0)
    assert cli.model.hparams["aggregator"]["class_path"].endswith("AttentionAggregator")

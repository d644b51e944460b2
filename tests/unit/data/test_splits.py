"""The stages of a study: the synthetic world's scene-disjoint train / val / test, the test stage of splits
without test scenes, held-out training scenes for selection on nuScenes, and the names the stages carry."""

from __future__ import annotations

import pytest

from bevlab.data.nuscenes import NuScenesDataModule, hold_out
from bevlab.data.splits import pon_split
from bevlab.data.synth.world import scene_splits
from bevlab.errors import ConfigError


@pytest.mark.parametrize(
    ("n", "counts"),
    [(1, (1, 0, 0)), (2, (1, 1, 0)), (3, (2, 1, 0)), (4, (2, 1, 1)), (32, (26, 3, 3)), (48, (38, 5, 5))],
)
def test_synthetic_scenes_split_into_disjoint_stages(n, counts):
    splits = scene_splits(n)
    assert len(splits) == n
    assert (splits.count("train"), splits.count("val"), splits.count("test")) == counts
    held = [i for i, s in enumerate(splits) if s != "train"]
    if len(held) > 1:  # spread over the scenes (so over the four locations), alternately val and test
        assert [splits[i] for i in held] == ["val", "test"] * (len(held) // 2) + ["val"] * (len(held) % 2)
        assert max(b - a for a, b in zip(held, held[1:], strict=False)) <= 2 * n / len(held)


def test_hold_out_is_deterministic_and_spread():
    names = [f"scene-{i:04d}" for i in range(100)]
    kept, held = hold_out(list(reversed(names)), 10)
    assert len(held) == 10 and len(kept) == 90 and not set(kept) & set(held)
    assert held == sorted(held) and held == hold_out(names, 10)[1]
    assert kept == [n for n in reversed(names) if n not in held]  # the training order is kept
    for bad in (0, 100):
        with pytest.raises(ConfigError, match="val_holdout"):
            hold_out(names, bad)


def test_pon_split_reports_its_val_and_can_select_on_held_out_training_scenes():
    pon = pon_split()
    plain = NuScenesDataModule(dataroot="/nowhere", version="v1.0-trainval", split="pon").split_scenes()
    assert plain["test"] == plain["val"] == pon["val"] and plain["train"] == pon["train"]
    held = NuScenesDataModule(
        dataroot="/nowhere", version="v1.0-trainval", split="pon", val_holdout=48
    ).split_scenes()
    assert held["test"] == pon["val"] and len(held["val"]) == 48 and len(held["train"]) == 698 - 48
    assert set(held["val"]) <= set(pon["train"]) and not set(held["val"]) & set(held["train"])
    chosen = NuScenesDataModule(
        dataroot="/nowhere", version="v1.0-trainval", split="pon", val_scenes=pon["train"][:2]
    ).split_scenes()
    assert chosen["val"] == chosen["test"] == pon["train"][:2]  # explicit val: test reports it too
    with pytest.raises(ConfigError, match="val_holdout"):
        NuScenesDataModule(val_holdout=-1)

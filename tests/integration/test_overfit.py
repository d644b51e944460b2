"""The full model (Img + BEV + Temp, light backbone) learns: it overfits a handful of warped-world clips."""

from __future__ import annotations

import functools
import warnings

import lightning as L
import pytest
import torch

from bevlab.geometry import BEVGrid
from bevlab.models import MaskedMax, ResidualBEVDecoder, ResNetBackbone, StaticObjectImageBranch
from bevlab.tasks import BEVSegmentationTask
from bevlab.testing import WarpedWorldDataModule


def overfit(steps: int, clips: int, objects: tuple[str, ...] = ()) -> dict[str, float]:
    L.seed_everything(0, verbose=False)
    dm = WarpedWorldDataModule(
        train_clips=clips,
        image_size=(64, 112),
        grid=BEVGrid(-12.0, 12.0, 1.0, 25.0, 0.5),
        object_classes=objects,
        val_on_train=True,
        batch_size=2,
    )
    task = BEVSegmentationTask(
        backbone=ResNetBackbone("resnet18", 2, out_channels=32),
        image_branch=functools.partial(StaticObjectImageBranch, channels=32),
        aggregator=MaskedMax,
        bev_decoder=functools.partial(ResidualBEVDecoder, channels=32, blocks=2, up_channels=32),
        class_names=dm.class_names,
        static_classes=dm.static_classes,
        object_classes=dm.object_classes,
        grid=dm.grid,
        margins=(4.0, 4.0, 4.0),
        class_frequencies=dm.class_frequencies(),
        optimizer=functools.partial(torch.optim.Adam, lr=3e-3),
    )
    epochs = steps // -(-clips // 2)
    trainer = L.Trainer(
        max_epochs=epochs,
        logger=False,
        enable_checkpointing=False,
        enable_progress_bar=False,
        enable_model_summary=False,
        num_sanity_val_steps=0,
        check_val_every_n_epoch=epochs,
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        trainer.fit(task, dm)
    return {k: float(v) for k, v in trainer.callback_metrics.items()}


def test_full_model_overfits_drivable_area():
    metrics = overfit(steps=60, clips=4)
    assert metrics["val/iou/drivable_area"] >= 0.8, metrics


@pytest.mark.slow
def test_full_model_overfits_every_class_with_objects():
    metrics = overfit(steps=300, clips=4, objects=("car",))
    assert metrics["val/iou/drivable_area"] >= 0.9, metrics
    assert metrics["val/iou_mean"] >= 0.6, metrics

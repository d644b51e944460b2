"""BEVSegmentationTask: steps, metrics and evaluation results, checkpoints, optimisers, layout errors (the
reporting callbacks: tests/unit/callbacks)."""

from __future__ import annotations

import functools

import lightning as L
import pytest
import torch

from bevlab.geometry import BEVGrid
from bevlab.models import MaskedMax, ResidualBEVDecoder, ResNetBackbone, StaticObjectImageBranch
from bevlab.tasks import BEVSegmentationTask
from bevlab.testing import WarpedWorldDataModule

GRID = BEVGrid(-8.0, 8.0, 1.0, 17.0, 0.5)


def tiny(dm: WarpedWorldDataModule, **kwargs) -> BEVSegmentationTask:
    torch.manual_seed(0)
    args = dict(
        backbone=ResNetBackbone(out_channels=16),
        image_branch=functools.partial(StaticObjectImageBranch, channels=8),
        aggregator=MaskedMax,
        bev_decoder=functools.partial(ResidualBEVDecoder, channels=16, blocks=1, up_channels=8),
        class_names=dm.class_names,
        static_classes=dm.static_classes,
        object_classes=dm.object_classes,
        grid=dm.grid,
        margins=(2.0, 2.0, 2.0),
        class_frequencies=dm.class_frequencies(),
    )
    args.update(kwargs)
    return BEVSegmentationTask(**args)


def trainer(tmp_path, **kwargs) -> L.Trainer:
    defaults = dict(
        default_root_dir=tmp_path,
        max_epochs=1,
        logger=False,
        enable_checkpointing=False,
        enable_progress_bar=False,
        enable_model_summary=False,
        num_sanity_val_steps=0,
    )
    defaults.update(kwargs)
    return L.Trainer(**defaults)


@pytest.fixture
def dm():
    return WarpedWorldDataModule(
        train_clips=2,
        val_clips=2,
        image_size=(40, 64),
        grid=GRID,
        object_classes=("car",),
        predict_occlusion=True,
    )


def test_fit_and_test_log_the_metrics_and_keep_the_results_but_report_nothing(dm, tmp_path, capsys):
    task = tiny(dm)
    t = trainer(tmp_path)  # no bevlab.callbacks: the task alone prints and draws nothing
    t.fit(task, dm)
    assert "BEV IoU" not in capsys.readouterr().out and not (tmp_path / "val_images").exists()
    metrics = t.callback_metrics
    for key in (
        "val/iou/drivable_area",
        "val/iou_fov/car",
        "val/iou_mean",
        "val/iou_fov_mean",
        "val/4-Mean",
        "val/loss",
        "train/loss",
        "train/loss_bev",
        "train/loss_image_objects",
    ):
        assert key in metrics, key
    results = task.evaluation_results["val"]
    assert results["split"] == "val (WarpedWorldDataModule: 2 scenes)" and results["samples"] == 2
    assert results["settings"]["visible"]["iou"]["drivable_area"] == pytest.approx(
        float(metrics["val/iou/drivable_area"])
    )
    assert results["settings"]["visible"]["iou"]["occlusion"] is None  # the flat world occludes nothing
    t.test(task, dm)
    assert "test/iou/walkway" in t.callback_metrics
    assert task.evaluation_results["test"]["split"] == "test (WarpedWorldDataModule: 2 scenes)"


def test_evaluation_steps_return_the_logits_for_callbacks(dm):
    import warnings

    task = tiny(dm).eval()
    batch = next(iter(dm.val_dataloader()))
    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore")  # self.log() without a trainer
        out = task.validation_step(batch, 0)
    assert out["logits"].shape == (2, len(dm.class_names), *dm.grid.shape)


def test_val_images_is_accepted_and_ignored_with_a_warning(dm, caplog):
    task = tiny(dm, val_images=3)  # older configs and checkpoints have it
    assert "val_images is ignored" in caplog.text and "ValidationPictures" in caplog.text
    assert task.hparams["val_images"] == 3


def test_load_from_checkpoint_gives_identical_outputs(dm, tmp_path):
    task = tiny(dm, eval_pose_noise_std=0.0)
    t = trainer(tmp_path, max_steps=2, limit_val_batches=0)
    t.fit(task, dm)
    path = tmp_path / "model.ckpt"
    t.save_checkpoint(path)
    # built in Python, the hyperparameters hold the injected objects: load them with weights_only=False
    restored = BEVSegmentationTask.load_from_checkpoint(path, weights_only=False)
    batch = next(iter(dm.val_dataloader()))
    task.eval(), restored.eval()
    with torch.no_grad():
        assert torch.equal(task(batch).bev, restored(batch).bev)
    assert restored.class_names == task.class_names and restored.grid == task.grid
    assert torch.equal(restored.loss.positive_weight, task.loss.positive_weight)


def test_scheduler_follows_the_monitor(dm):
    task = tiny(
        dm,
        optimizer=functools.partial(torch.optim.SGD, lr=0.01),
        lr_scheduler=functools.partial(torch.optim.lr_scheduler.ReduceLROnPlateau, mode="max"),
    )
    config = task.configure_optimizers()
    assert (
        isinstance(config["optimizer"], torch.optim.SGD)
        and config["lr_scheduler"]["monitor"] == "val/iou_mean"
    )


def test_frozen_parameters_are_not_optimised(dm):
    task = tiny(dm, backbone=ResNetBackbone(out_channels=16, frozen_stages=3))
    params = task.configure_optimizers().param_groups[0]["params"]
    assert all(p.requires_grad for p in params)
    assert not any(p is q for p in params for q in task.net.backbone.trunk.parameters())


def test_layout_errors(dm):
    with pytest.raises(ValueError, match="class_names is empty"):
        BEVSegmentationTask()
    with pytest.raises(ValueError, match="must be static_classes"):
        BEVSegmentationTask(
            class_names=["car", "drivable_area"], static_classes=["drivable_area"], object_classes=["car"]
        )


def test_missing_frequencies_fall_back_to_no_class_weights(dm, caplog):
    task = tiny(dm, class_frequencies=None)
    assert task.loss.class_weights is None
    assert "no class_frequencies" in caplog.text


def test_class_weighting_options(dm):
    freqs = dm.class_frequencies()
    frequency = tiny(dm).loss.class_weights  # the default: the paper's frequency scheme
    rarest = min(freqs, key=lambda n: freqs[n] if freqs[n] > 0 else 1.0)
    i, j = dm.class_names.index(max(freqs, key=freqs.get)), dm.class_names.index(rarest)
    assert frequency.positive[i] == 1.0 and frequency.positive[j] > 1.0
    assert torch.equal(frequency.negative, torch.ones(len(dm.class_names)))
    balance = tiny(dm, class_weighting="balance").loss.class_weights
    assert torch.allclose(balance.positive + balance.negative, torch.ones(len(dm.class_names)))
    assert tiny(dm, class_weighting="none").loss.class_weights is None
    from bevlab.errors import ConfigError

    with pytest.raises(ConfigError, match="class_weighting"):
        tiny(dm, class_weighting="inverse")


def _gradients(task: BEVSegmentationTask, batch: dict) -> dict[str, torch.Tensor]:
    task.zero_grad()
    task.train()
    task.loss(task.net(batch), batch)["loss"].backward()
    return {n: p.grad.clone() for n, p in task.named_parameters() if p.grad is not None}


def test_img_rows_get_no_bev_space_gradient(dm):
    """The paper's Img row trains on image-level labels only: changing the BEV labels (image labels kept)
    changes no gradient; the "Img (BEV-supervised)" variant and a BEV decoder do get BEV gradients."""
    from bevlab.testing import random_clip

    batch = random_clip(2, 2, (40, 64), dm.grid, dm.class_names, seed=3)
    other = dict(batch, labels=~batch["labels"])  # every BEV label flipped, image-level labels unchanged
    img = tiny(dm, bev_decoder=None)
    assert "bev" not in img.loss(img.net(batch), batch)
    before, after = _gradients(img, batch), _gradients(img, other)
    assert before and before.keys() == after.keys()
    assert all(torch.equal(before[n], after[n]) for n in before)
    supervised = tiny(dm, bev_decoder=None, supervise_warped_image=True)
    before, after = _gradients(supervised, batch), _gradients(supervised, other)
    assert any(not torch.equal(before[n], after[n]) for n in before)
    assert any(
        not torch.equal(b, a)
        for b, a in zip(
            _gradients(tiny(dm), batch).values(), _gradients(tiny(dm), other).values(), strict=True
        )
    )
    from bevlab.errors import ConfigError

    with pytest.raises(ConfigError, match="supervise_warped_image"):
        tiny(dm, supervise_warped_image=True)

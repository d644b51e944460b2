"""bevlab.callbacks: the IoU table, validation pictures (loggers and PNG files), skipped-sample counts and the
notice of a training stopped before its planned steps, on a tiny task and warped world."""

from __future__ import annotations

import logging
import types

import lightning as L
import numpy as np
import pytest
import torch
from lightning.pytorch.callbacks import ModelCheckpoint
from lightning.pytorch.loggers import CSVLogger, MLFlowLogger, TensorBoardLogger, WandbLogger

from bevlab.callbacks import (
    IoUTable,
    SkippedSamples,
    StoppedEarlyNotice,
    ValidationPictures,
    continue_command,
    default_callbacks,
    log_images,
)
from bevlab.testing import WarpedWorldDataModule
from tests.unit.tasks.test_task import GRID, tiny, trainer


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


def _out(capsys) -> str:
    return " ".join(capsys.readouterr().out.split())


# ----------------------------------------------------------------------------------------------- IoU table
def test_the_table_prints_after_every_validation_and_test(dm, tmp_path, capsys):
    t = trainer(tmp_path, callbacks=[IoUTable()], num_sanity_val_steps=1, max_epochs=2)
    task = tiny(dm)
    t.fit(task, dm)
    out = _out(capsys)
    title = "BEV IoU [%], split 'val (WarpedWorldDataModule: 2 scenes)', 6 classes"
    assert out.count(title) == 2  # two epochs, not the sanity check
    assert "no ground truth (left out of the means): occlusion" in out  # the flat world occludes nothing
    walkway = task.evaluation_results["val"]["settings"]["visible"]["iou"]["walkway"]
    assert f"walkway │ {100 * walkway:.1f}" in out
    t.test(task, dm)
    assert "split 'test (WarpedWorldDataModule: 2 scenes)'" in _out(capsys)


def test_an_epoch_that_computed_nothing_prints_nothing(dm, tmp_path, capsys):
    t = trainer(tmp_path, callbacks=[IoUTable()], limit_val_batches=0)
    t.fit(tiny(dm), dm)
    assert "BEV IoU" not in _out(capsys)


# ------------------------------------------------------------------------------------------------ pictures
def test_pictures_are_png_files_in_the_run_folder_without_a_logger(dm, tmp_path):
    t = trainer(tmp_path, callbacks=[ValidationPictures(count=3)], max_epochs=2)
    t.fit(tiny(dm), dm)
    pictures = sorted((tmp_path / "val_images").glob("*.png"))
    names = ["epoch000_0.png", "epoch000_1.png", "epoch001_0.png", "epoch001_1.png"]  # 2 val clips < 3
    assert [p.name for p in pictures] == names
    from PIL import Image

    image = np.asarray(Image.open(pictures[0]))
    assert image.ndim == 3 and image.shape[2] == 3 and image.dtype == np.uint8 and image.std() > 0


def test_no_pictures_land_in_the_working_directory(dm, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    t = trainer(tmp_path, callbacks=[ValidationPictures()])  # no logger, default_root_dir = working directory
    t.fit(tiny(dm), dm)
    assert not (tmp_path / "val_images").exists()


def test_fast_dev_run_and_count_0_draw_nothing(dm, tmp_path):
    trainer(tmp_path, callbacks=[ValidationPictures()], fast_dev_run=True).fit(tiny(dm), dm)
    trainer(tmp_path, callbacks=[ValidationPictures(count=0)]).fit(tiny(dm), dm)
    assert not (tmp_path / "val_images").exists()
    with pytest.raises(ValueError, match="count must be an integer >= 0"):
        ValidationPictures(count=-1)


def test_tensorboard_takes_the_pictures(dm, tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    logger = TensorBoardLogger(tmp_path, name="tb")
    trainer(tmp_path, logger=logger, callbacks=[ValidationPictures()], log_every_n_steps=1).fit(tiny(dm), dm)
    events = EventAccumulator(logger.log_dir)
    events.Reload()
    assert events.Tags()["images"] == ["val/prediction_0", "val/prediction_1"]
    assert not list(tmp_path.rglob("*.png"))


def test_a_csv_logger_gets_png_files_in_its_folder(dm, tmp_path):
    logger = CSVLogger(tmp_path, name="csv")
    trainer(tmp_path, logger=logger, callbacks=[ValidationPictures(count=1)], log_every_n_steps=1).fit(
        tiny(dm), dm
    )
    folder = tmp_path / "csv" / "version_0"
    assert [p.name for p in (folder / "val_images").glob("*.png")] == ["epoch000_0.png"]
    assert "val/iou_mean" in (folder / "metrics.csv").read_text().splitlines()[0]


class _Wandb(WandbLogger):
    def __init__(self):  # no wandb run: records log_image
        self.calls = []

    def log_image(self, key, images, step=None, **kwargs):
        self.calls.append((key, len(images), step, kwargs))


class _MLflow(MLFlowLogger):
    def __init__(self):  # no tracking server: a client that records log_image
        self.calls = []
        self.client = types.SimpleNamespace(
            log_image=lambda *args, **kwargs: self.calls.append((args, kwargs))
        )

    @property
    def experiment(self):
        return self.client

    @property
    def run_id(self):
        return "run-1"


def test_weights_and_biases_and_mlflow_take_the_pictures_and_others_do_not(tmp_path):
    panels = [np.zeros((4, 6, 3), np.uint8), np.ones((4, 6, 3), np.uint8)]
    wandb, mlflow = _Wandb(), _MLflow()
    assert log_images(wandb, "val/prediction", panels, epoch=2, step=7)
    assert wandb.calls == [("val/prediction", 2, 7, {"caption": ["epoch 2, sample 0", "epoch 2, sample 1"]})]
    assert log_images(mlflow, "val/prediction", panels, epoch=2, step=7)
    assert [(a[0], kw["artifact_file"]) for a, kw in mlflow.calls] == [
        ("run-1", "val_images/epoch002_0.png"),
        ("run-1", "val_images/epoch002_1.png"),
    ]
    assert mlflow.calls[1][0][1] is panels[1]
    assert not log_images(CSVLogger(tmp_path), "val/prediction", panels, epoch=2, step=7)


# ------------------------------------------------------------------------------------------ skipped samples
def test_skipped_samples_are_summed_per_epoch(caplog):
    callback = SkippedSamples()
    trainer = types.SimpleNamespace(
        strategy=types.SimpleNamespace(reduce=lambda tensor, reduce_op: tensor),
        is_global_zero=True,
        current_epoch=4,
    )
    module = types.SimpleNamespace(device=torch.device("cpu"))
    for skipped in ([0, 2], [1, 0]):
        callback.on_train_batch_end(trainer, module, None, {"skipped": torch.tensor(skipped)}, 0)
    callback.on_validation_batch_end(trainer, module, None, {"images": torch.zeros(1)}, 0)  # no skip policy
    with caplog.at_level(logging.WARNING, logger="bevlab"):
        callback.on_train_epoch_end(trainer, module)
        callback.on_validation_epoch_end(trainer, module)
        callback.on_train_epoch_end(trainer, module)  # the next epoch skipped nothing
    assert caplog.messages == [
        "train epoch 4: 3 bad sample(s) were skipped (on_bad_sample=skip); the warnings above name their "
        "files"
    ]


# ------------------------------------------------------------------------------------ training stopped early
@pytest.fixture
def two_batches():
    return WarpedWorldDataModule(train_clips=4, val_clips=2, image_size=(40, 64), grid=GRID, batch_size=2)


def test_a_time_guard_that_stops_training_says_so_below_the_table(two_batches, tmp_path, capsys, monkeypatch):
    import lightning.pytorch.callbacks.timer as timer_module

    clock = iter(range(0, 10**6, 10))  # every reading of the clock is 10 s later
    monkeypatch.setattr(timer_module.time, "monotonic", lambda: float(next(clock)))
    checkpoints = ModelCheckpoint(tmp_path / "ckpt", save_last=True)
    t = trainer(
        tmp_path,
        max_epochs=3,
        max_time={"seconds": 45},
        enable_checkpointing=True,
        callbacks=[IoUTable(), StoppedEarlyNotice(), checkpoints],
    )
    t.fit(tiny(two_batches), two_batches)
    out = _out(capsys)
    steps, planned = t.global_step, 3 * len(two_batches.train_dataloader())
    assert 0 < steps < planned
    assert f"the max_time guard (0:00:45) stopped training after {steps} of {planned} planned steps" in out
    per_epoch = len(two_batches.train_dataloader())
    assert f"(epoch {-(-steps // per_epoch)} of 3)" in out  # the epoch of the last step, not the next one
    assert "The model is under-trained" in out
    last = str(tmp_path / "ckpt" / "last.ckpt")
    resume = f"Continue it: trainer.fit(model, datamodule, ckpt_path='{last}') on a Trainer without max_time"
    assert resume in out
    assert out.rindex("BEV IoU") < out.index("max_time guard")  # after the last table


def test_a_guard_at_the_start_and_a_callback_that_stops_are_told_too(two_batches, tmp_path, capsys):
    trainer(tmp_path, max_epochs=2, max_time={"seconds": 0}, callbacks=[StoppedEarlyNotice()]).fit(
        tiny(two_batches), two_batches
    )
    out = _out(capsys)
    assert "the max_time guard (0:00:00) stopped training after 0 of 4 planned steps (epoch 1 of 2)" in out

    class StopAfterOneStep(L.Callback):
        def on_train_batch_end(self, trainer, *args):
            trainer.should_stop = True

    t = trainer(tmp_path, max_epochs=2, callbacks=[IoUTable(), StopAfterOneStep(), StoppedEarlyNotice()])
    t.fit(tiny(two_batches), two_batches)
    out = _out(capsys)
    stopped = "training stopped early (a callback set trainer.should_stop) after 1 of 4 planned steps"
    assert f"{stopped} (epoch 1 of 2)" in out
    assert "under-trained" in out and "No last.ckpt was saved" in out
    assert out.index("BEV IoU") < out.index("stopped early")  # validation ran before the stop


def test_no_notice_when_every_planned_step_ran(dm, tmp_path, capsys):
    trainer(tmp_path, max_epochs=2, callbacks=[StoppedEarlyNotice()]).fit(tiny(dm), dm)
    assert "planned steps" not in _out(capsys)


def test_the_continue_command_replaces_the_checkpoint_and_lifts_the_time_guard():
    args = ["fit", "--config", "a.yaml", "--ckpt_path", "old.ckpt", "--trainer.max_time=00:00:01:00"]
    assert continue_command(args, "run/last.ckpt", lift_max_time=True) == (
        "bevlab fit --config a.yaml --ckpt_path run/last.ckpt --trainer.max_time null"
    )
    assert continue_command(["fit", "--ckpt_path=x", "--trainer.max_time", "1"], "my run/last.ckpt") == (
        "bevlab fit --trainer.max_time 1 --ckpt_path 'my run/last.ckpt'"
    )


def test_default_callbacks_are_one_of_each():
    names = [type(c).__name__ for c in default_callbacks()]
    assert names == ["IoUTable", "ValidationPictures", "SkippedSamples", "StoppedEarlyNotice"]
    assert isinstance(default_callbacks()[1], ValidationPictures) and default_callbacks()[1].count == 4
    assert isinstance(L.Trainer(callbacks=default_callbacks(), logger=False).callbacks[0], IoUTable)

"""``SkippedSamples``: the number of bad samples a data module skipped, once per epoch."""

from __future__ import annotations

import logging
from collections.abc import Mapping
from typing import Any

import lightning as L
import torch
from lightning.pytorch.callbacks import Callback

log = logging.getLogger("bevlab.callbacks")


class SkippedSamples(Callback):
    """Sum the batches' ``skipped`` counts per stage and warn at the end of an epoch that skipped any.

    The counts come from :mod:`bevlab.data.batch` (a data module's ``on_bad_sample="skip"``); the warning
    sums them over all processes: ``train epoch 3: 2 bad sample(s) were skipped (on_bad_sample=skip); ...``.
    """

    def __init__(self) -> None:
        """Start with no counts."""
        self._counts: dict[str, int] = {}

    def _count(self, batch: Any, stage: str) -> None:
        if isinstance(batch, Mapping) and "skipped" in batch:
            self._counts[stage] = self._counts.get(stage, 0) + int(batch["skipped"].sum())

    def _report(self, trainer: L.Trainer, pl_module: L.LightningModule, stage: str) -> None:
        count = torch.tensor(self._counts.pop(stage, 0), device=pl_module.device)
        count = int(trainer.strategy.reduce(count, reduce_op="sum"))  # every process calls this hook
        if count and trainer.is_global_zero:
            log.warning(
                "%s epoch %d: %d bad sample(s) were skipped (on_bad_sample=skip); the warnings above name "
                "their files",
                stage,
                trainer.current_epoch,
                count,
            )

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx) -> None:
        """Add the batch's skipped count to the train stage."""
        self._count(batch, "train")

    def on_validation_batch_end(
        self, trainer, pl_module, outputs, batch, batch_idx, dataloader_idx=0
    ) -> None:
        """Add the batch's skipped count to the val stage."""
        self._count(batch, "val")

    def on_test_batch_end(self, trainer, pl_module, outputs, batch, batch_idx, dataloader_idx=0) -> None:
        """Add the batch's skipped count to the test stage."""
        self._count(batch, "test")

    def on_train_epoch_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        """Warn about the train samples skipped this epoch, if any."""
        self._report(trainer, pl_module, "train")

    def on_validation_epoch_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        """Warn about the val samples skipped this epoch, if any."""
        self._report(trainer, pl_module, "val")

    def on_test_epoch_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        """Warn about the test samples skipped this epoch, if any."""
        self._report(trainer, pl_module, "test")


__all__ = ["SkippedSamples"]

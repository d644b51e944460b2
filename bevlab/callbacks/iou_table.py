"""``IoUTable``: the per-class IoU table in the console after every validation and test epoch."""

from __future__ import annotations

from typing import Any

import lightning as L
from lightning.pytorch.callbacks import Callback


class IoUTable(Callback):
    """Print the per-class IoU table of every validation and test epoch.

    The table holds the visible and FOV settings, GT cells, means and notes; it is printed on rank 0, not for
    the sanity check.

    It presents what the module computed: ``pl_module.evaluation_results[stage]`` in the layout of
    :func:`bevlab.metrics.iou_results` (:class:`~bevlab.tasks.BEVSegmentationTask` fills it at the end of
    every evaluation epoch); an epoch that computed none (e.g. ``limit_val_batches=0``) prints nothing.

    Args:
        title: the table's title, before the split's name.
    """

    def __init__(self, title: str = "BEV IoU [%]") -> None:
        """Keep the title; no table seen yet."""
        self.title = title
        self._before: dict[str, Any] = {}

    def _remember(self, pl_module: L.LightningModule, stage: str) -> None:
        self._before[stage] = getattr(pl_module, "evaluation_results", {}).get(stage)

    def _print(self, trainer: L.Trainer, pl_module: L.LightningModule, stage: str) -> None:
        results = getattr(pl_module, "evaluation_results", {}).get(stage)
        if results is None or results is self._before.get(stage):  # nothing new this epoch
            return
        if trainer.is_global_zero and not trainer.sanity_checking:
            from rich.console import Console

            from bevlab.metrics import results_table

            Console().print(results_table(results, title=self.title))

    def on_validation_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        """Remember the validation results already there, to print only new ones."""
        self._remember(pl_module, "val")

    def on_validation_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        """Print this validation epoch's table, if it computed one."""
        self._print(trainer, pl_module, "val")

    def on_test_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        """Remember the test results already there, to print only new ones."""
        self._remember(pl_module, "test")

    def on_test_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        """Print this test epoch's table, if it computed one."""
        self._print(trainer, pl_module, "test")


__all__ = ["IoUTable"]

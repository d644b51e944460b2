"""``ValidationPictures``: drawings of the first validation samples of every epoch.

They go to the loggers that take images (TensorBoard, Weights & Biases, MLflow), else as PNG files to the
run's folder.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import lightning as L
import numpy as np
from lightning.pytorch.callbacks import Callback
from lightning.pytorch.loggers import Logger

from bevlab.callbacks.run_folder import run_folder

log = logging.getLogger("bevlab.callbacks")
TAG = "val/prediction"


def log_images(logger: Logger, tag: str, images: Sequence[np.ndarray], epoch: int, step: int) -> bool:
    """Send ``images`` (``h w 3`` uint8 RGB) to ``logger`` when it can take images; False when it cannot.

    TensorBoard: ``add_image("<tag>_<i>", ..., global_step=epoch)``; Weights & Biases:
    ``log_image(tag, images, step)`` with ``epoch <e>, sample <i>`` captions; MLflow: ``log_image`` artifacts
    ``val_images/epoch<eee>_<i>.png`` of the logger's run.
    """
    from lightning.pytorch.loggers import MLFlowLogger, TensorBoardLogger, WandbLogger

    if isinstance(logger, TensorBoardLogger):
        for i, image in enumerate(images):
            logger.experiment.add_image(f"{tag}_{i}", image, epoch, dataformats="HWC")
        return True
    if isinstance(logger, WandbLogger):
        captions = [f"epoch {epoch}, sample {i}" for i in range(len(images))]
        logger.log_image(key=tag, images=list(images), step=step, caption=captions)
        return True
    if isinstance(logger, MLFlowLogger):
        for i, image in enumerate(images):
            logger.experiment.log_image(
                logger.run_id, image, artifact_file=f"val_images/epoch{epoch:03d}_{i}.png"
            )
        return True
    return False


class ValidationPictures(Callback):
    """Draw the first ``count`` validation samples of every epoch.

    Each drawing holds ground truth and prediction in class colours and one TP/FN/FP tile per class
    (:func:`bevlab.viz.prediction_panel`; far is up).

    The pictures go to every attached logger that takes images (:func:`log_images`); when none does (no
    logger, CSV), to ``<run folder>/val_images/epoch<eee>_<i>.png``
    (:func:`~bevlab.callbacks.run_folder.run_folder`: the logger's folder, or ``default_root_dir`` when
    there is no logger and it is not the working directory; otherwise nowhere). None during the sanity check
    and under ``fast_dev_run``; drawn on rank 0 only.

    The module's ``validation_step`` returns ``{"logits": b K gh gw}`` and the module has ``class_names``
    and ``thresholds`` (as :class:`~bevlab.tasks.BEVSegmentationTask`).

    Args:
        count: samples drawn per validation epoch (0: none).
    """

    def __init__(self, count: int = 4) -> None:
        """Check ``count``; no panels drawn yet.

        Raises:
            ValueError: ``count`` is not an integer >= 0.
        """
        if not isinstance(count, int) or count < 0:
            raise ValueError(f"ValidationPictures: count must be an integer >= 0, got {count!r}")
        self.count = count
        self._panels: list[np.ndarray] = []

    def _drawing(self, trainer: L.Trainer) -> bool:
        return (
            self.count > 0
            and trainer.is_global_zero
            and not trainer.sanity_checking
            and not trainer.fast_dev_run
            and len(self._panels) < self.count
        )

    def on_validation_epoch_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        """Start the epoch with no panels."""
        self._panels = []

    def on_validation_batch_end(
        self,
        trainer: L.Trainer,
        pl_module: L.LightningModule,
        outputs: Any,
        batch: Any,
        batch_idx: int,
        dataloader_idx: int = 0,
    ) -> None:
        """Draw panels of this batch's samples until ``count`` are drawn (rank 0, when drawing at all)."""
        if not self._drawing(trainer) or not isinstance(outputs, Mapping) or "logits" not in outputs:
            return
        from bevlab.viz import prediction_panel

        logits = outputs["logits"]  # b K gh gw
        region = (batch["valid"] & batch["fov"]).cpu()  # b gh gw
        thresholds = pl_module.thresholds.tolist()
        for i in range(min(logits.shape[0], self.count - len(self._panels))):
            self._panels.append(
                prediction_panel(
                    logits[i].float().cpu(),
                    batch["labels"][i].cpu(),
                    region[i],
                    pl_module.class_names,
                    thresholds,
                )
            )

    def on_validation_epoch_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        """Send or write the epoch's panels (:meth:`write`)."""
        panels, self._panels = self._panels, []
        if panels:
            self.write(trainer, panels, trainer.current_epoch)

    def write(self, trainer: L.Trainer, panels: Sequence[np.ndarray], epoch: int) -> Path | None:
        """Send ``panels`` to the loggers that take images, else write PNGs; returns their folder, if any."""
        taken = [log_images(logger, TAG, panels, epoch, trainer.global_step) for logger in trainer.loggers]
        if any(taken):
            return None
        folder = run_folder(trainer)
        if folder is None:
            return None
        from bevlab.viz import save_png

        for i, panel in enumerate(panels):
            save_png(folder / "val_images" / f"epoch{epoch:03d}_{i}.png", panel)
        return folder / "val_images"


__all__ = ["TAG", "ValidationPictures", "log_images"]

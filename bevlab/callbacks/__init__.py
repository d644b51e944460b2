"""Lightning callbacks that present what the task computes.

The IoU table, validation pictures, skipped samples and a notice when training stopped before its planned
steps.

:class:`~bevlab.tasks.BEVSegmentationTask` only trains and computes (losses, the torchmetrics IoU and
``evaluation_results``); these callbacks report. The shipped configs list them under ``trainer.callbacks``;
the ``bevlab`` CLI adds :func:`default_callbacks` to a config that lists none of them (list any one of them to
choose exactly which run). In Python, pass ``callbacks=default_callbacks()`` to ``L.Trainer``.
"""

from __future__ import annotations

from lightning.pytorch.callbacks import Callback

from bevlab.callbacks.iou_table import IoUTable
from bevlab.callbacks.pictures import ValidationPictures, log_images
from bevlab.callbacks.run_folder import run_folder
from bevlab.callbacks.skipped import SkippedSamples
from bevlab.callbacks.stopped_early import StoppedEarlyNotice, continue_command

REPORTING_CALLBACKS: tuple[type[Callback], ...] = (
    IoUTable,
    ValidationPictures,
    SkippedSamples,
    StoppedEarlyNotice,
)
"""bevlab's reporting callbacks; a configuration listing any of them gets no defaults added."""


def default_callbacks() -> list[Callback]:
    """One of each reporting callback with its defaults (4 validation pictures)."""
    return [IoUTable(), ValidationPictures(), SkippedSamples(), StoppedEarlyNotice()]


__all__ = [
    "REPORTING_CALLBACKS",
    "IoUTable",
    "SkippedSamples",
    "StoppedEarlyNotice",
    "ValidationPictures",
    "continue_command",
    "default_callbacks",
    "log_images",
    "run_folder",
]

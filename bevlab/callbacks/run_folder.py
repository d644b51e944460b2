"""Where a run's own files go (pictures, the saved config) when no logger takes them."""

from __future__ import annotations

from pathlib import Path

import lightning as L


def run_folder(trainer: L.Trainer) -> Path | None:
    """The folder of this run's files, or None when it has none and nothing should be written.

    The first logger's folder (``log_dir`` of TensorBoard / CSV, else its ``save_dir``); with no logger,
    ``default_root_dir`` unless that is the working directory (``--trainer.logger false`` without
    ``--trainer.default_root_dir``); None under ``fast_dev_run``. Unlike ``trainer.log_dir`` it broadcasts
    nothing, so rank 0 may call it alone.
    """
    from lightning.pytorch.loggers import CSVLogger, TensorBoardLogger

    if trainer.fast_dev_run:
        return None
    if trainer.loggers:
        logger = trainer.loggers[0]
        folder = logger.log_dir if isinstance(logger, (TensorBoardLogger, CSVLogger)) else logger.save_dir
        return Path(folder or trainer.default_root_dir)
    root = Path(trainer.default_root_dir)
    return None if root.resolve() == Path.cwd().resolve() else root


__all__ = ["run_folder"]

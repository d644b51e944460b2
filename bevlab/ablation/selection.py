"""Checkpoint selection on held-out data: the protocol of a study (docs/ablation.md, "Selection and test").

``bevlab ablate`` adds :class:`HeldOutSelection` to every ``bevlab fit`` it starts. With
``selection: best`` (the default) the run's ModelCheckpoint picks the best checkpoint by a validation metric,
so the val stage must share no scene with the test stage that the grid reports; with ``selection: last`` the
last checkpoint is tested and validation only informs. Either way the callback writes ``selection.json``
next to the run's checkpoints: what selected the checkpoint, on which data.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Literal

import lightning as L
from lightning.pytorch.callbacks import Callback

from bevlab.errors import ConfigError

Selection = Literal["best", "last"]
SELECTIONS: tuple[str, ...] = ("best", "last")
SELECTION_FILE = "selection.json"


class HeldOutSelection(Callback):
    """At the start of ``fit``, refuse to select checkpoints on data that the test stage reports.

    The callback also records the selection in ``<default_root_dir>/selection.json``.

    Args:
        selection: ``best`` (ModelCheckpoint's monitored metric picks the checkpoint: the val and test stages
            must be scene-disjoint) or ``last`` (the last checkpoint is tested).
    """

    def __init__(self, selection: Selection = "best") -> None:
        """Check the selection's name (a :class:`~bevlab.errors.ConfigError` for any but best and last)."""
        if selection not in SELECTIONS:
            raise ConfigError(f"must be one of {SELECTIONS}, got {selection!r}", field="selection")
        self.selection = selection

    def setup(self, trainer: L.Trainer, pl_module: L.LightningModule, stage: str) -> None:
        """For ``fit``: check the selection against the data and write ``selection.json`` (rank 0).

        Args:
            trainer: the trainer (its checkpoint callbacks, data module and ``default_root_dir``).
            pl_module: the model.
            stage: the trainer's stage; only ``fit`` is checked.

        Raises:
            ConfigError: ``best`` without a monitored ModelCheckpoint, or with a val stage that may share
                scenes with the test stage (or does not say which scenes it holds).
        """
        if stage != "fit":
            return
        record = selection_record(trainer, self.selection)
        if self.selection == "best":
            if not record["monitor"]:
                raise ConfigError(
                    "selection 'best' needs a ModelCheckpoint callback with a monitored metric "
                    "(e.g. monitor: val/iou_mean); or select the last checkpoint (selection: last)",
                    field="selection",
                )
            if record["overlap"] is None:
                raise ConfigError(
                    f"{record['data']} does not say which scenes its val and test stages hold "
                    "(stage_scenes), so selection on val cannot be checked against the reported test data; "
                    "use selection: last",
                    field="selection",
                )
            if record["overlap"]:
                shared = sorted(set(record["val_scenes"]) & set(record["test_scenes"]))
                raise ConfigError(
                    f"checkpoints would be selected on {record['val']}, which shares {len(shared)} scene(s) "
                    f"with the reported {record['test']} (e.g. {', '.join(shared[:3])}); give the data a "
                    "scene-disjoint val stage (the synthetic split, or val_holdout / val_scenes), or select "
                    "the last checkpoint (selection: last)",
                    field="selection",
                )
        if trainer.is_global_zero:
            from bevlab.io import atomic_write_json

            atomic_write_json(Path(trainer.default_root_dir) / SELECTION_FILE, record)


def selection_record(trainer: L.Trainer, selection: str) -> dict:
    """What selects the checkpoint of a run and on which data (the content of ``selection.json``)."""
    from bevlab.data.base import BEVDataModule

    dm = trainer.datamodule
    monitors = [cb.monitor for cb in trainer.checkpoint_callbacks if getattr(cb, "monitor", None)]
    record: dict = {
        "selection": selection,
        "monitor": monitors,
        "data": type(dm).__name__ if dm is not None else None,
        "limit_val_batches": trainer.limit_val_batches,
        "overlap": None,
    }
    if isinstance(dm, BEVDataModule):
        val, test = dm.stage_scenes("val"), dm.stage_scenes("test")
        record.update(val=dm.split_description("val"), test=dm.split_description("test"))
        if val is not None and test is not None:
            record.update(val_scenes=list(val), test_scenes=list(test), overlap=dm.selection_overlaps_test())
    return record


def describe_selection(record: dict | None) -> str:
    """One line for tables: ``best val/iou_mean on val (...: 5 scenes)`` or ``last checkpoint``."""
    if not record:
        return ""
    if record.get("selection") == "last":
        return "last checkpoint"
    monitor = ", ".join(record.get("monitor") or []) or "?"
    limit = record.get("limit_val_batches")
    part = "" if limit in (None, 1.0) else f", first {limit} batches"
    return f"best {monitor} on {record.get('val', 'val')}{part}"


def read_selection(folder: Path) -> dict | None:
    """``selection.json`` of a run folder, or None."""
    path = Path(folder) / SELECTION_FILE
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None


__all__ = ["SELECTIONS", "SELECTION_FILE", "HeldOutSelection", "describe_selection", "read_selection"]

"""Base class of every BEV data module (an extension point: datasets register by subclassing it)."""

from __future__ import annotations

from collections.abc import Sequence

import lightning as L

from bevlab.data.protocol import OCCLUSION
from bevlab.geometry import BEVGrid

STAGES = ("train", "val", "test")
"""The data of a study: ``train``, ``val`` (checkpoint selection) and ``test`` (the reported figures)."""


class BEVDataModule(L.LightningDataModule):
    """A LightningDataModule of clips that follow :mod:`bevlab.data.batch`.

    Subclasses set ``grid``, ``static_classes``, ``object_classes`` and ``predict_occlusion`` in
    ``__init__`` (before any data is touched), so the CLI can size the model's heads from them.

    Stages: ``train_dataloader`` trains, ``val_dataloader`` is what checkpoints are selected on and
    ``test_dataloader`` what is reported (``bevlab test``). A data module that knows its scenes says so with
    :meth:`stage_scenes`, so that studies can check that selection and reported data are disjoint.
    """

    grid: BEVGrid
    static_classes: tuple[str, ...]
    object_classes: tuple[str, ...]
    predict_occlusion: bool

    @property
    def class_names(self) -> tuple[str, ...]:
        """Channel order of ``labels`` and of the model's BEV logits."""
        occ = (OCCLUSION,) if self.predict_occlusion else ()
        return (*self.static_classes, *self.object_classes, *occ)

    def stage_scenes(self, stage: str) -> Sequence[str] | None:
        """The scene (log) names of a stage (``train``, ``val``, ``test``), or None when unknown."""
        return None

    def split_description(self, stage: str) -> str:
        """What a stage's data is, for tables and results files.

        For example ``test (NuScenesDataModule, split=synthetic: 5 scenes)``.
        """
        scenes = self.stage_scenes(stage)
        count = "" if scenes is None else f": {len(scenes)} scene{'s' * (len(scenes) != 1)}"
        return f"{stage} ({type(self).__name__}{count})"

    def selection_overlaps_test(self) -> bool | None:
        """Whether the val stage (checkpoint selection) shares scenes with the test stage (reported figures).

        Returns:
            None when the data module does not know its scenes.
        """
        val, test = self.stage_scenes("val"), self.stage_scenes("test")
        if val is None or test is None:
            return None
        return bool(set(val) & set(test))

"""Base class of every BEV data module (an extension point: datasets register by subclassing it)."""

from __future__ import annotations

import lightning as L

from bevlab.data.protocol import OCCLUSION
from bevlab.geometry import BEVGrid


class BEVDataModule(L.LightningDataModule):
    """A LightningDataModule of clips that follow :mod:`bevlab.data.batch`.

    Subclasses set ``grid``, ``static_classes``, ``object_classes`` and ``predict_occlusion`` in
    ``__init__`` (before any data is touched), so the CLI can size the model's heads from them.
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

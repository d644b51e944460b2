"""Datasets, label protocol and data modules.

``BEVDataModule``, ``NuScenesDataModule`` and ``Argoverse2DataModule`` are imported on first access, so that
label generation (``bevlab prepare``) does not pay for importing Lightning.
"""

from __future__ import annotations

import importlib
from typing import Any

_LAZY = {
    "Argoverse2DataModule": "bevlab.data.argoverse2",
    "BEVDataModule": "bevlab.data.base",
    "NuScenesDataModule": "bevlab.data.nuscenes",
}

__all__ = ["Argoverse2DataModule", "BEVDataModule", "NuScenesDataModule"]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'bevlab.data' has no attribute {name!r}")

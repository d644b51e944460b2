"""Datasets, label protocol and data modules.

``BEVDataModule`` and ``NuScenesDataModule`` are imported on first access, so that label generation
(``bevlab prepare``) does not pay for importing Lightning.
"""

from __future__ import annotations

import importlib
from typing import Any

_LAZY = {"BEVDataModule": "bevlab.data.base", "NuScenesDataModule": "bevlab.data.nuscenes"}

__all__ = ["BEVDataModule", "NuScenesDataModule"]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'bevlab.data' has no attribute {name!r}")

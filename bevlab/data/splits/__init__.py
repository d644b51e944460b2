"""Scene splits: PON's (shipped, see README.md here), the official nuScenes one, the synthetic world's."""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path

SYNTHETIC_SPLIT_FILE = "bevlab_split.json"
"""Written by the synthetic generator into ``<dataroot>/<version>/``: ``{"train": [...], "val": [...],
"test": [...]}`` (scene-disjoint; worlds made before generator version 2 have no ``test``)."""


def _lines(name: str) -> list[str]:
    text = resources.files(__package__).joinpath(name).read_text()
    return [line.strip() for line in text.splitlines() if line.strip()]


def pon_split() -> dict[str, list[str]]:
    """PON's nuScenes split (Roddick & Cipolla, CVPR 2020): 698 train and 148 val scene names."""
    return {"train": _lines("pon_nuscenes_train.txt"), "val": _lines("pon_nuscenes_val.txt")}


def official_split(version: str) -> dict[str, list[str]]:
    """nuscenes-devkit's split: ``train``/``val``; ``mini_train``/``mini_val`` for v1.0-mini."""
    from nuscenes.utils.splits import create_splits_scenes

    splits = create_splits_scenes()
    if "mini" in version:
        return {"train": list(splits["mini_train"]), "val": list(splits["mini_val"])}
    return {"train": list(splits["train"]), "val": list(splits["val"])}


def synthetic_split(dataroot: str | Path, version: str) -> dict[str, list[str]]:
    """The split file the synthetic generator wrote (``<dataroot>/<version>/bevlab_split.json``).

    Returns:
        ``train``, ``val`` and, when the world has one, ``test`` scene names.

    Raises:
        ValueError: the file is missing or lacks ``train`` or ``val``.
    """
    path = Path(dataroot) / version / SYNTHETIC_SPLIT_FILE
    if not path.is_file():
        raise ValueError(f"split 'synthetic': no split file {path} (made by 'bevlab synth')")
    data = json.loads(path.read_text())
    if not isinstance(data, dict) or not {"train", "val"} <= set(data):
        raise ValueError(f"split file {path} must hold {{'train': [...], 'val': [...], 'test': [...]}}")
    return {k: list(data[k]) for k in ("train", "val", "test") if data.get(k)}


__all__ = ["SYNTHETIC_SPLIT_FILE", "official_split", "pon_split", "synthetic_split"]

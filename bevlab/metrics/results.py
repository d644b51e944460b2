"""Machine-readable IoU results: what ``bevlab validate/test --results FILE`` writes.

The ablation runner reads them.

The numbers are the computed :class:`~bevlab.metrics.BEVIoU` metrics of the task (the one IoU protocol), as
fractions in [0, 1]; ``null`` stands for a class without ground truth (left out of the means). Layout::

    {"format": "bevlab-iou-results/1", "stage": "test", "split": "test (NuScenesDataModule, ...)",
     "classes": ["drivable_area", ...], "samples": 400,
     "settings": {"visible": {"iou": {"drivable_area": 0.71, ...}, "means": {"mean": ..., "4-Mean": ...,
                                                                         "7-Mean": ...},
                              "gt_cells": {"drivable_area": 123456, ...}},
                  "fov": {...}}}
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from bevlab.io import atomic_write_json
from bevlab.metrics.iou import BEVIoU

RESULTS_FORMAT = "bevlab-iou-results/1"


def _number(value: Any) -> float | None:
    value = float(value)
    return None if math.isnan(value) else value


def iou_results(metrics: Sequence[BEVIoU], stage: str, split: str) -> dict[str, Any]:
    """The computed metrics (one per setting, same classes) as a JSON-ready dictionary (layout above)."""
    if not metrics:
        raise ValueError("iou_results: no metrics given")
    names = list(metrics[0].class_names)
    settings: dict[str, Any] = {}
    for m in metrics:
        if list(m.class_names) != names:
            raise ValueError(
                f"iou_results: metrics over different classes: {names} and {list(m.class_names)}"
            )
        values, totals = m.compute(), m.totals()  # every process's counts
        settings[m.setting] = {
            "iou": {n: _number(values[f"iou/{n}"]) for n in names},
            "means": {k: _number(v) for k, v in values.items() if not k.startswith("iou/")},
            "gt_cells": dict(zip(names, (int(v) for v in totals["gt"].tolist()), strict=True)),
        }
    return {
        "format": RESULTS_FORMAT,
        "stage": stage,
        "split": split,
        "classes": names,
        "samples": int(metrics[0].totals()["samples"]),
        "settings": settings,
    }


def write_results(path: str | Path, results: Mapping[str, Any]) -> Path:
    """Write ``results`` as JSON atomically (a temporary file renamed), creating the folder."""
    return atomic_write_json(path, results, sort_keys=False)


def read_results(path: str | Path) -> dict[str, Any]:
    """Read a results file, checking its format (errors name the file)."""
    path = Path(path)
    try:
        results = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise ValueError(f"IoU results {path}: unreadable ({err})") from err
    if not isinstance(results, dict) or results.get("format") != RESULTS_FORMAT:
        raise ValueError(f"IoU results {path}: not a {RESULTS_FORMAT} file")
    return results

"""The per-class IoU table printed after validation and test (rich).

It is made from computed metrics or from their results (:mod:`bevlab.metrics.results`, the layout the task
keeps in ``evaluation_results``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from rich.table import Table

from bevlab.metrics.iou import MEAN_GROUPS, BEVIoU
from bevlab.metrics.results import iou_results

SETTING_NOTES = {
    "visible": "visible = valid FOV cells not occluded (the paper's standard)",
    "fov": "FOV = every valid cell in the camera's field of view (the paper's '(F)')",
}


def _fmt(value: float | None) -> str:
    return "[dim]n/a (no GT)[/dim]" if value is None or math.isnan(value) else f"{100 * value:.1f}"


def iou_table(metrics: Sequence[BEVIoU], split: str, title: str = "BEV IoU [%]") -> Table:
    """A table with one row per class and per mean, one column per metric (setting).

    Args:
        metrics: computed :class:`BEVIoU` instances over the same classes (e.g. visible and FOV).
        split: name of the evaluated split, printed in the title.
        title: the table's title, before the split.
    """
    if not metrics:
        raise ValueError("iou_table: no metrics given")
    return results_table(iou_results(metrics, stage="", split=split), title=title)


def results_table(results: Mapping[str, Any], title: str = "BEV IoU [%]") -> Table:
    """The table of :func:`iou_table` from IoU results: one column per setting, in the results' order.

    The results come from :func:`bevlab.metrics.iou_results`, or from a results file read with
    :func:`bevlab.metrics.read_results`.

    Args:
        results: IoU results (``classes``, ``split`` and per setting ``iou``, ``means``, ``gt_cells``).
        title: the table's title, before the split.
    """
    names = list(results["classes"])
    settings: dict[str, Mapping[str, Any]] = dict(results["settings"])
    if not settings:
        raise ValueError("results_table: the results hold no setting")
    first = next(iter(settings.values()))
    gt = [int(first["gt_cells"][n]) for n in names]
    table = Table(title=f"{title}, split '{results['split']}', {len(names)} classes", title_justify="left")
    table.add_column("class")
    for setting in settings:
        table.add_column(setting, justify="right")
    table.add_column("GT cells", justify="right")
    for i, name in enumerate(names):
        table.add_row(name, *(_fmt(s["iou"][name]) for s in settings.values()), str(gt[i]))
    table.add_section()
    for key in ("mean", *MEAN_GROUPS):
        if key in first["means"]:
            members = names if key == "mean" else MEAN_GROUPS[key]
            table.add_row(
                f"[bold]{key}[/bold] ({len(members)} classes)",
                *(_fmt(s["means"][key]) for s in settings.values()),
                "",
            )
    missing = [n for i, n in enumerate(names) if gt[i] == 0]
    notes = list(dict.fromkeys(SETTING_NOTES[s] for s in settings if s in SETTING_NOTES))
    notes.append("IoU = sum TP / (TP + FP + FN) over the whole split; occlusion is scored on the FOV")
    if missing:
        notes.append(f"no ground truth (left out of the means): {', '.join(missing)}")
    table.caption = "; ".join(notes)
    table.caption_justify = "left"
    return table

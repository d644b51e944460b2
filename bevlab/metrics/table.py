"""The per-class IoU table printed after validation and test (rich)."""

from __future__ import annotations

import math
from collections.abc import Sequence

from rich.table import Table

from bevlab.metrics.iou import MEAN_GROUPS, BEVIoU

SETTING_NOTES = {
    "visible": "visible = valid FOV cells not occluded (the paper's standard)",
    "fov": "FOV = every valid cell in the camera's field of view (the paper's '(F)')",
}


def _fmt(value: float) -> str:
    return "[dim]n/a (no GT)[/dim]" if math.isnan(value) else f"{100 * value:.1f}"


def iou_table(metrics: Sequence[BEVIoU], split: str, title: str = "BEV IoU [%]") -> Table:
    """A table with one row per class and per mean, one column per metric (setting).

    Args:
        metrics: computed :class:`BEVIoU` instances over the same classes (e.g. visible and FOV).
        split: name of the evaluated split, printed in the title.
    """
    if not metrics:
        raise ValueError("iou_table: no metrics given")
    names = metrics[0].class_names
    results = [{k: float(v) for k, v in m.compute().items()} for m in metrics]
    gt = metrics[0].gt.tolist()
    table = Table(title=f"{title}, split '{split}', {len(names)} classes", title_justify="left")
    table.add_column("class")
    for m in metrics:
        table.add_column(m.setting, justify="right")
    table.add_column("GT cells", justify="right")
    for i, name in enumerate(names):
        table.add_row(name, *(_fmt(r[f"iou/{name}"]) for r in results), str(gt[i]))
    table.add_section()
    for key in ("mean", *MEAN_GROUPS):
        if key in results[0]:
            members = names if key == "mean" else MEAN_GROUPS[key]
            table.add_row(
                f"[bold]{key}[/bold] ({len(members)} classes)", *(_fmt(r[key]) for r in results), ""
            )
    missing = [n for i, n in enumerate(names) if gt[i] == 0]
    notes = list(dict.fromkeys(SETTING_NOTES[m.setting] for m in metrics if m.setting in SETTING_NOTES))
    notes.append("IoU = sum TP / (TP + FP + FN) over the whole split; occlusion is scored on the FOV")
    if missing:
        notes.append(f"no ground truth (left out of the means): {', '.join(missing)}")
    table.caption = "; ".join(notes)
    table.caption_justify = "left"
    return table

"""Oracle ceilings: the IoU of every oracle over an evaluation split, per class, depth band and setting.

The oracles are those of :mod:`bevlab.evaluation.oracle`; the IoU protocol is the one of every evaluation
(:class:`~bevlab.metrics.BEVIoU`).

Results layout (``bevlab ceiling --results FILE.json``)::

    {"format": "bevlab-ceiling-results/1", "stage": "val", "split": "val (NuScenesDataModule, ...)",
     "classes": [...], "samples": 400,
     "bands": [{"name": "all", "z_min": null, "z_max": null}, {"name": "1-15 m", ...}, ...],
     "geometry": {"image_size": [96, 176], "image_label_size": [96, 176], "frames": 5, ...},
     "ceilings": {"img": {"description": "...",
                          "bands": {"all": <bevlab-iou-results/1>, "1-15 m": <bevlab-iou-results/1>, ...}},
                  "img_temp": {...}, ...}}

Each ``bands`` entry is a complete :func:`bevlab.metrics.iou_results` dictionary (what ``bevlab validate
--results`` writes), fractions in [0, 1], ``null`` for a class without ground truth in that band.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import torch
from rich.table import Table

from bevlab.errors import ConfigError
from bevlab.evaluation.oracle import ORACLES, OracleNet
from bevlab.geometry import BEVGrid
from bevlab.io import atomic_write_text
from bevlab.metrics import DEFAULT_BANDS, SETTINGS, BEVIoU, DepthBand, iou_results

CEILING_FORMAT = "bevlab-ceiling-results/1"
ALL = "all"
"""The band name of the whole grid (no depth restriction)."""


class CeilingMetrics:
    """One :class:`BEVIoU` per oracle, band (``all`` and ``bands``) and setting (visible, FOV).

    Args:
        class_names: the channel order of labels and logits.
        thresholds: the model's (``class_thresholds``).
        kinds: the oracles scored.
        bands: the depth bands besides ``all``.
        grid: the target grid.
    """

    def __init__(
        self,
        class_names: Sequence[str],
        thresholds: float | Sequence[float] | Mapping[str, float],
        kinds: Sequence[str],
        bands: Sequence[DepthBand],
        grid: BEVGrid,
    ) -> None:
        """Build the band masks on ``grid`` and one metric pair per oracle and band."""
        self.class_names, self.kinds, self.bands = tuple(class_names), tuple(kinds), tuple(bands)
        self.masks: dict[str, torch.Tensor | None] = {ALL: None, **{b.name: b.mask(grid) for b in bands}}
        self.metrics = {
            (kind, band): [BEVIoU(self.class_names, s, thresholds) for s in SETTINGS]
            for kind in self.kinds
            for band in self.masks
        }

    def to(self, device: torch.device | str) -> CeilingMetrics:
        """Move every metric and band mask to ``device``; returns self."""
        for pair in self.metrics.values():
            for m in pair:
                m.to(device)
        self.masks = {k: None if v is None else v.to(device) for k, v in self.masks.items()}
        return self

    def update(self, predictions: Mapping[str, torch.Tensor], batch: Mapping[str, torch.Tensor]) -> None:
        """Count one batch: ``predictions`` ``{kind: b K gh gw logits}`` against the batch's labels."""
        labels, fov, visible, valid = (batch[k] for k in ("labels", "fov", "visible", "valid"))
        for (kind, band), pair in self.metrics.items():
            for m in pair:
                m.update(predictions[kind], labels, fov, visible, valid, region=self.masks[band])

    def results(self, stage: str, split: str, geometry: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """The results dictionary (module docstring); ``stage`` ``val`` or ``test``, ``split`` its name."""
        band_list = [{"name": ALL, "z_min": None, "z_max": None}] + [
            {"name": b.name, "z_min": b.z_min, "z_max": b.z_max} for b in self.bands
        ]
        ceilings = {
            kind: {
                "description": ORACLES[kind],
                "bands": {band: iou_results(self.metrics[(kind, band)], stage, split) for band in self.masks},
            }
            for kind in self.kinds
        }
        first = self.metrics[(self.kinds[0], ALL)][0]
        return {
            "format": CEILING_FORMAT,
            "stage": stage,
            "split": split,
            "classes": list(self.class_names),
            "samples": int(first.samples),
            "bands": band_list,
            "geometry": dict(geometry or {}),
            "ceilings": ceilings,
        }


def oracle_geometry(oracle: OracleNet, batch: Mapping[str, torch.Tensor]) -> dict[str, Any]:
    """What the ceilings depend on besides the labels: sizes, grids, strides, the temporal aggregator."""
    return {
        "image_size": list(batch["images"].shape[-2:]),
        "image_label_size": list(batch["image_labels"].shape[-2:]),
        "frames": int(batch["images"].shape[1]),
        "grid": oracle.grid.to_dict(),
        "extended_grid": oracle.extended_grid.to_dict(),
        "image_stride": oracle.image_stride,
        "feature_stride": 8,
        "bev_stride": oracle.bev_stride,
        "temporal_aggregator": type(oracle.temporal).__name__,
        "pose_noise_std": oracle.reference.pose_noise_std,
    }


def compute_ceilings(
    oracle: OracleNet,
    batches: Iterable[Mapping[str, Any]],
    class_names: Sequence[str],
    thresholds: float | Sequence[float] | Mapping[str, float] = 0.5,
    bands: Sequence[DepthBand] = DEFAULT_BANDS,
    kinds: Sequence[str] | None = None,
    stage: str = "val",
    split: str = "val",
    device: torch.device | str = "cpu",
) -> dict[str, Any]:
    """Score every oracle of ``kinds`` over ``batches``; returns the results dictionary (module docstring).

    Args:
        oracle: the oracle network (its grids, strides and temporal aggregator).
        batches: the evaluation batches, e.g. a DataLoader, wrapped in a progress bar or cut to a number of
            batches by the caller.
        class_names: the channel order of labels and logits.
        thresholds: the model's (``class_thresholds``).
        bands: the depth bands besides ``all``.
        kinds: the oracles scored (:data:`~bevlab.evaluation.ORACLES`); None: all.
        stage: ``val`` or ``test``.
        split: the split's name, for the results.
        device: where the oracles and metrics run.

    Raises:
        ConfigError: ``batches`` yielded no batch.
    """
    kinds = tuple(ORACLES) if kinds is None else tuple(kinds)
    metrics = CeilingMetrics(class_names, thresholds, kinds, bands, oracle.grid).to(device)
    oracle = oracle.to(device).eval()
    geometry = None
    with torch.inference_mode():
        for batch in batches:
            batch = {k: v.to(device) if isinstance(v, torch.Tensor) else v for k, v in batch.items()}
            geometry = geometry or oracle_geometry(oracle, batch)
            metrics.update(oracle.predict(batch, kinds), batch)
    if geometry is None:
        raise ConfigError(f"the {split} split yielded no batch: there is nothing to score")
    return metrics.results(stage, split, geometry)


# output
def _rows(results: Mapping[str, Any]) -> list[tuple[str, str, str, str, str, float | None, int | None]]:
    """``(ceiling, band, setting, name, kind, iou, gt_cells)`` for every class and mean."""
    rows = []
    for kind, ceiling in results["ceilings"].items():
        for band, res in ceiling["bands"].items():
            for setting, values in res["settings"].items():
                for name, iou in values["iou"].items():
                    rows.append((kind, band, setting, name, "class", iou, values["gt_cells"][name]))
                for name, iou in values["means"].items():
                    rows.append((kind, band, setting, name, "mean", iou, None))
    return rows


def ceiling_csv(results: Mapping[str, Any]) -> str:
    """One row per ceiling, band, setting and class or mean (IoU as a fraction, empty when undefined)."""
    limits = {b["name"]: (b["z_min"], b["z_max"]) for b in results["bands"]}
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(["ceiling", "band", "z_min", "z_max", "setting", "name", "kind", "iou", "gt_cells"])
    for kind, band, setting, name, what, iou, gt in _rows(results):
        lo, hi = limits[band]
        writer.writerow(
            [kind, band, "" if lo is None else lo, "" if hi is None else hi, setting, name, what]
            + ["" if iou is None else f"{iou:.6f}", "" if gt is None else gt]
        )
    return out.getvalue()


def _pct(value: float | None) -> str:
    return "n/a" if value is None or math.isnan(value) else f"{100 * value:.1f}"


def ceiling_markdown(results: Mapping[str, Any], setting: str = "visible") -> str:
    """A Markdown table: one row per ceiling and band, one column per class and mean (IoU %)."""
    first = next(iter(results["ceilings"].values()))["bands"][ALL]["settings"][setting]
    names = list(first["iou"]) + list(first["means"])
    lines = [
        "| ceiling | band | " + " | ".join(names) + " |",
        "|---|---|" + "---:|" * len(names),
    ]
    for kind, ceiling in results["ceilings"].items():
        for band, res in ceiling["bands"].items():
            values = res["settings"][setting]
            cells = [_pct({**values["iou"], **values["means"]}.get(n)) for n in names]
            lines.append(f"| {kind} | {band} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def ceiling_tables(results: Mapping[str, Any]) -> list[Table]:
    """A rich table per ceiling: rows are classes and means, columns the bands, visible then FOV."""
    tables = []
    bands = [b["name"] for b in results["bands"]]
    for kind, ceiling in results["ceilings"].items():
        table = Table(
            title=f"ceiling {kind} [IoU %]: {ceiling['description']}; split '{results['split']}', "
            f"{results['samples']} samples",
            title_justify="left",
        )
        table.add_column("class")
        for setting in SETTINGS:
            for band in bands:
                table.add_column(band if setting == "visible" else f"{band} (F)", justify="right")
        first = ceiling["bands"][ALL]["settings"]["visible"]
        for group, names in (("iou", list(first["iou"])), ("means", list(first["means"]))):
            if group == "means":
                table.add_section()
            for name in names:
                table.add_row(
                    name,
                    *(
                        _pct(ceiling["bands"][band]["settings"][setting][group][name])
                        for setting in SETTINGS
                        for band in bands
                    ),
                )
        table.caption = (
            "visible = valid FOV cells not occluded; (F) = every valid FOV cell; n/a: no ground truth"
        )
        table.caption_justify = "left"
        tables.append(table)
    return tables


WRITERS = {
    ".json": lambda results: json.dumps(results, indent=2) + "\n",
    ".csv": ceiling_csv,
    ".md": lambda results: "\n".join(
        f"{setting}:\n\n{ceiling_markdown(results, setting)}" for setting in SETTINGS
    ),
}
"""``--results`` formats by file extension."""


def write_ceiling_results(path: str | Path, results: Mapping[str, Any]) -> Path:
    """Write ``results`` as JSON, CSV or Markdown (by ``path``'s extension) atomically."""
    path = Path(path)
    writer = WRITERS.get(path.suffix.lower())
    if writer is None:
        raise ConfigError(
            f"{path}: unknown results format {path.suffix!r}; use one of {', '.join(WRITERS)}",
            field="--results",
        )
    return atomic_write_text(path, writer(results))


__all__ = [
    "ALL",
    "CEILING_FORMAT",
    "CeilingMetrics",
    "ceiling_csv",
    "ceiling_markdown",
    "ceiling_tables",
    "compute_ceilings",
    "oracle_geometry",
    "write_ceiling_results",
]

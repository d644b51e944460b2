"""The one IoU protocol of bevlab (docs/protocol.md, "Metric"), as a torchmetrics ``Metric``.

Per class, ``IoU = sum TP / (sum TP + sum FP + sum FN)`` over the **whole evaluation set** (not a mean of
per-image IoUs), counted on the cells of the evaluation region, with ``prediction = sigmoid(logit) >
threshold`` (per-class thresholds). Regions (``setting``):

- ``"visible"`` (the paper's standard): ``valid & fov & visible`` (occluded cells excluded);
- ``"fov"`` (the paper's "(F)"): ``valid & fov``.

The occlusion map is always scored on ``valid & fov`` (within the visible region it has no positives).
An optional ``region`` mask given to ``update`` narrows both settings (e.g. to a depth band); without it the
counts are those of the whole grid.
A class with no ground-truth cell in the region has an undefined IoU: NaN, left out of every mean.
Means: ``mean`` over every class, and the paper's groups when all their classes are predicted:
``4-Mean`` (PON's four static classes), ``7-Mean`` (six static + occlusion), ``14-Mean`` (PON's 14 classes),
``Argoverse-8-Mean`` (PON's Argoverse classes: drivable area + 7 objects; Argoverse 2's pedestrian crossings
and lanes, which no published method reports, stay out of it and show per class).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import torch
from torchmetrics import Metric

from bevlab.data.protocol import (
    OCCLUSION,
    PON_ARGOVERSE_CLASSES,
    PON_NUSCENES_CLASSES,
    PON_STATIC_CLASSES,
    STATIC_CLASSES,
)
from bevlab.errors import ConfigError

SETTINGS = ("visible", "fov")
MEAN_GROUPS: dict[str, tuple[str, ...]] = {
    "4-Mean": PON_STATIC_CLASSES,
    "7-Mean": (*STATIC_CLASSES, OCCLUSION),
    "14-Mean": PON_NUSCENES_CLASSES,
    "Argoverse-8-Mean": PON_ARGOVERSE_CLASSES,
}
"""The paper's means, by name: computed when every class of the group is predicted."""


def class_thresholds(
    class_names: Sequence[str], thresholds: float | Sequence[float] | Mapping[str, float] = 0.5
) -> torch.Tensor:
    """``K`` probability thresholds from one value, a list in class order or a ``{class: value}`` mapping.

    Classes a mapping does not name keep 0.5.

    Raises:
        ConfigError: an unknown class, a list of the wrong length or a threshold outside (0, 1).
    """
    names = tuple(class_names)
    if isinstance(thresholds, Mapping):
        unknown = sorted(set(thresholds) - set(names))
        if unknown:
            raise ConfigError(
                f"unknown classes {unknown}: the data module gives {list(names)}",
                field="thresholds",
            )
        values = [float(thresholds.get(n, 0.5)) for n in names]
    elif isinstance(thresholds, (int, float)):
        values = [float(thresholds)] * len(names)
    else:
        values = [float(v) for v in thresholds]
        if len(values) != len(names):
            raise ConfigError(
                f"{len(values)} values for the data module's {len(names)} classes {list(names)}",
                field="thresholds",
            )
    if not all(0.0 < v < 1.0 for v in values):
        raise ConfigError(f"must lie in (0, 1), got {values}", field="thresholds")
    return torch.tensor(values)


class BEVIoU(Metric):
    """Dataset-level IoU per class on the BEV grid (see the module docstring).

    ``update(logits, labels, fov, visible, valid, region=None)``: ``logits`` ``b K h w`` (float), ``labels``
    ``b K h w`` (bool), masks ``b h w`` (bool); ``region`` (``b h w`` or ``h w`` bool, optional) restricts the
    counted cells further, for every class (e.g. a depth band, :mod:`bevlab.metrics.bands`). ``compute()``
    returns ``{"iou/<class>": ..., "mean": ..., "4-Mean": ...}`` (0-dim tensors; NaN for classes without
    ground truth). ``tp``, ``fp``, ``fn`` and ``gt`` (ground-truth
    cells) are the summed ``K`` counts; ``samples`` counts the evaluated BEV maps.

    With several processes (DDP) ``compute()`` sums the counts of every process (torchmetrics syncs the
    states) and then restores this process's own: read counts for reports with :meth:`totals`, never from the
    state attributes.

    Args:
        class_names: the channel order of logits and labels.
        setting: the region counted, ``"visible"`` or ``"fov"`` (module docstring).
        thresholds: probability thresholds, as :func:`class_thresholds` takes them.
        **kwargs: the arguments of torchmetrics' ``Metric``.
    """

    full_state_update = False
    higher_is_better = True
    is_differentiable = False

    def __init__(
        self,
        class_names: Sequence[str],
        setting: str = "visible",
        thresholds: float | Sequence[float] | Mapping[str, float] = 0.5,
        **kwargs,
    ) -> None:
        """Register the count states (zero) and the thresholds as logits.

        Raises:
            ValueError: ``setting`` is not one of :data:`SETTINGS`.
            ConfigError: bad ``thresholds`` (:func:`class_thresholds`).
        """
        super().__init__(**kwargs)
        if setting not in SETTINGS:
            raise ValueError(f"BEVIoU: setting must be one of {SETTINGS}, got {setting!r}")
        self.class_names = tuple(class_names)
        self.setting = setting
        k = len(self.class_names)
        self.register_buffer(
            "logit_thresholds",
            torch.logit(class_thresholds(self.class_names, thresholds).double()),
            persistent=False,
        )
        self._occlusion = self.class_names.index(OCCLUSION) if OCCLUSION in self.class_names else None
        for name in ("tp", "fp", "fn", "gt"):
            self.add_state(name, default=torch.zeros(k, dtype=torch.long), dist_reduce_fx="sum")
        self.add_state("samples", default=torch.zeros((), dtype=torch.long), dist_reduce_fx="sum")
        self._totals: dict[str, torch.Tensor] | None = None

    def update(
        self,
        logits: torch.Tensor,
        labels: torch.Tensor,
        fov: torch.Tensor,
        visible: torch.Tensor,
        valid: torch.Tensor,
        region: torch.Tensor | None = None,
    ) -> None:
        """Add one batch's TP, FP, FN and ground-truth counts (shapes: the class docstring).

        Raises:
            ValueError: ``logits`` and ``labels`` are not both ``b K h w``, or ``region`` is not on the grid.
        """
        k = len(self.class_names)
        if logits.ndim != 4 or logits.shape[1] != k or labels.shape != logits.shape:
            raise ValueError(
                f"BEVIoU: expected logits and labels b {k} h w, "
                f"got {tuple(logits.shape)} and {tuple(labels.shape)}"
            )
        pred = logits.double() > self.logit_thresholds.view(1, k, 1, 1)  # b K h w
        truth = labels.bool()
        fov_region = (valid & fov).bool()
        if region is not None:
            if region.shape[-2:] != fov_region.shape[-2:]:
                grid_hw = tuple(fov_region.shape[-2:])
                raise ValueError(f"BEVIoU: region {tuple(region.shape)} does not match the grid {grid_hw}")
            fov_region = fov_region & region.bool().to(fov_region.device)  # b h w
        counted = (fov_region & visible.bool()) if self.setting == "visible" else fov_region
        counted = counted[:, None].expand(-1, k, -1, -1).clone()  # b K h w
        if self._occlusion is not None:
            counted[:, self._occlusion] = fov_region
        self.tp += (pred & truth & counted).sum(dim=(0, 2, 3))
        self.fp += (pred & ~truth & counted).sum(dim=(0, 2, 3))
        self.fn += (~pred & truth & counted).sum(dim=(0, 2, 3))
        self.gt += (truth & counted).sum(dim=(0, 2, 3))
        self.samples += logits.shape[0]

    def per_class(self) -> torch.Tensor:
        """``K`` IoU values (float64), NaN where the class has no ground-truth cell."""
        tp, fp, fn = self.tp.double(), self.fp.double(), self.fn.double()
        iou = tp / (tp + fp + fn).clamp_min(1)
        return torch.where(self.gt > 0, iou, torch.full_like(iou, float("nan")))

    def compute(self) -> dict[str, torch.Tensor]:
        """``{"iou/<class>": ..., "mean": ..., "<group>": ...}`` from the counts (0-dim float64 tensors)."""
        # torchmetrics runs this with the states summed over every process: keep those sums for totals()
        self._totals = {name: getattr(self, name).clone() for name in COUNTS}
        iou = self.per_class()
        out = {f"iou/{n}": iou[i] for i, n in enumerate(self.class_names)}
        out["mean"] = _nanmean(iou)
        for group, members in MEAN_GROUPS.items():
            if all(m in self.class_names for m in members):
                out[group] = _nanmean(iou[[self.class_names.index(m) for m in members]])
        return out

    def totals(self) -> dict[str, torch.Tensor]:
        """``tp``, ``fp``, ``fn``, ``gt`` (``K`` each) and ``samples`` of the computed metric, all processes'.

        These summed counts are what tables and results files report. Calls :meth:`compute` (cached after the
        first call; with several processes every process must reach the first call).
        """
        self.compute()
        assert self._totals is not None
        return self._totals

    def reset(self) -> None:
        """Zero the counts and forget the totals of the last :meth:`compute`."""
        super().reset()
        self._totals = None


COUNTS = ("tp", "fp", "fn", "gt", "samples")
"""The count states of :class:`BEVIoU` (summed over batches and processes)."""


def _nanmean(x: torch.Tensor) -> torch.Tensor:
    present = ~torch.isnan(x)
    if not present.any():
        return torch.tensor(float("nan"), dtype=x.dtype, device=x.device)
    return x[present].mean()

"""Contract checkers of the data: a batch, and a data module.

A batch is checked against :mod:`bevlab.data.batch`, a data module against
:class:`~bevlab.data.BEVDataModule`. Like :mod:`bevlab.testing.contracts`, they raise :class:`AssertionError`
naming the broken rule.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import torch

from bevlab.data.base import BEVDataModule
from bevlab.data.batch import OPTIONAL_KEYS, Clip
from bevlab.data.protocol import OCCLUSION
from bevlab.geometry import BEVGrid
from bevlab.testing.contracts import _fail

BATCH_DTYPES: dict[str, torch.dtype] = {
    "images": torch.float32,
    "intrinsics": torch.float64,
    "world_from_cam": torch.float64,
    "ref_index": torch.int64,
    "labels": torch.bool,
    "fov": torch.bool,
    "visible": torch.bool,
    "valid": torch.bool,
    "image_labels": torch.bool,
    "image_mask": torch.bool,
}
"""dtype of every tensor of the batch contract (:mod:`bevlab.data.batch`)."""


def check_batch(
    batch: Mapping[str, Any],
    class_names: Sequence[str],
    grid: BEVGrid,
    *,
    image_label_stride: int | None = None,
    who: str = "batch",
) -> None:
    """Check a collated batch against :mod:`bevlab.data.batch`.

    Rules: every key of the contract is there (extra keys are allowed; ``skipped`` may be left out, when
    present it is an int64 ``b`` tensor of counts >= 0); dtypes as :data:`BATCH_DTYPES`;
    shapes agree with ``b t 3 H W`` images, ``K = len(class_names)`` and the grid; image-level maps are at
    ``ceil(H / s), ceil(W / s)`` for ``image_label_stride`` ``s`` (None: some integer stride); images in
    [0, 1]; ``ref_index`` among the frames; intrinsics ``[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`` with
    positive focal lengths; ``world_from_cam`` rigid; ``visible`` inside ``fov``; the occlusion channel (when
    predicted) is ``fov & ~visible``; one ``token`` and ``scene`` string per clip.
    """
    missing = [k for k in Clip.__annotations__ if k not in batch and k not in OPTIONAL_KEYS]
    if missing:
        _fail(who, "keys of the batch contract are missing", ", ".join(missing))
    for key, dtype in BATCH_DTYPES.items():
        if not isinstance(batch[key], torch.Tensor) or batch[key].dtype != dtype:
            got = batch[key].dtype if isinstance(batch[key], torch.Tensor) else type(batch[key]).__name__
            _fail(who, f"'{key}' must be a {dtype} tensor", f"got {got}")
    images = batch["images"]
    if images.ndim != 5 or images.shape[2] != 3:
        _fail(who, "'images' must be b t 3 H W", f"got {tuple(images.shape)}")
    b, t, _, h, w = images.shape
    k = len(class_names)
    ih, iw = batch["image_labels"].shape[-2:]
    strides = [image_label_stride] if image_label_stride else range(1, max(h, w) + 1)
    if not any(math.ceil(h / s) == ih and math.ceil(w / s) == iw for s in strides):
        _fail(
            who,
            f"image-level maps must be at ceil(H / s) x ceil(W / s) of the {h}x{w} images",
            f"got {ih}x{iw}" + (f" for s = {image_label_stride}" if image_label_stride else ""),
        )
    gh, gw = grid.shape
    shapes = {
        "intrinsics": (b, t, 3, 3),
        "world_from_cam": (b, t, 4, 4),
        "ref_index": (b,),
        "labels": (b, k, gh, gw),
        "fov": (b, gh, gw),
        "visible": (b, gh, gw),
        "valid": (b, gh, gw),
        "image_labels": (b, t, k, ih, iw),
        "image_mask": (b, t, 1, ih, iw),
    }
    for key, shape in shapes.items():
        if tuple(batch[key].shape) != shape:
            _fail(who, f"'{key}' must have shape {shape}", f"got {tuple(batch[key].shape)}")
    if images.numel() and (images.min() < 0 or images.max() > 1):
        _fail(
            who,
            "'images' must be RGB in [0, 1]",
            f"range [{float(images.min()):.3g}, {float(images.max()):.3g}]",
        )
    ref = batch["ref_index"]
    if ((ref < 0) | (ref >= t)).any():
        _fail(who, f"'ref_index' must index one of the {t} frames", f"got {ref.tolist()}")
    kk = batch["intrinsics"]
    if not (
        torch.equal(kk[..., 2, :], kk.new_tensor([0.0, 0.0, 1.0]).expand_as(kk[..., 2, :]))
        and (kk[..., 1, 0] == 0).all()
        and (kk[..., 0, 0] > 0).all()
        and (kk[..., 1, 1] > 0).all()
    ):
        _fail(who, "'intrinsics' must be [[fx, s, cx], [0, fy, cy], [0, 0, 1]] with fx, fy > 0")
    pose = batch["world_from_cam"]
    rot = pose[..., :3, :3]
    eye = torch.eye(3, dtype=pose.dtype).expand_as(rot)
    bottom = pose.new_tensor([0.0, 0.0, 0.0, 1.0]).expand_as(pose[..., 3, :])
    if not (
        torch.allclose(rot @ rot.transpose(-1, -2), eye, atol=1e-6)
        and torch.equal(pose[..., 3, :], bottom)
        and (torch.linalg.det(rot) > 0).all()
    ):
        _fail(who, "'world_from_cam' must be rigid (a rotation and a translation, last row 0 0 0 1)")
    if (batch["visible"] & ~batch["fov"]).any():
        _fail(who, "'visible' must lie inside 'fov'")
    if OCCLUSION in class_names:
        occ = batch["labels"][:, list(class_names).index(OCCLUSION)]
        if not torch.equal(occ, batch["fov"] & ~batch["visible"]):
            _fail(who, "the occlusion channel must be 'fov' and not 'visible' (fov & occluded)")
    for key in ("token", "scene"):
        value = batch[key]
        if (
            not isinstance(value, (list, tuple))
            or len(value) != b
            or not all(isinstance(v, str) for v in value)
        ):
            _fail(who, f"'{key}' must be a list of {b} strings (one per clip)", f"got {value!r:.80}")
    if "skipped" in batch:
        skipped = batch["skipped"]
        if (
            not isinstance(skipped, torch.Tensor)
            or skipped.dtype != torch.int64
            or tuple(skipped.shape) != (b,)
        ):
            got = f"{skipped.dtype} {tuple(skipped.shape)}" if isinstance(skipped, torch.Tensor) else skipped
            _fail(who, f"'skipped' must be an int64 tensor of shape ({b},)", f"got {got}")
        if (skipped < 0).any():
            _fail(who, "'skipped' must count bad samples (>= 0)", f"got {skipped.tolist()}")


def check_datamodule(
    datamodule: BEVDataModule,
    *,
    loaders: Sequence[str] = ("train", "val"),
    prepare: bool = True,
) -> None:
    """Check a :class:`~bevlab.data.BEVDataModule`: its class layout and one batch of each loader.

    Rules: ``grid`` (a :class:`~bevlab.geometry.BEVGrid`), ``static_classes``, ``object_classes`` (strings)
    and ``predict_occlusion`` (bool) are set in ``__init__``; ``class_names`` are unique; then (after
    ``prepare_data()`` when ``prepare`` and ``setup()`` for the stages the ``loaders`` need) the first batch
    of every ``<loader>_dataloader()`` passes :func:`check_batch` with the module's class names, grid and
    ``image_label_stride`` (when it has one).
    """
    who = type(datamodule).__name__
    if not isinstance(datamodule, BEVDataModule):
        _fail(who, "must be a bevlab.data.BEVDataModule")
    if not isinstance(getattr(datamodule, "grid", None), BEVGrid):
        _fail(
            who, "'grid' must be set in __init__ to a BEVGrid", f"got {getattr(datamodule, 'grid', None)!r}"
        )
    for attr in ("static_classes", "object_classes"):
        value = getattr(datamodule, attr, None)
        if not isinstance(value, (tuple, list)) or not all(isinstance(v, str) for v in value):
            _fail(who, f"'{attr}' must be set in __init__ to a sequence of class names", f"got {value!r}")
    if not isinstance(getattr(datamodule, "predict_occlusion", None), bool):
        _fail(who, "'predict_occlusion' must be set in __init__ to a bool")
    names = datamodule.class_names
    if len(set(names)) != len(names):
        _fail(who, "class names must be unique", f"got {names}")
    stages = {"train": "fit", "val": "fit", "test": "test", "predict": "predict"}
    unknown = [name for name in loaders if name not in stages]
    if unknown:
        raise ValueError(f"check_datamodule: unknown loaders {unknown}; choose from {list(stages)}")
    if prepare:
        datamodule.prepare_data()
    for stage in dict.fromkeys(stages[name] for name in loaders):
        datamodule.setup(stage)
    stride = getattr(datamodule, "image_label_stride", None)
    for name in loaders:
        batch = next(iter(getattr(datamodule, f"{name}_dataloader")()))
        check_batch(batch, names, datamodule.grid, image_label_stride=stride, who=f"{who} {name} batch")


__all__ = ["BATCH_DTYPES", "check_batch", "check_datamodule"]

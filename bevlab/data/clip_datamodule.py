"""``ClipDataModule``: what every data module of clips over a ``bevlab prepare`` label folder shares.

The clip options (frames, reference index, gaps for training and evaluation), image size, image-label stride,
loader options, photometric augmentation, class frequencies from ``stats.json`` and the DataLoaders. A dataset
subclass (nuScenes, Argoverse 2) sets the class layout and builds ``self._datasets`` in ``setup``.
"""

from __future__ import annotations

import logging
from abc import ABCMeta, abstractmethod
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Literal

import numpy as np
import torch
from torch.utils.data import DataLoader

from bevlab.data.base import BEVDataModule
from bevlab.data.clip_dataset import BadSamplePolicy, ClipDataset, EpochShuffle
from bevlab.data.clip_sampler import ClipSampler
from bevlab.data.distributed import eval_sampler, shared_seed
from bevlab.data.labels.manifest import (
    GENERATOR_VERSION,
    MANIFEST,
    Manifest,
    file_formats,
    read_manifest,
    read_stats,
    total_stats,
)
from bevlab.data.protocol import NUSCENES_LAYOUT, OCCLUSION, LabelLayout
from bevlab.errors import ConfigError, DataError
from bevlab.geometry import BEVGrid

log = logging.getLogger("bevlab.data")
CLASS_SETTINGS = ("static", "static_object")
MAX_IMAGE_SIDE = 8192
"""Largest ``image_size`` side (the paper trains at 448 x 800; larger is a typo that exhausts memory)."""
MAX_BATCH_SIZE = 4096
"""Largest ``batch_size`` (4096 clips of 5 frames at 448 x 800 are 86 GB: more is a typo, not a batch)."""
MAX_WORKERS = 1024
"""Largest ``num_workers`` (each is a process)."""


def resolve_classes(
    classes: str | Sequence[str], layout: LabelLayout = NUSCENES_LAYOUT
) -> tuple[tuple[str, ...], tuple[str, ...], bool]:
    """``(static_classes, object_classes, predict_occlusion)`` of a class setting or an explicit list.

    ``static``: the dataset's static classes + occlusion; ``static_object``: PON's classes (its static classes
    and the objects), no occlusion; a list: the named classes, reordered static / objects / occlusion.
    """
    if isinstance(classes, str):
        if classes == "static":
            return layout.static_classes, (), True
        if classes == "static_object":
            return layout.pon_static_classes, layout.object_classes, False
        raise ConfigError(
            f"must be one of {CLASS_SETTINGS} or a list of class names, got {classes!r}", field="classes"
        )
    names = list(classes)
    known = (*layout.static_classes, *layout.object_classes, OCCLUSION)
    unknown = [c for c in names if c not in known]
    if unknown or not names or len(set(names)) != len(names):
        raise ConfigError(f"{unknown or names} invalid (each once, from {', '.join(known)})", field="classes")
    return (
        tuple(c for c in names if c in layout.static_classes),
        tuple(c for c in names if c in layout.object_classes),
        OCCLUSION in names,
    )


def check_label_manifest(
    folder: Path,
    dataset: str,
    version: str,
    grid: BEVGrid,
    camera: str,
    command: str,
    layout: LabelLayout = NUSCENES_LAYOUT,
) -> Manifest:
    """The manifest of a ``bevlab prepare`` folder, checked against what a data module reads from it; errors
    name the folder and end with the ``command`` that makes fitting labels.
    """
    manifest = read_manifest(folder)
    path = folder / MANIFEST
    todo = f"run '{command}'"
    relabel = f"label the data again into a new folder: '{command}'"
    if manifest is None:
        raise DataError("no label manifest: this is not a 'bevlab prepare' folder", path=path, hint=todo)
    problems = [
        ("dataset", manifest.dataset, dataset, todo),
        ("dataset_version", manifest.dataset_version, version, todo),
        ("generator_version", manifest.generator_version, GENERATOR_VERSION, relabel),
        ("grid", manifest.grid, grid, relabel),
        ("formats", manifest.formats, file_formats(layout), relabel),
    ]
    for name, found, wanted, hint in problems:
        if found != wanted:
            raise DataError(
                f"the labels were made with {name} {found!r}; this bevlab needs {wanted!r}",
                path=path,
                field=name,
                hint=hint,
            )
    if camera not in manifest.cameras:
        raise DataError(
            f"the labels hold cameras {manifest.cameras}, not {camera}", path=path, field="cameras", hint=todo
        )
    if not manifest.complete:
        log.warning(
            "labels %s: the last 'bevlab prepare' run did not finish; missing files are errors", folder
        )
    return manifest


class ClipDataModule(BEVDataModule, metaclass=ABCMeta):
    """Shared options and loaders of the clip data modules (see :class:`~bevlab.data.NuScenesDataModule` for
    the meaning of each option).
    """

    layout: LabelLayout = NUSCENES_LAYOUT

    def __init__(
        self,
        *,
        image_size: tuple[int, int],
        train_num_frames: int,
        train_ref_index: int,
        train_gap: tuple[int, int],
        eval_num_frames: int,
        eval_ref_index: int,
        eval_gap: tuple[int, int],
        image_label_stride: int,
        batch_size: int,
        num_workers: int,
        pin_memory: bool,
        augment: bool,
        jitter: tuple[float, float, float, float],
        on_bad_sample: BadSamplePolicy = "fail",
    ) -> None:
        super().__init__()
        if on_bad_sample not in ("fail", "skip"):
            raise ConfigError(f"must be fail or skip, got {on_bad_sample!r}", field="on_bad_sample")
        self.on_bad_sample = on_bad_sample
        if len(tuple(image_size)) != 2 or not all(8 <= v <= MAX_IMAGE_SIDE for v in image_size):
            raise ConfigError(
                f"must be (H, W) with both in 8..{MAX_IMAGE_SIDE}, got {image_size!r}", field="image_size"
            )
        for name, value, top in (
            ("image_label_stride", image_label_stride, 64),
            ("batch_size", batch_size, MAX_BATCH_SIZE),
        ):
            if not isinstance(value, int) or not 1 <= value <= top:
                raise ConfigError(f"must be an integer in 1..{top}, got {value!r}", field=name)
        if not isinstance(num_workers, int) or not 0 <= num_workers <= MAX_WORKERS:
            raise ConfigError(
                f"must be an integer in 0..{MAX_WORKERS}, got {num_workers!r}", field="num_workers"
            )
        if len(tuple(jitter)) != 4 or not all(0 <= j < float("inf") for j in jitter):
            raise ConfigError(
                f"must be 4 non-negative strengths (brightness, contrast, saturation, hue), got {jitter!r}",
                field="jitter",
            )
        self.train_clips = ClipSampler(train_num_frames, train_ref_index, tuple(train_gap), name="train")
        self.eval_clips = ClipSampler(eval_num_frames, eval_ref_index, tuple(eval_gap), name="eval")
        self.image_size = (int(image_size[0]), int(image_size[1]))
        self.image_label_stride = image_label_stride
        self.batch_size, self.num_workers, self.pin_memory = batch_size, num_workers, pin_memory
        self.augment, self.jitter = augment, tuple(jitter)
        self._datasets: dict[str, ClipDataset] = {}
        self._frequencies: dict[str, float] | None = None

    @abstractmethod
    def setup(self, stage: str | None = None) -> None:
        """Index the frames and fill ``self._datasets`` (``train``, ``val``, ``test``: :class:`ClipDataset`;
        ``test`` may be the same object as ``val`` when the data has no separate test scenes).
        """

    @abstractmethod
    def class_frequencies(self) -> dict[str, float]:
        """Positive fraction of each of ``class_names`` on the training split (for focal-loss alpha)."""

    def color_jitter(self) -> torch.nn.Module | None:
        """The training clips' photometric jitter (kornia, the same for every frame of a clip), or None."""
        if not self.augment:
            return None
        from kornia.augmentation import ColorJitter

        b, c, s, hue = self.jitter
        return ColorJitter(b, c, s, hue, p=1.0, same_on_batch=True)

    # ------------------------------------------------------------------------------------------ loaders
    def dataset(self, stage: Literal["train", "val", "test"]) -> ClipDataset:
        """The clips of a stage (``test`` is ``val`` where the data has no separate test scenes)."""
        self.setup()
        if stage not in self._datasets:
            raise ConfigError(f"no {stage!r} stage: the stages are {', '.join(self._datasets)}")
        return self._datasets[stage]

    def stage_scenes(self, stage: str) -> list[str]:
        """The scene (log) names of a stage, in the order its clips come."""
        return list(self.dataset(stage).scenes)

    def split_description(self, stage: str) -> str:
        """``test (NuScenesDataModule, split=synthetic: 5 scenes)``; a test stage that is the val split says
        ``test = val (...)``.
        """
        scenes = self.stage_scenes(stage)
        shared = stage == "test" and self.dataset("test") is self.dataset("val")
        details = ", ".join([type(self).__name__, *self._split_details()])
        name = "test = val" if shared else stage
        return f"{name} ({details}: {len(scenes)} scene{'s' * (len(scenes) != 1)})"

    def _split_details(self) -> list[str]:
        """Words that identify the data of the splits (dataset version, split name), for
        :meth:`split_description`.
        """
        return []

    def _loader(self, stage: str, shuffle: bool) -> DataLoader:
        """Training: shuffled by (torch's seed, epoch), so that resuming at an epoch continues with the same
        data; evaluation: in scene order, each clip once over all processes (see
        :mod:`bevlab.data.distributed`).
        """
        dataset = self.dataset(stage)
        trainer = getattr(self, "trainer", None)
        if shuffle:
            sampler = EpochShuffle(len(dataset), shared_seed(trainer, torch.initial_seed()), self._epoch)
        else:
            sampler = eval_sampler(trainer, dataset, stage)
        return DataLoader(
            dataset,
            batch_size=self.batch_size,
            sampler=sampler,
            num_workers=self.num_workers,
            pin_memory=self.pin_memory,
            persistent_workers=self.num_workers > 0,
        )

    def _epoch(self) -> int | None:
        trainer = getattr(self, "trainer", None)
        return None if trainer is None else int(trainer.current_epoch)

    def train_dataloader(self) -> DataLoader:
        return self._loader("train", shuffle=True)

    def val_dataloader(self) -> DataLoader:
        return self._loader("val", shuffle=False)

    def test_dataloader(self) -> DataLoader:
        """The reported split (scene-disjoint from val where the data has test scenes, else val)."""
        return self._loader("test", shuffle=False)

    def predict_dataloader(self) -> DataLoader:
        """Predictions are made on the test split (as ``test_dataloader``)."""
        return self._loader("test", shuffle=False)

    # --------------------------------------------------------------------------------------- statistics
    def stats_frequencies(self, labels: Path, scenes: Iterable[str], camera: str) -> dict[str, float]:
        """Positive fraction of each of ``class_names`` summed over ``scenes`` of a label folder's
        ``stats.json`` (static classes on visible cells, objects on PON's non-ignored cells, occlusion on FOV
        cells).
        """
        total = total_stats(read_stats(labels), scenes, camera)
        if total.samples == 0:
            raise DataError(
                f"labels {labels}/stats.json has no statistics of the training scenes for {camera}"
            )
        freqs = total.frequencies(self.layout)
        return {name: float(freqs[name]) for name in self.class_names}

    def scan_frequencies(self, stage: str) -> dict[str, float]:
        """Positive fraction of each of ``class_names`` on the visible cells of a split, read file by file."""
        from rich.progress import track

        ds = self.dataset(stage)
        positive = np.zeros(len(self.class_names))
        cells = 0
        for recs in track(list(ds.scenes.values()), description="class frequencies"):
            for r in recs:
                lab = ds.reader.read(r.token, r.intrinsics, r.image_hw[1])
                positive += (lab["labels"] & lab["visible"]).sum(axis=(1, 2))
                cells += int(lab["visible"].sum())
        return dict(zip(self.class_names, (positive / max(cells, 1)).tolist(), strict=True))


__all__ = ["CLASS_SETTINGS", "ClipDataModule", "check_label_manifest", "resolve_classes"]

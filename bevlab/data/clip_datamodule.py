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
    """The manifest of a ``bevlab prepare`` folder, checked against what a data module reads from it.

    Args:
        folder: the label folder.
        dataset: the dataset it must have been made from (``nuscenes``, ``argoverse2``).
        version: the dataset version (nuScenes table folder) or split (Argoverse 2) it must hold.
        grid: the BEV grid the labels must have.
        camera: a camera the labels must hold.
        command: the ``bevlab prepare`` command line that makes fitting labels (ends each error's hint).
        layout: the class layout whose file formats the labels must have.

    Returns:
        The manifest (an incomplete one only logs a warning: missing files are errors later).

    Raises:
        DataError: no manifest, or one made for another dataset, version, generator version, grid, format or
            camera; the error names the folder.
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
    """Options and loaders shared by the clip data modules (nuScenes, Argoverse 2).

    The clip options below are declared here only: a subclass declares its own options, ``image_size`` (the
    default is the dataset's) and ``classes``, and forwards the rest with ``**kwargs``. jsonargparse follows
    that forwarding, so ``bevlab fit --data.help <subclass>`` and ``--print_config`` list these options with
    the help below.

    Clips are ``num_frames`` labelled frames of one camera around a reference frame; gaps count labelled
    frames: nuScenes keyframes (2 Hz), Argoverse 2 frames ``every`` LiDAR sweeps apart (``bevlab prepare
    argoverse2 --every``, default 5: also 2 Hz). See :mod:`bevlab.data.clip_sampler`.

    Args:
        image_size: (H, W) the images are resized to (K scaled to match); each side in 8..8192.
        train_num_frames: frames of a training clip (paper: 4).
        train_ref_index: index of the reference frame in a training clip, 0 the oldest, -1 the newest (paper:
            1, one past frame).
        train_gap: (min, max) labelled frames between consecutive training frames, drawn per interval (paper:
            1-3).
        eval_num_frames: frames of a validation/test clip (paper: 5).
        eval_ref_index: index of the reference frame in an evaluation clip (paper: 1; -1: the online
            setting).
        eval_gap: (min, max) gap of evaluation clips; keep min == max for deterministic evaluation (paper: 3).
        image_label_stride: image-level labels are at ``image_size / stride`` (rounded up); 1..64.
        batch_size: clips per batch.
        num_workers: DataLoader worker processes (0: load in the main process).
        pin_memory: pin batches in page-locked memory (for GPU training).
        augment: photometric jitter of training clips, identical for all frames of a clip (kornia).
        jitter: (brightness, contrast, saturation, hue) strengths of that jitter.
        on_bad_sample: a sample whose image or label file is missing or does not decode: ``fail`` stops the
            run with the file's name; ``skip`` replaces it by the next good sample with a warning, and the
            ``bevlab.callbacks.SkippedSamples`` callback prints the epoch's count at its end (docs/data.md).
    """

    layout: LabelLayout = NUSCENES_LAYOUT

    def __init__(
        self,
        *,
        image_size: tuple[int, int],
        train_num_frames: int = 4,
        train_ref_index: int = 1,
        train_gap: tuple[int, int] = (1, 3),
        eval_num_frames: int = 5,
        eval_ref_index: int = 1,
        eval_gap: tuple[int, int] = (3, 3),
        image_label_stride: int = 4,
        batch_size: int = 2,
        num_workers: int = 0,
        pin_memory: bool = False,
        augment: bool = True,
        jitter: tuple[float, float, float, float] = (0.3, 0.3, 0.3, 0.05),
        on_bad_sample: BadSamplePolicy = "fail",
    ) -> None:
        """Check the clip options and save every init argument (the subclass's too) as hyperparameters.

        Raises:
            ConfigError: an option is out of range (it names the option).
        """
        super().__init__()
        # here, not in each subclass: Lightning collects the init args of every __init__ frame up the chain,
        # so options a subclass forwards in **kwargs are saved with their defaults too (a checkpoint's
        # datamodule_hyper_parameters rebuild the data module, bevlab.inference.checkpoint)
        self.save_hyperparameters()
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
        """Index the frames and fill ``self._datasets`` (``train``, ``val``, ``test``: :class:`ClipDataset`).

        ``test`` may be the same object as ``val`` when the data has no separate test scenes.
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
        """What a stage's data is, e.g. ``test (NuScenesDataModule, split=synthetic: 5 scenes)``.

        A test stage that is the val split says ``test = val (...)``.
        """
        scenes = self.stage_scenes(stage)
        shared = stage == "test" and self.dataset("test") is self.dataset("val")
        details = ", ".join([type(self).__name__, *self._split_details()])
        name = "test = val" if shared else stage
        return f"{name} ({details}: {len(scenes)} scene{'s' * (len(scenes) != 1)})"

    def _split_details(self) -> list[str]:
        """Words that identify the data of the splits (dataset version, split name): see split_description."""
        return []

    def _loader(self, stage: str, shuffle: bool) -> DataLoader:
        """The DataLoader of a stage's clips.

        Training: shuffled by (torch's seed, epoch), so that resuming at an epoch continues with the same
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
        """The training clips, shuffled per epoch (the same order again when a run resumes at that epoch)."""
        return self._loader("train", shuffle=True)

    def val_dataloader(self) -> DataLoader:
        """The checkpoint-selection clips, in scene order, each once over all processes."""
        return self._loader("val", shuffle=False)

    def test_dataloader(self) -> DataLoader:
        """The reported split (scene-disjoint from val where the data has test scenes, else val)."""
        return self._loader("test", shuffle=False)

    def predict_dataloader(self) -> DataLoader:
        """Predictions are made on the test split (as ``test_dataloader``)."""
        return self._loader("test", shuffle=False)

    # --------------------------------------------------------------------------------------- statistics
    def stats_frequencies(self, labels: Path, scenes: Iterable[str], camera: str) -> dict[str, float]:
        """Positive fraction of each of ``class_names`` over ``scenes``, from a label folder's ``stats.json``.

        Static classes count visible cells, objects PON's non-ignored cells, occlusion FOV cells.

        Raises:
            DataError: ``stats.json`` holds no statistics of these scenes for ``camera``.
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

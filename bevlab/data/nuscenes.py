"""nuScenes clips (real data or the synthetic world in nuScenes format) as a :class:`BEVDataModule`.

A clip is ``N`` keyframes of one camera around a reference keyframe (:mod:`bevlab.data.clips`), with every
frame's resized image, scaled K and camera pose, the reference's BEV labels and masks, and every frame's own
labels warped into its image (image-level labels, computed on the fly with the geometry core). Batches follow
:mod:`bevlab.data.batch`. Labels come from a folder written by ``bevlab prepare nuscenes`` or from a folder
written by PON's own generator (14 classes + ignore). See docs/data.md.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import cv2
import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset

from bevlab.data.base import BEVDataModule
from bevlab.data.clips import ClipSampler
from bevlab.data.labels.manifest import MANIFEST, read_manifest, read_stats, total_stats
from bevlab.data.labels.reader import LabelReader, detect_label_format
from bevlab.data.protocol import (
    OBJECT_CLASSES,
    OCCLUSION,
    PON_STATIC_CLASSES,
    STATIC_CLASSES,
)
from bevlab.geometry import BEVGrid, img_from_bev, invert_rigid, scale_intrinsics, warp_bev_to_image

log = logging.getLogger("bevlab.data")

DEFAULT_DATAROOT = "data/synthetic"
"""The built-in synthetic world: generated (with its labels) on first use when missing."""
DEFAULT_VERSION = "v1.0-synth"
CLASS_SETTINGS = ("static", "static_object")
LabelFormat = Literal["auto", "bevlab", "pon"]


def default_labels(dataroot: str | Path, version: str) -> Path:
    """Where labels live when not given: ``<dataroot>-labels/<version>`` (next to the dataroot)."""
    root = Path(dataroot)
    return root.parent / f"{root.name}-labels" / version


def resolve_classes(classes: str | Sequence[str]) -> tuple[tuple[str, ...], tuple[str, ...], bool]:
    """``(static_classes, object_classes, predict_occlusion)`` of a class setting or an explicit list."""
    if isinstance(classes, str):
        if classes == "static":
            return STATIC_CLASSES, (), True
        if classes == "static_object":
            return PON_STATIC_CLASSES, OBJECT_CLASSES, False
        raise ValueError(f"classes must be one of {CLASS_SETTINGS} or a list of class names, got {classes!r}")
    names = list(classes)
    known = (*STATIC_CLASSES, *OBJECT_CLASSES, OCCLUSION)
    unknown = [c for c in names if c not in known]
    if unknown or not names or len(set(names)) != len(names):
        raise ValueError(f"classes: {unknown or names} invalid (each once, from {', '.join(known)})")
    return (
        tuple(c for c in names if c in STATIC_CLASSES),
        tuple(c for c in names if c in OBJECT_CLASSES),
        OCCLUSION in names,
    )


# ----------------------------------------------------------------------------------------------- the index
@dataclass(frozen=True)
class KeyframeRecord:
    """What a clip needs of one camera keyframe (small and picklable; no devkit object)."""

    token: str
    image: str
    """Absolute image path."""
    image_hw: tuple[int, int]
    """Stored image size."""
    intrinsics: np.ndarray
    """``(3, 3)`` float64 K of the stored image."""
    world_from_cam: np.ndarray
    """``(4, 4)`` float64."""


def index_scenes(nusc, camera: str, scenes: Sequence[str]) -> dict[str, list[KeyframeRecord]]:
    """The camera keyframes of each scene, in time order."""
    from bevlab.data.labels.nuscenes import scene_samples, world_from_sensor

    by_name = {s["name"]: s for s in nusc.scene}
    out: dict[str, list[KeyframeRecord]] = {}
    for name in scenes:
        records = []
        for sample in scene_samples(nusc, by_name[name]):
            if camera not in sample["data"]:
                raise ValueError(f"camera {camera!r} missing in sample {sample['token']} of {name}")
            sd = nusc.get("sample_data", sample["data"][camera])
            calib = nusc.get("calibrated_sensor", sd["calibrated_sensor_token"])
            records.append(
                KeyframeRecord(
                    token=sd["token"],
                    image=str((Path(nusc.dataroot) / sd["filename"]).absolute()),
                    image_hw=(int(sd["height"]), int(sd["width"])),
                    intrinsics=np.asarray(calib["camera_intrinsic"], dtype=np.float64),
                    world_from_cam=world_from_sensor(nusc, sd),
                )
            )
        out[name] = records
    return out


# ----------------------------------------------------------------------------------------------- images
def load_image(path: str, stored_hw: tuple[int, int], size_hw: tuple[int, int]) -> np.ndarray:
    """RGB uint8 ``(H, W, 3)`` resized (not cropped) to ``size_hw``; JPEG decoding at 1/2, 1/4 or 1/8 scale
    when that still exceeds the target (faster, and pixel edges still map to pixel edges)."""
    sh, sw = stored_hw
    flag = cv2.IMREAD_COLOR
    for factor, reduced in (
        (8, cv2.IMREAD_REDUCED_COLOR_8),
        (4, cv2.IMREAD_REDUCED_COLOR_4),
        (2, cv2.IMREAD_REDUCED_COLOR_2),
    ):
        if (
            sh % factor == 0
            and sw % factor == 0
            and sh // factor >= size_hw[0]
            and sw // factor >= size_hw[1]
        ):
            flag = reduced
            break
    bgr = cv2.imread(path, flag)
    if bgr is None:
        raise ValueError(f"image {path} is missing or unreadable")
    if bgr.shape[:2] != tuple(size_hw):
        bgr = cv2.resize(bgr, (size_hw[1], size_hw[0]), interpolation=cv2.INTER_AREA)
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


# ---------------------------------------------------------------------------------------------- the dataset
class NuScenesClips(Dataset):
    """Clips of one split: item ``i`` is the clip whose reference is the ``i``-th keyframe (scene order)."""

    def __init__(
        self,
        scenes: dict[str, list[KeyframeRecord]],
        sampler: ClipSampler,
        reader: LabelReader,
        image_size: tuple[int, int],
        image_label_stride: int,
        augment: torch.nn.Module | None = None,
    ):
        self.scenes = scenes
        self.names = list(scenes)
        self.items = [(s, p) for s, name in enumerate(self.names) for p in range(len(scenes[name]))]
        self.sampler, self.reader = sampler, reader
        self.image_size = tuple(image_size)
        self.label_hw = (
            -(-self.image_size[0] // image_label_stride),
            -(-self.image_size[1] // image_label_stride),
        )
        self.augment = augment

    def __len__(self) -> int:
        return len(self.items)

    def __getitem__(self, index: int) -> dict:
        s, ref = self.items[index]
        name = self.names[s]
        frames = self.scenes[name]
        positions = self.sampler.positions(ref, len(frames))
        records = [frames[p] for p in positions]
        h, w = self.image_size
        images = torch.from_numpy(np.stack([load_image(r.image, r.image_hw, (h, w)) for r in records]))
        images = images.permute(0, 3, 1, 2).float().div_(255.0)  # t 3 h w
        if self.augment is not None:
            images = self.augment(images).clamp_(0.0, 1.0)
        intrinsics = torch.stack(
            [scale_intrinsics(torch.from_numpy(r.intrinsics), r.image_hw, (h, w)) for r in records]
        )  # t 3 3
        world_from_cam = torch.from_numpy(np.stack([r.world_from_cam for r in records]))  # t 4 4
        labels = [self.reader.read(r.token, r.intrinsics, r.image_hw[1]) for r in records]
        ref_labels = labels[self.sampler.ref_index]
        image_labels, image_mask = self._image_labels(labels, intrinsics, world_from_cam)
        return {
            "images": images,
            "intrinsics": intrinsics,
            "world_from_cam": world_from_cam,
            "ref_index": torch.tensor(self.sampler.ref_index, dtype=torch.int64),
            "labels": torch.from_numpy(ref_labels["labels"]),
            "fov": torch.from_numpy(ref_labels["fov"]),
            "visible": torch.from_numpy(ref_labels["visible"]),
            "valid": torch.from_numpy(ref_labels["valid"]),
            "image_labels": image_labels,
            "image_mask": image_mask,
            "token": records[self.sampler.ref_index].token,
            "scene": name,
        }

    def _image_labels(self, labels: list[dict], intrinsics: torch.Tensor, world_from_cam: torch.Tensor):
        """Every frame's own BEV labels (and validity) warped into its image plane (nearest)."""
        bev = torch.from_numpy(
            np.stack([np.concatenate([lab["labels"], lab["valid"][None]]) for lab in labels])
        )
        homographies = img_from_bev(intrinsics, invert_rigid(world_from_cam), world_from_cam)  # t 3 3
        warped, hit = warp_bev_to_image(
            bev.float(), homographies, self.reader.grid, self.image_size, self.label_hw, mode="nearest"
        )
        warped = warped > 0.5
        return warped[:, :-1], hit & warped[:, -1:]


# ------------------------------------------------------------------------------------------ the data module
class NuScenesDataModule(BEVDataModule):
    """Clips of nuScenes (or of the synthetic world written in nuScenes format) for training and evaluation.

    Args:
        dataroot: nuScenes dataroot. The default is the built-in synthetic world, generated with its labels on
            first use when missing.
        version: table folder (``v1.0-trainval``, ``v1.0-mini``, ``v1.0-synth``).
        labels: label folder (``bevlab prepare nuscenes --out``, or a folder made by PON's generator); default
            ``<dataroot>-labels/<version>``.
        split: ``pon`` (PON's 698/148 scenes), ``official`` (nuscenes-devkit; mini_train/mini_val on
            v1.0-mini), ``synthetic`` (``<dataroot>/<version>/bevlab_split.json``), or ``auto``: synthetic
            when that file exists, else pon on v1.0-trainval, else official.
        train_scenes: explicit training scene names (override the split's).
        val_scenes: explicit validation scene names (override the split's).
        camera: the camera of the clips.
        image_size: (H, W) the images are resized to (K scaled to match).
        train_num_frames: frames of a training clip (paper: 4).
        train_ref_index: index of the reference frame in a training clip (paper: 1, one past frame).
        train_gap: (min, max) keyframes between consecutive training frames, drawn per interval (paper: 1-3).
        eval_num_frames: frames of a validation/test clip (paper: 5).
        eval_ref_index: index of the reference frame in an evaluation clip (paper: 1).
        eval_gap: (min, max) gap of evaluation clips; keep min == max for deterministic evaluation (paper: 3).
        image_label_stride: image-level labels are at ``image_size / stride`` (rounded up).
        classes: ``static`` (6 static classes + occlusion), ``static_object`` (PON's 14) or a list of names
            (channel order: static classes, objects, occlusion).
        batch_size: clips per batch.
        num_workers: DataLoader worker processes.
        pin_memory: pin batches in page-locked memory (for GPU training).
        augment: photometric jitter of training clips, identical for all frames of a clip (kornia).
        jitter: (brightness, contrast, saturation, hue) strengths of that jitter.
        label_format: ``auto`` (detect), ``bevlab`` or ``pon``.
    """

    def __init__(
        self,
        dataroot: str = DEFAULT_DATAROOT,
        version: str = DEFAULT_VERSION,
        labels: str | None = None,
        split: Literal["auto", "pon", "official", "synthetic"] = "auto",
        train_scenes: list[str] | None = None,
        val_scenes: list[str] | None = None,
        camera: str = "CAM_FRONT",
        image_size: tuple[int, int] = (112, 200),
        train_num_frames: int = 4,
        train_ref_index: int = 1,
        train_gap: tuple[int, int] = (1, 3),
        eval_num_frames: int = 5,
        eval_ref_index: int = 1,
        eval_gap: tuple[int, int] = (3, 3),
        image_label_stride: int = 4,
        classes: str | list[str] = "static",
        batch_size: int = 2,
        num_workers: int = 0,
        pin_memory: bool = False,
        augment: bool = True,
        jitter: tuple[float, float, float, float] = (0.3, 0.3, 0.3, 0.05),
        label_format: LabelFormat = "auto",
    ) -> None:
        super().__init__()
        self.save_hyperparameters()
        if split not in ("auto", "pon", "official", "synthetic"):
            raise ValueError(f"split must be auto, pon, official or synthetic, got {split!r}")
        if label_format not in ("auto", "bevlab", "pon"):
            raise ValueError(f"label_format must be auto, bevlab or pon, got {label_format!r}")
        if len(tuple(image_size)) != 2 or min(image_size) < 8:
            raise ValueError(f"image_size must be (H, W) with both >= 8, got {image_size!r}")
        for name, value in (("image_label_stride", image_label_stride), ("batch_size", batch_size)):
            if not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
        if not isinstance(num_workers, int) or num_workers < 0:
            raise ValueError(f"num_workers must be an integer >= 0, got {num_workers!r}")
        if len(tuple(jitter)) != 4 or min(jitter) < 0:
            raise ValueError(
                f"jitter must be 4 non-negative strengths (brightness, contrast, saturation, hue), "
                f"got {jitter!r}"
            )
        for name, scenes in (("train_scenes", train_scenes), ("val_scenes", val_scenes)):
            if scenes is not None and not scenes:
                raise ValueError(f"{name}: give at least one scene name (or leave it unset)")
        self.train_clips = ClipSampler(train_num_frames, train_ref_index, tuple(train_gap), name="train")
        self.eval_clips = ClipSampler(eval_num_frames, eval_ref_index, tuple(eval_gap), name="eval")
        self.static_classes, self.object_classes, self.predict_occlusion = resolve_classes(classes)
        if label_format == "pon":
            LabelReader(
                "(pon)", "pon", self.static_classes, self.object_classes, self.predict_occlusion, BEVGrid()
            )
        self.grid = BEVGrid()
        self.dataroot, self.version, self.camera = Path(dataroot), version, camera
        self.labels_dir = Path(labels) if labels else default_labels(dataroot, version)
        self.split, self.train_scenes, self.val_scenes = split, train_scenes, val_scenes
        self.image_size = (int(image_size[0]), int(image_size[1]))
        self.image_label_stride = image_label_stride
        self.batch_size, self.num_workers, self.pin_memory = batch_size, num_workers, pin_memory
        self.augment, self.jitter, self.label_format = augment, tuple(jitter), label_format
        self._datasets: dict[str, NuScenesClips] = {}
        self._frequencies: dict[str, float] | None = None

    # ------------------------------------------------------------------------------------------ data on disk
    @property
    def is_default_synthetic(self) -> bool:
        return self.dataroot == Path(DEFAULT_DATAROOT) and self.version == DEFAULT_VERSION

    def prepare_data(self) -> None:
        """Generate the built-in synthetic world and its labels when they are the default and missing."""
        if self.is_default_synthetic and not (self.dataroot / self.version).is_dir():
            try:
                from bevlab.data.synth import generate
            except ImportError as err:
                raise ValueError(
                    f"dataroot {self.dataroot} does not exist and the synthetic world generator "
                    f"is not available ({err})"
                ) from err
            log.info("generating the built-in synthetic world into %s (first use)", self.dataroot)
            generate(self.dataroot, "nuscenes", preset="small", seed=0, version=self.version)
        if self.is_default_synthetic and not (self.labels_dir / MANIFEST).is_file():
            from bevlab.data.labels.nuscenes import prepare_nuscenes

            log.info("preparing the labels of %s into %s (first use)", self.dataroot, self.labels_dir)
            prepare_nuscenes(self.dataroot, self.version, self.labels_dir, cameras=[self.camera])

    def _label_format(self) -> str:
        if not self.labels_dir.is_dir():
            raise ValueError(
                f"labels {self.labels_dir} do not exist: run 'bevlab prepare nuscenes "
                f"--dataroot {self.dataroot} --version {self.version} --out {self.labels_dir} "
                f"--cameras {self.camera}'"
            )
        fmt = detect_label_format(self.labels_dir) if self.label_format == "auto" else self.label_format
        if fmt == "bevlab":
            manifest = read_manifest(self.labels_dir)
            if manifest is None:
                raise ValueError(f"labels {self.labels_dir} has no {MANIFEST} (label_format=bevlab)")
            if manifest.dataset_version != self.version:
                raise ValueError(
                    f"labels {self.labels_dir} were made for {manifest.dataset_version}, "
                    f"not version {self.version}"
                )
            if manifest.grid != self.grid:
                raise ValueError(f"labels {self.labels_dir} use grid {manifest.grid}, not {self.grid}")
            if self.camera not in manifest.cameras:
                raise ValueError(
                    f"labels {self.labels_dir} hold cameras {manifest.cameras}, not {self.camera}: "
                    f"rerun bevlab prepare nuscenes with --cameras {self.camera}"
                )
            if not manifest.complete:
                log.warning(
                    "labels %s: the last 'bevlab prepare' run did not finish; missing files are errors",
                    self.labels_dir,
                )
        return fmt

    def _reader(self) -> LabelReader:
        return LabelReader(
            self.labels_dir,
            self._label_format(),
            self.static_classes,
            self.object_classes,
            self.predict_occlusion,
            self.grid,
        )

    def split_scenes(self, available: Sequence[str] | None = None) -> dict[str, list[str]]:
        """Train and val scene names of the configured split (restricted to ``available`` when given)."""
        from bevlab.data.splits import SYNTHETIC_SPLIT_FILE, official_split, pon_split, synthetic_split

        split = self.split
        if split == "auto":
            if (self.dataroot / self.version / SYNTHETIC_SPLIT_FILE).is_file():
                split = "synthetic"
            else:
                split = "pon" if self.version == "v1.0-trainval" else "official"
        scenes = {
            "pon": pon_split,
            "official": lambda: official_split(self.version),
            "synthetic": lambda: synthetic_split(self.dataroot, self.version),
        }[split]()
        if self.train_scenes is not None:
            scenes["train"] = list(self.train_scenes)
        if self.val_scenes is not None:
            scenes["val"] = list(self.val_scenes)
        if available is not None:
            present = set(available)
            for stage, names in scenes.items():
                option = (
                    f"{stage}_scenes" if getattr(self, f"{stage}_scenes") is not None else f"split={split}"
                )
                missing = [n for n in names if n not in present]
                if missing and option.endswith("_scenes"):
                    raise ValueError(
                        f"{option}: {', '.join(missing[:5])} not in {self.dataroot}/{self.version}"
                    )
                scenes[stage] = [n for n in names if n in present]
                if not scenes[stage]:
                    raise ValueError(
                        f"{option}: none of its {stage} scenes are in {self.dataroot}/{self.version}"
                    )
        return scenes

    # ------------------------------------------------------------------------------------------- datasets
    def setup(self, stage: str | None = None) -> None:
        if self._datasets:
            return
        self.prepare_data()
        from bevlab.data.labels.nuscenes import load_nuscenes

        reader = self._reader()
        nusc = load_nuscenes(self.dataroot, self.version)
        if self.camera not in {s["channel"] for s in nusc.sensor}:
            raise ValueError(f"camera {self.camera!r} is not a sensor of {self.dataroot}/{self.version}")
        scenes = self.split_scenes([s["name"] for s in nusc.scene])
        index = index_scenes(nusc, self.camera, sorted(set(scenes["train"]) | set(scenes["val"])))
        missing = [r.token for recs in index.values() for r in recs if not reader.path(r.token).is_file()]
        if missing:
            raise ValueError(
                f"labels {self.labels_dir} lack {len(missing)} of the keyframes used (e.g. "
                f"{reader.path(missing[0])}): run 'bevlab prepare nuscenes --dataroot {self.dataroot} "
                f"--version {self.version} --out {self.labels_dir} --cameras {self.camera}'"
            )
        augment = None
        if self.augment:
            from kornia.augmentation import ColorJitter

            b, c, s, hue = self.jitter
            augment = ColorJitter(b, c, s, hue, p=1.0, same_on_batch=True)
        common = dict(reader=reader, image_size=self.image_size, image_label_stride=self.image_label_stride)
        self._datasets = {
            "train": NuScenesClips(
                {n: index[n] for n in scenes["train"]}, self.train_clips, augment=augment, **common
            ),
            "val": NuScenesClips({n: index[n] for n in scenes["val"]}, self.eval_clips, **common),
        }
        log.info(
            "nuScenes clips: %d train, %d val (%s, %s, labels %s)",
            len(self._datasets["train"]),
            len(self._datasets["val"]),
            self.version,
            self.camera,
            reader.fmt,
        )

    def dataset(self, stage: Literal["train", "val"]) -> NuScenesClips:
        self.setup()
        return self._datasets[stage]

    def _loader(self, stage: str, shuffle: bool) -> DataLoader:
        return DataLoader(
            self.dataset(stage),
            batch_size=self.batch_size,
            shuffle=shuffle,
            num_workers=self.num_workers,
            pin_memory=self.pin_memory,
            persistent_workers=self.num_workers > 0,
        )

    def train_dataloader(self) -> DataLoader:
        return self._loader("train", shuffle=True)

    def val_dataloader(self) -> DataLoader:
        return self._loader("val", shuffle=False)

    def test_dataloader(self) -> DataLoader:
        """nuScenes has no public test labels: the test stage evaluates the val split."""
        return self._loader("val", shuffle=False)

    def predict_dataloader(self) -> DataLoader:
        return self._loader("val", shuffle=False)

    # ---------------------------------------------------------------------------------------- statistics
    def class_frequencies(self) -> dict[str, float]:
        """Positive fraction of each of ``class_names`` on the training split (for focal-loss alpha).

        Static classes count visible cells, objects PON's non-ignored cells, occlusion FOV cells (from the
        label folder's ``stats.json``; PON-generated folders are scanned once).
        """
        if self._frequencies is None:
            self.prepare_data()
            fmt = self._label_format()
            train = self.split_scenes()["train"]
            if fmt == "bevlab":
                stats = read_stats(self.labels_dir)
                total = total_stats(stats, train, self.camera)
                if total.samples == 0:
                    raise ValueError(
                        f"labels {self.labels_dir}/stats.json has no statistics of the training "
                        f"scenes for {self.camera}"
                    )
                freqs = total.frequencies()
            else:
                freqs = self._scan_frequencies("train")
            self._frequencies = {name: float(freqs[name]) for name in self.class_names}
        return dict(self._frequencies)

    def _scan_frequencies(self, stage: str) -> dict[str, float]:
        from rich.progress import track

        ds = self.dataset(stage)
        positive = np.zeros(len(self.class_names))
        cells = 0
        for recs in track(list(ds.scenes.values()), description="class frequencies"):
            for r in recs:
                lab = ds.reader.read(r.token, r.intrinsics, r.image_hw[1])
                positive += (lab["labels"] & lab["visible"]).sum(axis=(1, 2))
                cells += int(lab["visible"].sum())
        return dict(zip(self.class_names, positive / max(cells, 1), strict=True))


__all__ = [
    "KeyframeRecord",
    "NuScenesClips",
    "NuScenesDataModule",
    "default_labels",
    "index_scenes",
    "load_image",
    "resolve_classes",
]

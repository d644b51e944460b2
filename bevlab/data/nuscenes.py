"""nuScenes clips (real data or the synthetic world in nuScenes format) as a :class:`BEVDataModule`.

A clip is ``N`` keyframes of one camera around a reference keyframe (:mod:`bevlab.data.clip_sampler`), with
every frame's resized image, scaled K and camera pose, the reference's BEV labels and masks, and every frame's
own labels warped into its image (image-level labels, computed on the fly with the geometry core). Batches
follow :mod:`bevlab.data.batch`. Labels come from a folder written by ``bevlab prepare nuscenes`` or from a
folder written by PON's own generator (14 classes + ignore). See docs/data.md.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from functools import partial
from pathlib import Path
from typing import Any, Literal

from bevlab.data.clip_datamodule import ClipDataModule, check_label_manifest, resolve_classes
from bevlab.data.clip_dataset import ClipDataset, FrameRecord, load_image
from bevlab.data.home import data_lock, data_path, not_in_data_home
from bevlab.data.labels.manifest import read_manifest
from bevlab.data.labels.reader import LabelReader, check_label_classes, detect_label_format
from bevlab.errors import ConfigError, DataError
from bevlab.geometry import BEVGrid

log = logging.getLogger("bevlab.data")

DEFAULT_DATAROOT = "synthetic"
"""The built-in synthetic world (in the data home, :mod:`bevlab.data.home`): generated with its labels by
``prepare_data`` on first use."""
DEFAULT_VERSION = "v1.0-synth"
LabelFormat = Literal["auto", "bevlab", "pon"]


def default_labels(dataroot: str | Path, version: str) -> Path:
    """Where labels live when not given: ``<dataroot>-labels/<version>`` (next to the dataroot)."""
    root = Path(dataroot)
    return root.parent / f"{root.name}-labels" / version


# the index
def index_scenes(nusc, camera: str, scenes: Sequence[str]) -> dict[str, list[FrameRecord]]:
    """The camera keyframes of each scene, in time order."""
    from bevlab.data.nuscenes_records import (
        camera_sample_data,
        checked_intrinsics,
        image_size,
        nuscenes_record,
        sample_data_field,
        sample_data_file,
        scene_samples,
        world_from_sensor,
    )

    by_name = {s["name"]: s for s in nusc.scene}
    out: dict[str, list[FrameRecord]] = {}
    for name in scenes:
        records = []
        for sample in scene_samples(nusc, by_name[name]):
            sd = camera_sample_data(nusc, sample, camera, name)
            calib_token = sample_data_field(nusc, sd, "calibrated_sensor_token")
            calib = nuscenes_record(nusc, "calibrated_sensor", calib_token, f"sample_data {sd['token']}")
            records.append(
                FrameRecord(
                    token=sd["token"],
                    image=str(sample_data_file(nusc, sd).absolute()),
                    image_hw=image_size(nusc, sd),
                    intrinsics=checked_intrinsics(calib, nusc),
                    world_from_cam=world_from_sensor(nusc, sd),
                )
            )
        out[name] = records
    return out


def hold_out(train: Sequence[str], count: int) -> tuple[list[str], list[str]]:
    """``(kept, held)``: ``count`` of the ``train`` scene names held out, evenly spread in sorted order.

    Deterministic: the same names give the same split.

    Raises:
        ConfigError: ``count`` is not in ``1 .. len(train) - 1`` (option ``val_holdout``).
    """
    names = sorted(train)
    if not 0 < count < len(names):
        raise ConfigError(
            f"must be between 1 and the number of training scenes - 1 ({len(names) - 1}), got {count}",
            field="val_holdout",
        )
    held = {names[int((k + 0.5) * len(names) / count)] for k in range(count)}
    return [n for n in train if n not in held], [n for n in names if n in held]


# the data module
class NuScenesDataModule(ClipDataModule):
    """Clips of nuScenes (or of the synthetic world written in nuScenes format) for training and evaluation.

    Args:
        dataroot: nuScenes dataroot; a relative path is in the data home (:mod:`bevlab.data.home`). The
            default is the built-in synthetic world, generated with its labels by ``prepare_data`` on first
            use.
        version: table folder (``v1.0-trainval``, ``v1.0-mini``, ``v1.0-synth``).
        labels: label folder (``bevlab prepare nuscenes --out``, or a folder made by PON's generator;
            relative: in the data home); default ``<dataroot>-labels/<version>``.
        split: ``pon`` (PON's 698/148 scenes), ``official`` (nuscenes-devkit; mini_train/mini_val on
            v1.0-mini), ``synthetic`` (``<dataroot>/<version>/bevlab_split.json``: scene-disjoint train, val
            and test), or ``auto``: synthetic when that file exists, else pon on v1.0-trainval, else official.
            ``pon`` and ``official`` have no test scenes of their own: their val scenes are the test stage
            (what ``bevlab test`` reports) and, unless ``val_holdout`` is set, the val stage too.
        train_scenes: explicit training scene names (override the split's).
        val_scenes: explicit validation (checkpoint-selection) scene names (override the split's).
        test_scenes: explicit test (reported) scene names (override the split's).
        val_holdout: hold out this many training scenes, evenly spread over the sorted training list, as the
            val stage (checkpoint selection); the split's own val scenes stay the test stage. The study
            protocol on nuScenes (docs/data.md, "Splits"); 0: keep the split's val stage.
        camera: the camera of the clips.
        image_size: (H, W) the images are resized to (K scaled to match).
        classes: ``static`` (6 static classes + occlusion), ``static_object`` (PON's 14) or a list of names
            (channel order: static classes, objects, occlusion).
        label_format: ``auto`` (detect), ``bevlab`` or ``pon``.
        cache_index: keep the camera-keyframe index in the data home (:mod:`bevlab.data.index_cache`), so
            that only the first ``setup`` on a dataroot loads its tables (the seven a camera index needs); a
            changed table file rebuilds it.
        **kwargs: the clip, loader and augmentation options (``train_num_frames``, ``train_gap``,
            ``batch_size``, ``on_bad_sample``, ...) of :class:`~bevlab.data.clip_datamodule.ClipDataModule`.
    """

    def __init__(
        self,
        dataroot: str = DEFAULT_DATAROOT,
        version: str = DEFAULT_VERSION,
        labels: str | None = None,
        split: Literal["auto", "pon", "official", "synthetic"] = "auto",
        train_scenes: list[str] | None = None,
        val_scenes: list[str] | None = None,
        test_scenes: list[str] | None = None,
        val_holdout: int = 0,
        camera: str = "CAM_FRONT",
        image_size: tuple[int, int] = (112, 200),
        classes: str | list[str] = "static",
        label_format: LabelFormat = "auto",
        cache_index: bool = True,
        **kwargs: Any,
    ) -> None:
        """Check the options; nothing is read from disk until ``prepare_data`` or ``setup``.

        Raises:
            ConfigError: an option is invalid (it names the option).
        """
        super().__init__(image_size=image_size, **kwargs)
        if split not in ("auto", "pon", "official", "synthetic"):
            raise ConfigError(f"must be auto, pon, official or synthetic, got {split!r}", field="split")
        if label_format not in ("auto", "bevlab", "pon"):
            raise ConfigError(f"must be auto, bevlab or pon, got {label_format!r}", field="label_format")
        for name, scenes in (
            ("train_scenes", train_scenes),
            ("val_scenes", val_scenes),
            ("test_scenes", test_scenes),
        ):
            if scenes is not None and not scenes:
                raise ConfigError("give at least one scene name (or leave it unset)", field=name)
        if not isinstance(val_holdout, int) or val_holdout < 0:
            raise ConfigError(f"must be an integer >= 0, got {val_holdout!r}", field="val_holdout")
        self.static_classes, self.object_classes, self.predict_occlusion = resolve_classes(classes)
        if label_format == "pon":
            check_label_classes("pon", self.static_classes, self.object_classes, self.predict_occlusion)
        self.grid = BEVGrid()
        self._dataroot_text = str(dataroot)
        self.dataroot, self.version, self.camera = data_path(dataroot), version, camera
        self.labels_dir = data_path(labels) if labels else default_labels(self.dataroot, version)
        self.split, self.train_scenes, self.val_scenes = split, train_scenes, val_scenes
        self.test_scenes, self.val_holdout = test_scenes, val_holdout
        self.label_format, self.cache_index = label_format, cache_index

    # data on disk
    @property
    def is_default_synthetic(self) -> bool:
        """Whether the dataroot and version are the built-in synthetic world's (``prepare_data`` makes it)."""
        return self.dataroot == data_path(DEFAULT_DATAROOT) and self.version == DEFAULT_VERSION

    def prepare_data(self) -> None:
        """Generate the built-in synthetic world and its labels when they are the default and missing.

        The trainer calls this on one process per node, the ``bevlab`` CLI before it builds the model; runs
        sharing the data home wait for each other. Any other dataroot is left alone.
        """
        if not self.is_default_synthetic or self._synthetic_ready():
            return
        with data_lock(self.dataroot):
            if not (self.dataroot / self.version).is_dir():
                try:
                    from bevlab.data.synth import generate
                except ImportError as err:
                    raise DataError(
                        f"dataroot {self.dataroot} does not exist and the synthetic world generator "
                        f"is not available ({err})"
                    ) from err
                log.info("generating the built-in synthetic world into %s (first use)", self.dataroot)
                generate(self.dataroot, "nuscenes", preset="small", seed=0, version=self.version)
            if not self._labels_complete():  # missing or interrupted: (re)run, it resumes
                from bevlab.data.labels.nuscenes import prepare_nuscenes

                log.info("preparing the labels of %s into %s (first use)", self.dataroot, self.labels_dir)
                prepare_nuscenes(self.dataroot, self.version, self.labels_dir, cameras=[self.camera])

    def _labels_complete(self) -> bool:
        manifest = read_manifest(self.labels_dir)
        return manifest is not None and manifest.complete

    def _synthetic_ready(self) -> bool:
        return (self.dataroot / self.version).is_dir() and self._labels_complete()

    def _require_data(self) -> None:
        """Check that the data ``setup`` and ``class_frequencies`` read exists (they never generate it).

        Raises:
            DataError: the built-in world before ``prepare_data`` made it, or a relative dataroot that is only
                in the working directory; the error says what to do.
        """
        if self.is_default_synthetic and not self._synthetic_ready():
            raise DataError(
                "the built-in synthetic world and its labels are not there yet",
                path=self.dataroot,
                field="dataroot",
                hint="the data module's prepare_data() makes them (bevlab fit/validate/test/predict call it "
                "first); in Python call prepare_data() before setup(), or run "
                f"'bevlab synth --out {self.dataroot}' and 'bevlab prepare nuscenes --dataroot "
                f"{self.dataroot} --version {self.version} --out {self.labels_dir} --cameras {self.camera}'",
            )
        not_in_data_home(self._dataroot_text, self.dataroot, "dataroot")

    def _label_format(self) -> str:
        from bevlab.data.nuscenes_records import check_dataroot

        check_dataroot(self.dataroot, self.version)
        if not self.labels_dir.is_dir():
            raise DataError(
                "the label folder does not exist",
                path=self.labels_dir,
                field="labels",
                hint=f"run 'bevlab prepare nuscenes --dataroot {self.dataroot} --version {self.version} "
                f"--out {self.labels_dir} --cameras {self.camera}'",
            )
        fmt = detect_label_format(self.labels_dir) if self.label_format == "auto" else self.label_format
        if fmt == "bevlab":
            check_label_manifest(
                self.labels_dir,
                "nuscenes",
                self.version,
                self.grid,
                self.camera,
                f"bevlab prepare nuscenes --dataroot {self.dataroot} --version {self.version} "
                f"--out {self.labels_dir} --cameras {self.camera}",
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

    def resolved_split(self) -> str:
        """The split ``auto`` stands for (``synthetic``, ``pon`` or ``official``), or the configured one."""
        from bevlab.data.splits import SYNTHETIC_SPLIT_FILE

        if self.split != "auto":
            return self.split
        if (self.dataroot / self.version / SYNTHETIC_SPLIT_FILE).is_file():
            return "synthetic"
        return "pon" if self.version == "v1.0-trainval" else "official"

    def split_scenes(self, available: Sequence[str] | None = None) -> dict[str, list[str]]:
        """Train, val and test scene names of the configured split (restricted to ``available`` when given).

        A split without test scenes (pon, official, a synthetic world made before generator version 2) reports
        its val scenes (``val_scenes`` when given): ``test`` is ``val``. ``val_holdout`` then moves training
        scenes into ``val``.
        """
        from bevlab.data.splits import official_split, pon_split, synthetic_split

        split = self.resolved_split()
        scenes = {
            "pon": pon_split,
            "official": lambda: official_split(self.version),
            "synthetic": lambda: synthetic_split(self.dataroot, self.version),
        }[split]()
        for stage in ("train", "val", "test"):
            chosen = getattr(self, f"{stage}_scenes")
            if chosen is not None:
                scenes[stage] = list(chosen)
            elif stage == "test":
                scenes.setdefault("test", list(scenes["val"]))
        if available is not None:
            present = set(available)
            for stage, names in scenes.items():
                given = getattr(self, f"{stage}_scenes") is not None
                option = f"{stage}_scenes" if given else f"split={split}"
                missing = [n for n in names if n not in present]
                if missing and given:
                    raise ConfigError(
                        f"{option}: {', '.join(missing[:5])} not in {self.dataroot}/{self.version}"
                    )
                scenes[stage] = [n for n in names if n in present]
                if not scenes[stage]:
                    raise ConfigError(
                        f"{option}: none of its {stage} scenes are in {self.dataroot}/{self.version}"
                    )
        if self.val_holdout:
            scenes["train"], scenes["val"] = hold_out(scenes["train"], self.val_holdout)
        return scenes

    def _split_details(self) -> list[str]:
        details = [self.version, f"split={self.resolved_split()}"]
        return details + ([f"val_holdout={self.val_holdout}"] if self.val_holdout else [])

    # datasets
    def setup(self, stage: str | None = None) -> None:
        """Index the camera keyframes of the split and build the :class:`ClipDataset` of each stage (once).

        ``stage`` is unused: every stage is built. The test stage is the val dataset itself when both have the
        same scenes.

        Raises:
            DataError: the dataroot, tables, label folder or a label file of a keyframe used is missing or
                does not fit (the error names the ``bevlab prepare nuscenes`` command that makes labels).
            ConfigError: the camera is not a sensor of the dataset, or chosen scenes are not in it.
        """
        if self._datasets:
            return
        self._require_data()
        reader = self._reader()
        scenes, index = self._camera_index()
        missing = [r.token for recs in index.values() for r in recs if not reader.path(r.token).is_file()]
        if missing:
            raise DataError(
                f"labels {self.labels_dir} lack {len(missing)} of the keyframes used (e.g. "
                f"{reader.path(missing[0])}): run 'bevlab prepare nuscenes --dataroot {self.dataroot} "
                f"--version {self.version} --out {self.labels_dir} --cameras {self.camera}'"
            )
        common = dict(
            reader=reader,
            image_size=self.image_size,
            image_label_stride=self.image_label_stride,
            on_bad_sample=self.on_bad_sample,
        )
        self._datasets = {
            "train": ClipDataset(
                {n: index[n] for n in scenes["train"]},
                self.train_clips,
                augment=self.color_jitter(),
                **common,
            ),
            "val": ClipDataset({n: index[n] for n in scenes["val"]}, self.eval_clips, **common),
        }
        self._datasets["test"] = (
            self._datasets["val"]
            if scenes["test"] == scenes["val"]
            else ClipDataset({n: index[n] for n in scenes["test"]}, self.eval_clips, **common)
        )
        log.info(
            "nuScenes clips: %d train, %d val, %d test%s (%s, %s, labels %s)",
            len(self._datasets["train"]),
            len(self._datasets["val"]),
            len(self._datasets["test"]),
            " (= val)" if self._datasets["test"] is self._datasets["val"] else "",
            self.version,
            self.camera,
            reader.fmt,
        )

    def _camera_index(self) -> tuple[dict[str, list[str]], dict[str, list[FrameRecord]]]:
        """The split's scenes and their camera keyframes.

        They come from the index cache (``bevlab.data.index_cache``) when it holds them, else from the tables
        (loaded once, then cached; of ``sample_data`` and ``ego_pose`` only the camera's keyframes). Only
        this compact index outlives ``setup``: neither the devkit object nor
        the tables reach the datasets (or the DataLoader workers).
        """
        from bevlab.data.index_cache import CameraIndex, cache_path, read_index, write_index
        from bevlab.data.labels.nuscenes_tables import CAMERA_INDEX_TABLES
        from bevlab.data.nuscenes_records import load_tables

        path = cache_path(self.dataroot, self.version, self.camera) if self.cache_index else None
        cached, nusc = read_index(path), None
        load = partial(load_tables, self.dataroot, self.version, CAMERA_INDEX_TABLES, True, [self.camera])
        if cached is None:
            nusc = load()
            cached = CameraIndex([s["channel"] for s in nusc.sensor], [s["name"] for s in nusc.scene])
        if self.camera not in cached.channels:
            raise ConfigError(f"camera {self.camera!r} is not a sensor of {self.dataroot}/{self.version}")
        scenes = self.split_scenes(cached.scene_names)
        wanted = sorted(set().union(*scenes.values()))
        todo = [n for n in wanted if n not in cached.scenes]
        if todo:
            if nusc is None:
                nusc = load()
            cached.scenes.update(index_scenes(nusc, self.camera, todo))
            del nusc
            write_index(path, cached)
        return scenes, {n: cached.scenes[n] for n in wanted}

    # statistics
    def class_frequencies(self) -> dict[str, float]:
        """Positive fraction of each of ``class_names`` on the training split (for focal-loss alpha).

        Static classes count visible cells, objects PON's non-ignored cells, occlusion FOV cells (from the
        label folder's ``stats.json``; PON-generated folders are scanned once).
        """
        if self._frequencies is None:
            self._require_data()
            if self._label_format() == "bevlab":
                train = self.split_scenes()["train"]
                self._frequencies = self.stats_frequencies(self.labels_dir, train, self.camera)
            else:
                self._frequencies = self.scan_frequencies("train")
        return dict(self._frequencies)


__all__ = [
    "NuScenesDataModule",
    "default_labels",
    "index_scenes",
    "load_image",
    "resolve_classes",
]

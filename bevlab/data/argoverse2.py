"""Argoverse 2 clips (real Sensor Dataset logs or the synthetic world in Argoverse 2 format) as a data module.

The frames of a log are the ones ``bevlab prepare argoverse2`` labelled (every ``every``-th LiDAR sweep with
its synchronised camera image, :func:`~bevlab.data.labels.argoverse2.log_frames`); a clip is ``N`` of them
around a reference frame (:mod:`bevlab.data.clip_sampler`). Poses are in the reference frame's ground frame
(its ego frame lowered onto the road, docs/protocol.md), so hills are handled per reference. Batches follow
:mod:`bevlab.data.batch`; the class lists come from :data:`~bevlab.data.protocol.ARGOVERSE2_LAYOUT`. Splits
are Argoverse 2's own train / val / test folders; the test stage is the val folder where test/ has no labels
(the real test split is not annotated). See docs/data.md.
"""

from __future__ import annotations

import fnmatch
import logging
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from bevlab.data.clip_datamodule import ClipDataModule, check_label_manifest, resolve_classes
from bevlab.data.clip_dataset import ClipDataset, FrameRecord
from bevlab.data.home import data_lock, data_path, not_in_data_home
from bevlab.data.labels.manifest import read_manifest
from bevlab.data.labels.reader import LabelReader
from bevlab.data.protocol import ARGOVERSE2_LAYOUT
from bevlab.errors import ConfigError, DataError
from bevlab.geometry import BEVGrid

log = logging.getLogger("bevlab.data")

DEFAULT_ROOT = "synthetic-av2"
"""The built-in synthetic world in Argoverse 2 format (in the data home, :mod:`bevlab.data.home`), generated
with its labels by ``prepare_data`` on first use."""
DEFAULT_SYNTH = {"preset": "small", "scenes": 8, "samples_per_scene": 8, "image_size": (128, 96), "seed": 0}
"""How the built-in synthetic Argoverse 2 world is generated: 6 train, 1 val and 1 test log of 36 sweeps."""
STAGES = ("train", "val", "test")


def default_labels(root: str | Path) -> Path:
    """Where labels live when not given: ``<root>-labels`` (next to the root), one folder per split."""
    root = Path(root)
    return root.parent / f"{root.name}-labels"


AV2_INDEX_FORMAT = 1
"""Bumped whenever what :func:`index_logs` makes of a log's files changes (its cache,
:mod:`~bevlab.data.index_cache`, is then rebuilt)."""
GROUND_RASTER_FILES = ("*_ground_height_surface____*.npy", "*___img_Sim2_city.json")
"""The files of a log's ``map/`` folder that av2's ``GroundHeightLayer`` reads (its glob patterns)."""


def log_inputs(split_dir: Path, log_id: str, camera: str) -> list[Path]:
    """The files and folders :func:`index_logs` reads for a log: what its cache entry is keyed by.

    They are the pose table, both calibration tables, the LiDAR folder and the camera's folder (listed: their
    modification time changes when a file is added, removed or renamed), the ``map/`` folder and its
    ground-height raster files. A missing ``map/`` folder is still named (so the stats fail and the log is
    indexed, with the error that gives).
    """
    log_dir = split_dir / log_id
    map_dir = log_dir / "map"
    try:
        with os.scandir(map_dir) as entries:
            names = sorted(e.name for e in entries)
    except OSError:
        names = []
    ground = [map_dir / n for n in names if any(fnmatch.fnmatchcase(n, p) for p in GROUND_RASTER_FILES)]
    return [
        log_dir / "city_SE3_egovehicle.feather",
        log_dir / "calibration" / "intrinsics.feather",
        log_dir / "calibration" / "egovehicle_SE3_sensor.feather",
        log_dir / "sensors" / "lidar",
        log_dir / "sensors" / "cameras" / camera,
        map_dir,
        *ground,
    ]


def index_logs(
    split_dir: Path, logs: Sequence[str], camera: str, every: int, *, cache: bool = False
) -> dict[str, list[FrameRecord]]:
    """The labelled frames of each log, in time order, with their poses in the city frame.

    Args:
        split_dir: the split folder holding the logs (``<root>/train``, ...).
        logs: the log ids (folder names) to index.
        camera: the camera of the frames.
        every: the label folder's ``every`` (every ``every``-th LiDAR sweep is a frame).
        cache: read the logs whose inputs (:func:`log_inputs`) are unchanged from the split's index cache in
            the data home (:mod:`bevlab.data.index_cache`), index the others and write them back.

    Raises:
        DataError: a log's pose or calibration file is missing or broken.
        ConfigError: a log has no ``camera``.
        ValueError: a log has no LiDAR sweep or no ground-height raster.
    """
    if not cache:
        return {log_id: _index_log(split_dir, log_id, camera, every) for log_id in logs}
    from bevlab.data import index_cache as ic

    key = ["argoverse2", ic.INDEX_FORMAT, AV2_INDEX_FORMAT, split_dir.absolute(), camera, every]
    path = ic.cache_file(key)
    cached = ic.read_cache(path, ic.Av2SplitIndex) or ic.Av2SplitIndex()
    out: dict[str, list[FrameRecord]] = {}
    built = 0
    for log_id in logs:
        inputs = ic.input_stats(log_inputs(split_dir, log_id, camera))
        entry = cached.logs.get(log_id)
        if entry is not None and inputs is not None and entry.inputs == inputs:
            out[log_id] = entry.frames
            continue
        out[log_id] = _index_log(split_dir, log_id, camera, every)
        built += 1
        if inputs is None:  # an input that cannot be stat'ed: nothing to key the entry by
            cached.logs.pop(log_id, None)
        else:
            cached.logs[log_id] = ic.Av2LogIndex(inputs, out[log_id])
    if built:
        ic.write_cache(path, cached)
    log.info("indexed %d of %d logs of %s (the others: from the index cache %s)", built, len(out), split_dir,
             path)  # fmt: skip
    return out


def _index_log(split_dir: Path, log_id: str, camera: str, every: int) -> list[FrameRecord]:
    from bevlab.data.labels.argoverse2 import Av2Log, log_frames

    data = Av2Log(split_dir, log_id, camera)
    return [
        FrameRecord(
            token=f.key,
            image=str(f.image.absolute()),
            image_hw=data.image_hw,
            intrinsics=data.intrinsics,
            world_from_cam=data.city_from_cam(f.image_ts),
            world_from_ground=data.city_from_ground(f.image_ts),
            distortion=data.distortion,
        )
        for f in log_frames(split_dir, log_id, camera, every)
    ]


class Argoverse2DataModule(ClipDataModule):
    """Clips of Argoverse 2 (or of the synthetic world written in Argoverse 2 format).

    Args:
        root: Argoverse 2 Sensor Dataset root holding ``train/``, ``val/`` (and ``test/``) log folders; a
            relative path is in the data home (:mod:`bevlab.data.home`). The default is the built-in synthetic
            world, generated with its labels by ``prepare_data`` on first use.
        labels: folder holding one ``bevlab prepare argoverse2`` label folder per split (``<labels>/train``,
            ``<labels>/val``, ``<labels>/test``; relative: in the data home); default ``<root>-labels``.
            Without ``<labels>/test`` the test stage (what ``bevlab test`` reports) is the val split.
        train_logs: only these training log ids (default: every log of the train labels).
        val_logs: only these validation log ids (default: every log of the val labels).
        test_logs: only these test log ids (default: every log of the test labels).
        camera: the camera of the clips (portrait ``ring_front_center`` by default).
        image_size: (H, W) the images are resized to (K scaled to match); portrait like the camera.
        classes: ``static`` (drivable_area, ped_crossing, lane + occlusion), ``static_object`` (PON's
            Argoverse classes: drivable_area + 7 objects) or a list of names (static classes, objects,
            occlusion).
        cache_index: keep each split's frame index in the data home (:mod:`bevlab.data.index_cache`), so
            that a later ``setup`` reads a log's pose table, calibration, ground raster and folder listings
            only when one of them changed (their size or modification time; an added or removed image changes
            its folder's).
        **kwargs: the clip, loader and augmentation options (``train_num_frames``, ``train_gap``,
            ``batch_size``, ``on_bad_sample``, ...) of :class:`~bevlab.data.clip_datamodule.ClipDataModule`;
            gaps count labelled frames (0.5 s apart with ``bevlab prepare argoverse2``'s default
            ``--every 5``).
    """

    layout = ARGOVERSE2_LAYOUT

    def __init__(
        self,
        root: str = DEFAULT_ROOT,
        labels: str | None = None,
        train_logs: list[str] | None = None,
        val_logs: list[str] | None = None,
        test_logs: list[str] | None = None,
        camera: str = "ring_front_center",
        image_size: tuple[int, int] = (128, 96),
        classes: str | list[str] = "static",
        cache_index: bool = True,
        **kwargs: Any,
    ) -> None:
        """Check the options; nothing is read from disk until ``prepare_data`` or ``setup``.

        Raises:
            ConfigError: an option is invalid (it names the option).
        """
        super().__init__(image_size=image_size, **kwargs)
        from bevlab.data.labels.argoverse2 import CAMERAS

        if camera not in CAMERAS:
            raise ConfigError(f"camera: unknown {camera!r}; Argoverse 2 cameras are {', '.join(CAMERAS)}")
        for name, logs in (("train_logs", train_logs), ("val_logs", val_logs), ("test_logs", test_logs)):
            if logs is not None and not logs:
                raise ConfigError(f"{name}: give at least one log id (or leave it unset)")
        self.static_classes, self.object_classes, self.predict_occlusion = resolve_classes(
            classes, self.layout
        )
        self.grid = BEVGrid()
        self._root_text = str(root)
        self.root, self.camera = data_path(root), camera
        self.labels_dir = data_path(labels) if labels else default_labels(self.root)
        self.logs = {"train": train_logs, "val": val_logs, "test": test_logs}
        self.cache_index = cache_index

    # data on disk
    @property
    def is_default_synthetic(self) -> bool:
        """Whether ``root`` is the built-in synthetic world (which ``prepare_data`` may generate)."""
        return self.root == data_path(DEFAULT_ROOT)

    def prepare_data(self) -> None:
        """Generate the built-in synthetic world and its labels when they are the default and missing.

        The trainer calls this on one process per node, the ``bevlab`` CLI before it builds the model; runs
        sharing the data home wait for each other. Any other root is left alone.
        """
        if not self.is_default_synthetic or self._synthetic_ready():
            return
        with data_lock(self.root):
            if not all((self.root / s).is_dir() for s in ("train", "val")):
                try:
                    from bevlab.data.synth import generate
                except ImportError as err:
                    raise DataError(
                        f"root {self.root} does not exist and the synthetic world generator is not "
                        f"available ({err})"
                    ) from err
                log.info("generating the built-in synthetic Argoverse 2 world into %s (first use)", self.root)
                generate(self.root, "av2", **DEFAULT_SYNTH)
            from bevlab.data.labels.argoverse2 import prepare_argoverse2

            for stage in self._stages_on_disk():
                if not self._labels_complete(stage):  # missing or interrupted: (re)run, it resumes
                    log.info(
                        "preparing the %s labels of %s into %s (first use)", stage, self.root, self.labels_dir
                    )
                    prepare_argoverse2(self.root, stage, self.labels_dir / stage, camera=self.camera)

    def _labels_complete(self, stage: str) -> bool:
        manifest = read_manifest(self.labels_dir / stage)
        return manifest is not None and manifest.complete

    def _stages_on_disk(self) -> list[str]:
        return [s for s in STAGES if (self.root / s).is_dir()]

    def _synthetic_ready(self) -> bool:
        on_disk = self._stages_on_disk()
        return {"train", "val"} <= set(on_disk) and all(self._labels_complete(s) for s in on_disk)

    def _require_data(self) -> None:
        """Check that the data ``setup`` and ``class_frequencies`` read exists (they never generate it).

        Raises:
            DataError: the built-in world before ``prepare_data`` made it, or a relative root that is only in
                the working directory; the error says what to do.
        """
        if self.is_default_synthetic and not self._synthetic_ready():
            synth = DEFAULT_SYNTH
            h, w = synth["image_size"]
            raise DataError(
                "the built-in synthetic Argoverse 2 world and its labels are not there yet",
                path=self.root,
                field="root",
                hint="the data module's prepare_data() makes them (bevlab fit/validate/test/predict call it "
                "first); in Python call prepare_data() before setup(), or run "
                f"'bevlab synth --format av2 --out {self.root} --preset {synth['preset']} --scenes "
                f"{synth['scenes']} --samples-per-scene {synth['samples_per_scene']} --image-size {h} {w} "
                f"--seed {synth['seed']}' and '{self._command('train')}' (and --split val, test)",
            )
        not_in_data_home(self._root_text, self.root, "root")

    def _command(self, stage: str) -> str:
        return (
            f"bevlab prepare argoverse2 --root {self.root} --split {stage} --out {self.labels_dir / stage} "
            f"--camera {self.camera}"
        )

    def _stage_logs(self, stage: str) -> tuple[list[str], int]:
        """The log ids of a stage (the label folder's, or the chosen subset) and the folder's ``every``."""
        folder = self.labels_dir / stage
        if not folder.is_dir():
            raise DataError(f"labels {folder} do not exist: run '{self._command(stage)}'")
        manifest = check_label_manifest(
            folder, "argoverse2", stage, self.grid, self.camera, self._command(stage), self.layout
        )
        if manifest.formats.get("pon", {}).get("classes") != list(self.layout.pon_classes):
            raise DataError(f"labels {folder} use other classes than {self.layout.pon_classes}")
        chosen = self.logs[stage]
        if chosen is not None:
            missing = [log_id for log_id in chosen if log_id not in manifest.scenes]
            if missing:
                raise ConfigError(f"{stage}_logs: {', '.join(missing[:5])} not labelled in {folder}")
            return list(chosen), int(manifest.options.get("every", 1))
        if not manifest.scenes:
            raise DataError(f"labels {folder} hold no log: run '{self._command(stage)}'")
        return list(manifest.scenes), int(manifest.options.get("every", 1))

    def _reader(self, stage: str) -> LabelReader:
        return LabelReader(
            self.labels_dir / stage,
            "bevlab",
            self.static_classes,
            self.object_classes,
            self.predict_occlusion,
            self.grid,
            self.layout,
        )

    # datasets
    def setup(self, stage: str | None = None) -> None:
        """Index the labelled frames of each split and build its :class:`ClipDataset` (once, for every stage).

        Raises:
            DataError: a split folder, label folder or label file is missing, or a log has no labelled frame
                (the error names the ``bevlab prepare argoverse2`` command that makes them).
            ConfigError: a chosen log id is not labelled.
        """
        if self._datasets:
            return
        self._require_data()
        common = dict(
            image_size=self.image_size,
            image_label_stride=self.image_label_stride,
            on_bad_sample=self.on_bad_sample,
        )
        datasets = {}
        stages = [("train", self.train_clips, self.color_jitter()), ("val", self.eval_clips, None)]
        if self.has_test_split():
            stages.append(("test", self.eval_clips, None))
        for name, sampler, augment in stages:
            logs, every = self._stage_logs(name)
            split_dir = self.root / name
            if not split_dir.is_dir():
                raise DataError(f"root {self.root} has no {name}/ folder (the labels {self.labels_dir} do)")
            index = index_logs(split_dir, logs, self.camera, every, cache=self.cache_index)
            reader = self._reader(name)
            missing = [r.token for recs in index.values() for r in recs if not reader.path(r.token).is_file()]
            if missing:
                raise DataError(
                    f"labels {self.labels_dir / name} lack {len(missing)} of the frames used (e.g. "
                    f"{reader.path(missing[0])}): run '{self._command(name)}'"
                )
            empty = [log_id for log_id, recs in index.items() if not recs]
            if empty:
                raise DataError(f"{name} logs without a labelled {self.camera} frame: {', '.join(empty[:5])}")
            datasets[name] = ClipDataset(index, sampler, reader, augment=augment, **common)
        datasets.setdefault("test", datasets["val"])
        self._datasets = datasets
        log.info(
            "Argoverse 2 clips: %d train, %d val, %d test%s (%s, %s)",
            len(self._datasets["train"]),
            len(self._datasets["val"]),
            len(self._datasets["test"]),
            " (= val)" if self._datasets["test"] is self._datasets["val"] else "",
            self.root,
            self.camera,
        )

    def has_test_split(self) -> bool:
        """Whether the test stage has logs of its own rather than being the val split.

        It has them with a labelled ``test`` folder (a manifest in ``<labels>/test``) or ``test_logs``.
        """
        return self.logs["test"] is not None or read_manifest(self.labels_dir / "test") is not None

    def _split_details(self) -> list[str]:
        return [str(self.root), self.camera]

    # statistics
    def class_frequencies(self) -> dict[str, float]:
        """Positive fraction of each of ``class_names`` on the training logs (for focal-loss alpha).

        Read from the train label folder's ``stats.json`` (computed once, then cached).
        """
        if self._frequencies is None:
            self._require_data()
            logs, _ = self._stage_logs("train")
            self._frequencies = self.stats_frequencies(self.labels_dir / "train", logs, self.camera)
        return dict(self._frequencies)


__all__ = [
    "AV2_INDEX_FORMAT",
    "DEFAULT_ROOT",
    "Argoverse2DataModule",
    "default_labels",
    "index_logs",
    "log_inputs",
]

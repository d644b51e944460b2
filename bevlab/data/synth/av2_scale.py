"""An Argoverse 2 sensor-dataset root at the real size and shape, for measuring bevlab's start-up and memory.

``write_av2_scale(out)`` writes ``<out>/train/`` with 700 logs and ``<out>/val/`` with 150 (the sensor
dataset's train and val splits; its 150 test logs carry no annotations, so none are written and
:class:`~bevlab.data.argoverse2.Argoverse2DataModule` tests on val), each log of the real shape:

- ``sensors/lidar/<ns>.feather``: 156 sweeps at 10 Hz (15.5 s), like the real sample log in
  ``shared/fixtures/av2`` (156 annotated sweeps over 15.5 s; real logs are 15-16 s);
- ``sensors/cameras/<camera>/<ns>.jpg``: 312 images per ring camera at 20 Hz (av2's ``RING_CAM_FPS``) for
  the seven ring cameras (``cameras=``; bevlab reads ``ring_front_center``, but av2's ``SynchronizationDB``,
  which ``setup`` uses, lists every camera folder). ``ring_front_center`` fires with the LiDAR (every other
  image has a sweep's timestamp, as in the base world); camera ``c`` of the ring fires ``c`` ms later;
- ``city_SE3_egovehicle.feather``: a pose at every sweep and image timestamp (2184 rows with the seven ring
  cameras; the real sample log has 2706: its stereo cameras' too), interpolated between the sweeps;
- ``calibration/``: intrinsics and extrinsics of those cameras (ring_front_center's, turned about z to the
  ring's real yaws) and of ``up_lidar`` / ``down_lidar``;
- ``annotations.feather`` (the base log's cuboids, re-timed) and ``map/`` (the base log's files).

The stereo cameras are left out (bevlab never reads them, av2 treats their folders as empty).

Where the content comes from: a *base* synthetic Argoverse 2 world (:func:`bevlab.data.synth.generate`, 4
logs of 156 sweeps, one per location) rendered once into ``<out>/.bevlab_av2_scale_base/``. Scale log ``i``
replays base log ``i % 4`` with a new log id and timestamps (log ``i`` starts ``i`` hours after the base's
first): its sweeps, images (every camera's image ``j`` is the base image of sweep ``j // 2``) and map files
are hard links, the pose and annotation tables are written. About 0.5 GB for 850 logs: the tables, the base
world and ~2 M hard links.

Labels (``labels=True``): ``bevlab prepare argoverse2`` labels the 4 base logs once (into
``<out>/.bevlab_av2_scale_labels/``); the label folder of each scale split (``<out>-labels/<split>``, the data
module's default) then holds, for each scale log, hard links to the label files of its base log's frames
under the scale log's keys, the base log's class statistics and a complete manifest: a label folder as
``bevlab prepare argoverse2`` would leave it, so ``setup`` does what it does on real labels (reads the
manifest, indexes every log, checks every label file).
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from bevlab.data.synth.io import write_feather, write_json
from bevlab.data.synth.presets import SynthParams
from bevlab.data.synth.scale import _link, _rotation_z
from bevlab.data.synth.seeding import uuid_for
from bevlab.data.synth.sensors import matrix_to_quaternion

log = logging.getLogger("bevlab")

SPLIT_LOGS: dict[str, int] = {"train": 700, "val": 150}
"""Logs of the Argoverse 2 sensor dataset's annotated splits (1000 logs: 700 train, 150 val, 150 test; Wilson
et al., "Argoverse 2", NeurIPS 2021 datasets track, and av2's documentation)."""
RING_CAMERAS = (
    "ring_front_center", "ring_front_left", "ring_front_right", "ring_side_left", "ring_side_right",
    "ring_rear_left", "ring_rear_right",
)  # fmt: skip
RING_YAW_DEG = {"ring_front_center": 0, "ring_front_left": 45, "ring_front_right": -45, "ring_side_left": 90,
                "ring_side_right": -90, "ring_rear_left": 153, "ring_rear_right": -153}  # fmt: skip
"""Yaw of each ring camera relative to ring_front_center (the real rig's layout, rounded)."""
SWEEP_NS = 100_000_000
"""10 Hz LiDAR."""
IMAGE_NS = 50_000_000
"""20 Hz ring cameras."""
FIRST_TIMESTAMP_NS = 315_970_000_000_000_000
BASE_DIR = ".bevlab_av2_scale_base"
BASE_LABELS = ".bevlab_av2_scale_labels"
MANIFEST = "bevlab_av2_scale.json"
SCALE_VERSION = "1"
"""Bumped when the same arguments would write different files."""
BASE_PARAMS = SynthParams(
    scenes=4, samples_per_scene=32, image_size=(450, 800), av2_image_size=(512, 388), blocks=(4, 5)
)
"""The base world: one log per location of 156 sweeps (``5 * (32 - 1) + 1``), 512 x 388 portrait images."""
CAMERA = "ring_front_center"


@dataclass
class _BaseLog:
    split: str
    log_id: str
    sweeps: list[int]
    """Sweep timestamps (ns), in time order; the base's images have the same ones."""
    poses: pd.DataFrame
    annotations: pd.DataFrame
    intrinsics: pd.DataFrame
    extrinsics: pd.DataFrame

    @property
    def dir(self) -> str:
        return f"{self.split}/{self.log_id}"


def load_base(base: Path) -> list[_BaseLog]:
    """The logs of a base world, in the order the generator wrote them (by first timestamp)."""
    from bevlab.data.labels.argoverse2 import list_logs

    out = []
    for split in ("train", "val", "test"):
        if not (base / split).is_dir():
            continue
        for lid in list_logs(base / split):
            d = base / split / lid
            sweeps = sorted(int(p.stem) for p in (d / "sensors" / "lidar").glob("*.feather"))
            tables = [pd.read_feather(d / name) for name in (
                "city_SE3_egovehicle.feather", "annotations.feather", "calibration/intrinsics.feather",
                "calibration/egovehicle_SE3_sensor.feather")]  # fmt: skip
            out.append(_BaseLog(split, lid, sweeps, *tables))
    return sorted(out, key=lambda b: b.sweeps[0])


def scale_logs(logs: dict[str, int], seed: int = 0) -> dict[str, list[str]]:
    """Per split, the log ids of a scale root with ``logs`` logs per split (in writing order)."""
    return {split: [uuid_for(seed, "av2-scale-log", split, i) for i in range(n)] for split, n in logs.items()}


def _interpolate(poses: pd.DataFrame, t: np.ndarray) -> pd.DataFrame:
    """Poses at times ``t`` (ns), linear in translation and normalised-linear in rotation between rows."""
    ts = poses["timestamp_ns"].to_numpy()
    k = np.clip(np.searchsorted(ts, t, side="right") - 1, 0, len(ts) - 1)
    k1 = np.minimum(k + 1, len(ts) - 1)
    span = np.maximum(ts[k1] - ts[k], 1)
    a = np.clip((t - ts[k]) / span, 0.0, 1.0)[:, None]
    tr = poses[["tx_m", "ty_m", "tz_m"]].to_numpy()
    q = poses[["qw", "qx", "qy", "qz"]].to_numpy()
    q1 = q[k1] * np.sign((q[k] * q[k1]).sum(1, keepdims=True) + 1e-12)
    qi = (1 - a) * q[k] + a * q1
    qi /= np.linalg.norm(qi, axis=1, keepdims=True)
    xyz = (1 - a) * tr[k] + a * tr[k1]
    columns = {"qw": qi[:, 0], "qx": qi[:, 1], "qy": qi[:, 2], "qz": qi[:, 3],
               "tx_m": xyz[:, 0], "ty_m": xyz[:, 1], "tz_m": xyz[:, 2]}  # fmt: skip
    return pd.DataFrame({"timestamp_ns": t.astype(np.int64), **columns})


def _calibration(b: _BaseLog, cameras: tuple[str, ...]) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Intrinsics and extrinsics of ``cameras`` (ring_front_center's, turned to each camera's yaw)."""
    from bevlab.geometry import quaternion_to_matrix

    front_k = b.intrinsics.set_index("sensor_name").loc[CAMERA]
    intr = pd.DataFrame([{"sensor_name": c, **front_k.to_dict()} for c in cameras])
    intr = intr.astype({"height_px": np.uint16, "width_px": np.uint16})
    ext = b.extrinsics.set_index("sensor_name")
    front = ext.loc[CAMERA]
    rot = quaternion_to_matrix(np.array([front[["qw", "qx", "qy", "qz"]].to_numpy(float)])).numpy()[0]
    rows = []
    for c in cameras:
        rz = _rotation_z(RING_YAW_DEG[c])
        q, t = matrix_to_quaternion(rz @ rot), rz @ front[["tx_m", "ty_m", "tz_m"]].to_numpy(float)
        rows.append({"sensor_name": c, "qw": q[0], "qx": q[1], "qy": q[2], "qz": q[3],
                     "tx_m": t[0], "ty_m": t[1], "tz_m": t[2]})  # fmt: skip
    lidars = ext.drop(index=[n for n in ext.index if n.startswith(("ring_", "stereo_"))]).reset_index()
    return intr, pd.concat([pd.DataFrame(rows), lidars], ignore_index=True)


def write_log(
    base_root: Path, b: _BaseLog, split_dir: Path, lid: str, t0: int, cameras: tuple[str, ...]
) -> dict[str, int]:
    """Write scale log ``lid`` replaying base log ``b`` from time ``t0`` (ns); returns its counts."""
    src, dst = base_root / b.dir, split_dir / lid
    n = len(b.sweeps)
    sweep_ts = t0 + SWEEP_NS * np.arange(n, dtype=np.int64)
    lidar = dst / "sensors" / "lidar"
    lidar.mkdir(parents=True, exist_ok=True)
    for k, ts in enumerate(sweep_ts):
        _link(src / "sensors" / "lidar" / f"{b.sweeps[k]}.feather", lidar / f"{ts}.feather")
    stamps = [sweep_ts]
    for cam in cameras:
        folder = dst / "sensors" / "cameras" / cam
        folder.mkdir(parents=True, exist_ok=True)
        offset = RING_CAMERAS.index(cam) * 1_000_000
        image_ts = t0 + offset + IMAGE_NS * np.arange(2 * n, dtype=np.int64)
        base_images = src / "sensors" / "cameras" / CAMERA
        for j, ts in enumerate(image_ts):
            _link(base_images / f"{b.sweeps[j // 2]}.jpg", folder / f"{ts}.jpg")
        stamps.append(image_ts)
    (dst / "map").mkdir(exist_ok=True)
    for f in (src / "map").iterdir():
        _link(f, dst / "map" / f.name.replace(b.log_id, lid))
    intr, ext = _calibration(b, cameras)
    write_feather(dst / "calibration" / "intrinsics.feather", intr)
    write_feather(dst / "calibration" / "egovehicle_SE3_sensor.feather", ext)
    ann = b.annotations.copy()
    ann["timestamp_ns"] = ann["timestamp_ns"] + (t0 - b.sweeps[0])
    write_feather(dst / "annotations.feather", ann)
    base_poses = b.poses.assign(timestamp_ns=b.poses["timestamp_ns"] + (t0 - b.sweeps[0]))
    poses = _interpolate(base_poses, np.unique(np.concatenate(stamps)))
    write_feather(dst / "city_SE3_egovehicle.feather", poses)  # last: its presence marks a finished log
    return {"sweeps": n, "images": 2 * n * len(cameras), "poses": len(poses), "annotations": len(ann)}


# ----------------------------------------------------------------------------------------------- labels
def _label_base(out: Path, base_root: Path, base: list[_BaseLog], workers: int) -> Path:
    """``bevlab prepare argoverse2`` of the base logs (each base split) into ``<out>/<BASE_LABELS>``."""
    from bevlab.data.labels.argoverse2 import prepare_argoverse2
    from bevlab.data.labels.manifest import read_manifest

    labels = out / BASE_LABELS
    for split in sorted({b.split for b in base}):
        manifest = read_manifest(labels / split)
        if manifest is None or not manifest.complete:
            prepare_argoverse2(
                base_root, split, labels / split, camera=CAMERA, workers=workers, progress=False
            )
    return labels


def write_labels(
    out: Path, base: list[_BaseLog], logs: dict[str, list[str]], t0: dict[str, list[int]], labels_out: Path,
    workers: int = 1,
) -> dict[str, int]:
    """The label folder of each scale split, hard-linked from the base's labels (see the module docstring).

    Returns:
        Labelled frames per split.
    """
    from bevlab.data.labels.folder import label_paths
    from bevlab.data.labels.manifest import read_manifest, read_stats, write_stats

    base_labels = _label_base(out, out / BASE_DIR, base, workers)
    stats = {b.log_id: read_stats(base_labels / b.split)[b.log_id] for b in base}
    every = int(read_manifest(base_labels / base[0].split).options["every"])
    counts = {}
    for split, ids in logs.items():
        folder = labels_out / split
        frames = 0
        for i, lid in enumerate(ids):
            b = base[i % len(base)]
            for k in range(0, len(b.sweeps), every):
                ts = t0[split][i] + k * SWEEP_NS
                for s, d in zip(label_paths(base_labels / b.split, f"{b.log_id}/{CAMERA}/{b.sweeps[k]}"),
                                label_paths(folder, f"{lid}/{CAMERA}/{ts}"), strict=True):  # fmt: skip
                    d.parent.mkdir(parents=True, exist_ok=True)
                    _link(s, d)
                frames += 1
        write_stats(folder, {lid: stats[base[i % len(base)].log_id] for i, lid in enumerate(ids)})
        manifest = read_manifest(base_labels / base[0].split)
        manifest.dataset_version, manifest.scenes, manifest.complete = split, sorted(ids), True
        manifest.counts = {"scenes": len(ids), "camera_keyframes": frames, "pon_files": frames,
                           "bevlab_files": frames}  # fmt: skip
        manifest.write(folder)
        counts[split] = frames
    return counts


# ---------------------------------------------------------------------------------------------- command
def write_av2_scale(
    out: str | Path,
    logs: int = SPLIT_LOGS["train"],
    val_logs: int = SPLIT_LOGS["val"],
    cameras: tuple[str, ...] = RING_CAMERAS,
    seed: int = 0,
    labels: bool = True,
    labels_out: str | Path | None = None,
    workers: int = 1,
    base_from: str | Path | None = None,
    base_params: SynthParams = BASE_PARAMS,
) -> dict:
    """Write the scale root (see the module docstring) and return its counts.

    A finished folder with the same arguments is kept as it is; an unfinished one is completed (finished logs
    and the base world are kept); another folder that is not empty is refused.

    Args:
        out: the root (``train/``, ``val/``).
        logs: train logs (700: the real train split).
        val_logs: val logs (150: the real val split).
        cameras: ring cameras with images (``ring_front_center`` must be one).
        seed: the base world's seed and the log ids'.
        labels: also write the label folders (``labels_out/<split>``).
        labels_out: where; default ``<out>-labels`` (the data module's default for ``out``).
        workers: processes rendering and labelling the base world.
        base_from: another scale root (same seed and base, same filesystem) whose base world and base labels
            are hard-linked instead of made again.
        base_params: the base world (4 logs, one per location; tests use tiny images and short logs).

    Returns:
        ``{"logs": {split: n}, "per_log": {"sweeps", "images", "poses", "annotations"} of the first log,
        "labelled_frames": {split: n}}``.

    Raises:
        ValueError: fewer than 1 train or val log, or no ``ring_front_center`` in ``cameras``.
        SynthError: ``out`` holds something else, or a scale root made with other arguments.
    """
    from bevlab.data.argoverse2 import default_labels
    from bevlab.data.synth.runner import SynthError, generate

    if logs < 1 or val_logs < 1 or CAMERA not in cameras or not set(cameras) <= set(RING_CAMERAS):
        raise ValueError(f"av2 scale: need >= 1 train and val log and {CAMERA} among ring cameras")
    root = Path(out)
    labels_dir = Path(labels_out) if labels_out else default_labels(root)
    identity = {"generator": "bevlab.data.synth.av2_scale", "scale_version": SCALE_VERSION, "seed": seed,
                "logs": {"train": logs, "val": val_logs}, "cameras": list(cameras), "labels": labels,
                "base": base_params.to_dict()}  # fmt: skip
    manifest = root / MANIFEST
    if manifest.is_file():
        found = json.loads(manifest.read_text())
        if {k: found.get(k) for k in identity} != identity:
            raise SynthError(f"av2 scale: --out {root} holds a scale root made with other arguments")
        if found.get("complete"):
            return found["counts"]
    elif root.exists() and any(p.name not in (BASE_DIR, BASE_LABELS) for p in root.iterdir()):
        raise SynthError(f"av2 scale: --out {root} is not empty and was not written by the scale generator")
    root.mkdir(parents=True, exist_ok=True)
    write_json(manifest, {**identity, "complete": False}, indent=2)
    start = time.perf_counter()
    for name in (BASE_DIR, BASE_LABELS):
        if base_from is not None and (Path(base_from) / name).is_dir() and not (root / name).exists():
            shutil.copytree(Path(base_from) / name, root / name, copy_function=os.link)
    generate(root / BASE_DIR, "av2", base_params, seed=seed, workers=workers, progress=False)
    log.info("av2 scale: base world ready (%.0f s)", time.perf_counter() - start)
    base = load_base(root / BASE_DIR)
    ids = scale_logs({"train": logs, "val": val_logs}, seed)
    t0, per_log, n = {}, {}, 0
    for split, names in ids.items():
        t0[split] = []
        for i, lid in enumerate(names):
            t0[split].append(FIRST_TIMESTAMP_NS + n * 3_600_000_000_000)
            n += 1
            done = (root / split / lid / "city_SE3_egovehicle.feather").is_file()
            if not done or not per_log:
                b = base[i % len(base)]
                counts = write_log(root / BASE_DIR, b, root / split, lid, t0[split][-1], tuple(cameras))
                per_log = per_log or counts
    log.info("av2 scale: %d logs written (%.0f s)", n, time.perf_counter() - start)
    counts = {"logs": {s: len(v) for s, v in ids.items()}, "per_log": per_log}
    if labels:
        counts["labelled_frames"] = write_labels(root, base, ids, t0, labels_dir, workers)
    write_json(manifest, {**identity, "complete": True, "counts": counts}, indent=2)
    return counts


__all__ = ["BASE_PARAMS", "RING_CAMERAS", "SPLIT_LOGS", "load_base", "scale_logs", "write_av2_scale"]

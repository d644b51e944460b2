"""nuScenes label generation (``bevlab prepare nuscenes``): both label files for every keyframe and camera.

Reads a dataroot with nuscenes-devkit (``NuScenes`` tables, ``NuScenesMap`` expansion layers, LiDAR sweeps),
renders each camera keyframe with :func:`bevlab.data.labels.render.render_camera_labels`, and writes
``<out>/pon/<token>.png`` and ``<out>/bevlab/<token>.png`` atomically, parallel over scenes, resumable (files
that decode to a label of the right size are kept), with a manifest and per-scene class statistics. See
docs/labels.md.
"""

from __future__ import annotations

import logging
import multiprocessing as mp
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from bevlab.data.labels.io import read_label, remove_stale_temp_files, try_read_label, write_label
from bevlab.data.labels.manifest import (
    BEVLAB_DIR,
    PON_DIR,
    Manifest,
    SceneStats,
    read_manifest,
    read_stats,
    sample_stats,
    write_stats,
)
from bevlab.data.labels.maps import MapPolygons, load_map_polygons
from bevlab.data.labels.render import CameraKeyframe, bev_patch_world, render_camera_labels
from bevlab.geometry import BEVGrid

log = logging.getLogger("bevlab.prepare")

CAMERA_NAMES: tuple[str, ...] = (
    "CAM_FRONT",
    "CAM_FRONT_LEFT",
    "CAM_FRONT_RIGHT",
    "CAM_BACK_LEFT",
    "CAM_BACK_RIGHT",
    "CAM_BACK",
)
LIDAR = "LIDAR_TOP"


# ------------------------------------------------------------------------------------------- devkit access
def load_nuscenes(dataroot: str | Path, version: str):
    """``NuScenes(version, dataroot)`` without its chatter, with a clear error for a wrong path."""
    from nuscenes import NuScenes

    table_root = Path(dataroot) / version
    if not table_root.is_dir():
        found = sorted(p.name for p in Path(dataroot).glob("v1.0-*")) if Path(dataroot).is_dir() else []
        hint = f" (found: {', '.join(found)})" if found else ""
        raise ValueError(f"--version {version!r}: no table folder {table_root}{hint}")
    return NuScenes(version=version, dataroot=str(dataroot), verbose=False)


def _rigid(record: dict) -> np.ndarray:
    from bevlab.geometry import rigid_from_nuscenes

    return rigid_from_nuscenes(record["translation"], record["rotation"]).numpy()


def world_from_sensor(nusc, sample_data: dict) -> np.ndarray:
    """``(4, 4)`` pose of a sample_data's sensor in the global frame (ego pose @ calibration)."""
    pose = nusc.get("ego_pose", sample_data["ego_pose_token"])
    calib = nusc.get("calibrated_sensor", sample_data["calibrated_sensor_token"])
    return _rigid(pose) @ _rigid(calib)


def lidar_points_world(nusc, lidar_sd: dict) -> np.ndarray:
    """``(n, 3)`` the sweep of a LIDAR_TOP sample_data in the global frame."""
    from nuscenes.utils.data_classes import LidarPointCloud

    path = Path(nusc.dataroot) / lidar_sd["filename"]
    if not path.is_file():
        raise ValueError(f"LiDAR sweep {path} (sample_data {lidar_sd['token']}) does not exist")
    pts = LidarPointCloud.from_file(str(path)).points[:3].T.astype(np.float64)
    t = world_from_sensor(nusc, lidar_sd)
    return pts @ t[:3, :3].T + t[:3, 3]


def camera_keyframe(nusc, cam_sd: dict, lidar_world: np.ndarray) -> CameraKeyframe:
    """The :class:`CameraKeyframe` of one camera sample_data: calibration, pose, box footprints, LiDAR."""
    from nuscenes.eval.detection.utils import category_to_detection_name

    calib = nusc.get("calibrated_sensor", cam_sd["calibrated_sensor_token"])
    boxes = nusc.get_boxes(cam_sd["token"])
    footprints = np.array([b.bottom_corners()[:2].T for b in boxes]).reshape(-1, 4, 2)
    return CameraKeyframe(
        token=cam_sd["token"],
        intrinsics=np.asarray(calib["camera_intrinsic"], dtype=np.float64),
        world_from_cam=world_from_sensor(nusc, cam_sd),
        image_hw=(int(cam_sd["height"]), int(cam_sd["width"])),
        box_footprints=footprints,
        box_classes=[category_to_detection_name(b.name) for b in boxes],
        lidar_world=lidar_world,
    )


def scene_samples(nusc, scene: dict) -> list[dict]:
    """The keyframes (sample records) of a scene in time order."""
    out, token = [], scene["first_sample_token"]
    while token:
        sample = nusc.get("sample", token)
        out.append(sample)
        token = sample["next"]
    return out


# ------------------------------------------------------------------------------------------ the work
@dataclass
class _Job:
    dataroot: str
    version: str
    out: str
    cameras: tuple[str, ...]
    grid: BEVGrid
    overwrite: bool


@dataclass
class SceneResult:
    scene: str
    stats: dict[str, SceneStats]
    written: int = 0
    kept: int = 0
    tokens: list[str] = field(default_factory=list)


_STATE: dict = {}
"""Per-process state: the loaded NuScenes, the maps by location and the job (inherited by forked workers)."""


def _state(job: _Job):
    if _STATE.get("key") != (job.dataroot, job.version):
        _STATE.clear()
        _STATE.update(key=(job.dataroot, job.version), nusc=load_nuscenes(job.dataroot, job.version), maps={})
    return _STATE["nusc"], _STATE["maps"]


def _maps_for(location: str, job: _Job) -> MapPolygons:
    _, maps = _state(job)
    if location not in maps:
        maps[location] = load_map_polygons(job.dataroot, location)
    return maps[location]


def process_scene(scene_name: str, job: _Job) -> SceneResult:
    """Write (or keep) the labels of every keyframe and camera of one scene; return its statistics."""
    nusc, _ = _state(job)
    scene = next(s for s in nusc.scene if s["name"] == scene_name)
    location = nusc.get("log", scene["log_token"])["location"]
    maps = _maps_for(location, job)
    out = Path(job.out)
    result = SceneResult(scene_name, {cam: SceneStats() for cam in job.cameras})
    for sample in scene_samples(nusc, scene):
        lidar: np.ndarray | None = None
        for cam in job.cameras:
            if cam not in sample["data"]:
                raise ValueError(f"sample {sample['token']} of {scene_name} has no {cam} (--cameras)")
            cam_sd = nusc.get("sample_data", sample["data"][cam])
            token = cam_sd["token"]
            paths = (out / PON_DIR / f"{token}.png", out / BEVLAB_DIR / f"{token}.png")
            labels = None if job.overwrite else [try_read_label(p, job.grid.shape) for p in paths]
            if labels is None or any(lab is None for lab in labels):
                if lidar is None:
                    if LIDAR not in sample["data"]:
                        raise ValueError(f"sample {sample['token']} of {scene_name} has no {LIDAR} sweep")
                    lidar = lidar_points_world(nusc, nusc.get("sample_data", sample["data"][LIDAR]))
                frame = camera_keyframe(nusc, cam_sd, lidar)
                rendered = render_camera_labels(
                    frame, maps.query(bev_patch_world(frame.world_from_cam, job.grid)), job.grid
                )
                labels = [rendered.pon_file(), rendered.bevlab_file()]
                for path, label in zip(paths, labels, strict=True):
                    write_label(path, label)
                result.written += 1
            else:
                result.kept += 1
            result.stats[cam].add(sample_stats(*labels))
            result.tokens.append(token)
    return result


def _process_scene_in_worker(args: tuple[str, _Job]) -> SceneResult:
    return process_scene(*args)


def _init_worker() -> None:
    # a forked child must not enter the OpenMP thread team its parent started (it would hang); the work is
    # parallel over processes anyway
    import torch

    torch.set_num_threads(1)


# ------------------------------------------------------------------------------------------- the command
@dataclass
class PrepareReport:
    out: Path
    scenes: int
    samples: int
    written: int
    kept: int
    seconds: float
    tokens: list[str]
    check_files: list[Path] = field(default_factory=list)


def _select_scenes(nusc, scenes: Sequence[str] | None) -> list[str]:
    names = [s["name"] for s in nusc.scene]
    if not scenes:
        return sorted(names)
    unknown = sorted(set(scenes) - set(names))
    if unknown:
        raise ValueError(
            f"--scenes: {', '.join(unknown)} not in this dataset ({len(names)} scenes, e.g. "
            f"{', '.join(sorted(names)[:3])})"
        )
    return sorted(set(scenes))


def _check_cameras(nusc, cameras: Sequence[str]) -> None:
    channels = {s["channel"] for s in nusc.sensor}
    missing = [c for c in cameras if c not in channels]
    if missing:
        known = sorted(c for c in channels if c.startswith("CAM"))
        raise ValueError(
            f"--cameras: {', '.join(missing)} not in this dataset's sensors ({', '.join(known)})"
        )


def open_label_folder(out: Path, manifest: Manifest) -> Manifest:
    """Create or reuse ``out``; refuse a folder whose labels were made for another dataset version or grid."""
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} exists and is not a folder")
    existing = read_manifest(out) if out.is_dir() else None
    if (
        existing is None
        and out.is_dir()
        and any((out / d).is_dir() and any((out / d).iterdir()) for d in (PON_DIR, BEVLAB_DIR))
    ):
        raise ValueError(
            f"--out {out} holds label files but no manifest.json: not a bevlab label folder; "
            f"choose another --out"
        )
    if existing is not None:
        problem = manifest.mismatch(existing)
        if problem:
            raise ValueError(
                f"--out {out} holds labels of another kind ({problem}); refusing to mix them: "
                f"choose another --out or delete that folder"
            )
        manifest.cameras = sorted(set(existing.cameras) | set(manifest.cameras))
        manifest.scenes = sorted(set(existing.scenes))
    for d in (PON_DIR, BEVLAB_DIR):
        (out / d).mkdir(parents=True, exist_ok=True)
        removed = remove_stale_temp_files(out / d)
        if removed:
            log.info("removed %d temp files an interrupted run left in %s", removed, out / d)
    return manifest


def prepare_nuscenes(
    dataroot: str | Path,
    version: str,
    out: str | Path,
    cameras: Sequence[str] = ("CAM_FRONT",),
    workers: int = 1,
    scenes: Sequence[str] | None = None,
    overwrite: bool = False,
    check: int = 0,
    grid: BEVGrid = BEVGrid(),
    progress: bool = True,
) -> PrepareReport:
    """Generate the labels of ``scenes`` (default: all) for ``cameras`` into ``out``; see the module doc."""
    from bevlab import __version__

    start = time.perf_counter()
    dataroot, out = Path(dataroot), Path(out)
    if not dataroot.is_dir():
        raise ValueError(f"--dataroot {dataroot} is not a folder")
    if workers < 1:
        raise ValueError(f"--workers must be >= 1, got {workers}")
    if check < 0:
        raise ValueError(f"--check must be >= 0, got {check}")
    cameras = tuple(dict.fromkeys(cameras))
    if not cameras:
        raise ValueError("--cameras: give at least one camera")
    bad = [c for c in cameras if c not in CAMERA_NAMES]
    if bad:
        raise ValueError(
            f"--cameras: unknown {', '.join(bad)}; nuScenes cameras are {', '.join(CAMERA_NAMES)}"
        )
    manifest = Manifest("nuscenes", version, grid, cameras=list(cameras), bevlab_version=__version__)
    manifest = open_label_folder(out, manifest)

    job = _Job(str(dataroot.resolve()), version, str(out), cameras, grid, overwrite)
    nusc, _ = _state(job)
    _check_cameras(nusc, cameras)
    names = _select_scenes(nusc, scenes)
    manifest.complete = False
    manifest.write(out)
    # load the maps before forking so that workers share them
    for loc in sorted(
        {nusc.get("log", s["log_token"])["location"] for s in nusc.scene if s["name"] in names}
    ):
        _maps_for(loc, job)

    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # tiny tensors: extra threads only contend (100x slower on a loaded machine)
    try:
        results = _run(names, job, workers, progress)
    finally:
        torch.set_num_threads(threads)

    stats = read_stats(out)
    for r in results:
        stats.setdefault(r.scene, {}).update(r.stats)
    write_stats(out, stats)
    manifest.scenes = sorted(set(manifest.scenes) | set(names))
    pon_files = sum(1 for _ in (out / PON_DIR).glob("*.png"))
    manifest.counts = {
        "scenes": len(manifest.scenes),
        "camera_keyframes": sum(s.samples for cams in stats.values() for s in cams.values()),
        "pon_files": pon_files,
        "bevlab_files": sum(1 for _ in (out / BEVLAB_DIR).glob("*.png")),
    }
    manifest.complete = True
    manifest.write(out)
    tokens = [t for r in results for t in r.tokens]
    report = PrepareReport(
        out,
        len(names),
        len(tokens),
        sum(r.written for r in results),
        sum(r.kept for r in results),
        time.perf_counter() - start,
        tokens,
    )
    if check:
        from bevlab.data.labels.check import render_checks

        report.check_files = render_checks(nusc, out, tokens, check, grid)
    return report


def _run(names: list[str], job: _Job, workers: int, progress: bool) -> list[SceneResult]:
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    columns = (
        TextColumn("[bold]labels[/bold] {task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("scenes"),
        TimeRemainingColumn(),
    )
    results: list[SceneResult] = []
    with Progress(*columns, disable=not progress, transient=False) as bar:
        task = bar.add_task(job.version, total=len(names))
        if workers == 1 or len(names) == 1:
            for name in names:
                results.append(process_scene(name, job))
                bar.advance(task)
        else:
            method = "fork" if "fork" in mp.get_all_start_methods() else None
            with mp.get_context(method).Pool(min(workers, len(names)), initializer=_init_worker) as pool:
                for r in pool.imap_unordered(_process_scene_in_worker, [(n, job) for n in names]):
                    results.append(r)
                    bar.advance(task)
    return sorted(results, key=lambda r: r.scene)


def read_camera_labels(
    folder: str | Path, token: str, grid: BEVGrid = BEVGrid()
) -> tuple[np.ndarray, np.ndarray]:
    """Both label files of one camera keyframe of a bevlab label folder (``pon``, ``bevlab``)."""
    folder = Path(folder)
    return (
        read_label(folder / PON_DIR / f"{token}.png", grid.shape),
        read_label(folder / BEVLAB_DIR / f"{token}.png", grid.shape),
    )


__all__ = [
    "CAMERA_NAMES",
    "PrepareReport",
    "camera_keyframe",
    "load_nuscenes",
    "prepare_nuscenes",
    "process_scene",
    "read_camera_labels",
    "world_from_sensor",
]

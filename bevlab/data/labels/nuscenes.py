"""nuScenes label generation (``bevlab prepare nuscenes``): both label files for every keyframe and camera.

Reads a dataroot with nuscenes-devkit (``NuScenes`` tables, ``NuScenesMap`` expansion layers, LiDAR sweeps),
renders each camera keyframe with :func:`bevlab.data.labels.render.render_camera_labels`, and writes
``<out>/pon/<token>.png`` and ``<out>/bevlab/<token>.png`` atomically, parallel over scenes, resumable (files
that decode to a label of the right size are kept), with a manifest and per-scene class statistics. See
docs/labels.md.
"""

from __future__ import annotations

import functools
import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np

from bevlab.data.labels.check import CheckFrame, render_checks
from bevlab.data.labels.folder import (
    PrepareReport,
    SceneResult,
    check_options,
    finish_label_folder,
    open_label_folder,
    read_camera_labels,
    run_scenes,
    write_or_keep,
)
from bevlab.data.labels.manifest import Manifest, SceneStats
from bevlab.data.labels.maps import MapPolygons, load_map_polygons
from bevlab.data.labels.render import CameraKeyframe, CameraLabels, bev_patch_world, render_camera_labels
from bevlab.data.protocol import NUSCENES_LAYOUT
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
    result = SceneResult(scene_name, {cam: SceneStats() for cam in job.cameras})
    for sample in scene_samples(nusc, scene):
        sweep = functools.cache(partial(_sample_lidar, nusc, sample, scene_name))  # read once, when needed
        for cam in job.cameras:
            if cam not in sample["data"]:
                raise ValueError(f"sample {sample['token']} of {scene_name} has no {cam} (--cameras)")
            cam_sd = nusc.get("sample_data", sample["data"][cam])
            render = partial(_render, nusc, cam_sd, sweep, maps, job.grid)
            write_or_keep(
                job.out, cam_sd["token"], job.grid, job.overwrite, render, result, cam, NUSCENES_LAYOUT
            )
    return result


def _sample_lidar(nusc, sample: dict, scene_name: str) -> np.ndarray:
    if LIDAR not in sample["data"]:
        raise ValueError(f"sample {sample['token']} of {scene_name} has no {LIDAR} sweep")
    return lidar_points_world(nusc, nusc.get("sample_data", sample["data"][LIDAR]))


def _render(
    nusc, cam_sd: dict, sweep: Callable[[], np.ndarray], maps: MapPolygons, grid: BEVGrid
) -> CameraLabels:
    frame = camera_keyframe(nusc, cam_sd, sweep())
    return render_camera_labels(frame, maps.query(bev_patch_world(frame.world_from_cam, grid)), grid)


# ------------------------------------------------------------------------------------------- the command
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
    check_options(workers, check)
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

    results = run_scenes(process_scene, names, job, workers, progress, version)
    finish_label_folder(out, manifest, names, results)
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
        report.check_files = render_checks(check_frames(nusc, tokens), out, check, grid)
    return report


def check_frames(nusc, tokens: Sequence[str]) -> list[CheckFrame]:
    """The :class:`CheckFrame` of camera sample_data ``tokens`` (for ``--check``)."""
    frames = []
    for token in tokens:
        sd = nusc.get("sample_data", token)
        calib = nusc.get("calibrated_sensor", sd["calibrated_sensor_token"])
        scene = nusc.get("scene", nusc.get("sample", sd["sample_token"])["scene_token"])["name"]
        frames.append(
            CheckFrame(
                token,
                Path(nusc.dataroot) / sd["filename"],
                np.asarray(calib["camera_intrinsic"], dtype=np.float64),
                world_from_sensor(nusc, sd),
                f"{scene}  {sd['channel']}  {token}",
            )
        )
    return frames


__all__ = [
    "CAMERA_NAMES",
    "PrepareReport",
    "camera_keyframe",
    "load_nuscenes",
    "open_label_folder",
    "prepare_nuscenes",
    "process_scene",
    "read_camera_labels",
    "world_from_sensor",
]

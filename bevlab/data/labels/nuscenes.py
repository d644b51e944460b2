"""nuScenes label generation (``bevlab prepare nuscenes``): both label files for every keyframe and camera.

Reads a dataroot's tables (checked: :mod:`bevlab.data.nuscenes_records`), map expansion layers and LiDAR
sweeps as nuscenes-devkit does (:mod:`bevlab.data.labels.nuscenes_tables`, :mod:`bevlab.data.labels.maps`:
the devkit's records and arithmetic without its import cost; neither the devkit nor torch is imported),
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
from typing import TYPE_CHECKING

import numpy as np

from bevlab.data.labels.folder import (
    PrepareReport,
    SceneResult,
    check_options,
    finish_prepare,
    open_label_folder,
    read_camera_labels,
    run_scenes,
    write_or_keep,
)
from bevlab.data.labels.manifest import Manifest, SceneStats
from bevlab.data.labels.maps import MapPolygons, load_map_polygons
from bevlab.data.labels.nuscenes_tables import (
    box_bottom_corners,
    category_to_detection_name,
    read_lidar_points,
)
from bevlab.data.labels.render import CameraKeyframe, CameraLabels, bev_patch_bounds, render_camera_labels
from bevlab.data.locking import locked_output
from bevlab.data.nuscenes_records import (
    checked_intrinsics,
    image_size,
    load_tables,
    nuscenes_record,
    sample_data_field,
    sample_data_file,
    scene_location,
    scene_samples,
    table_file,
    world_from_sensor,
)
from bevlab.data.protocol import NUSCENES_CAMERAS, NUSCENES_LAYOUT
from bevlab.errors import ConfigError, DataError
from bevlab.geometry.grid import BEVGrid

if TYPE_CHECKING:
    from bevlab.data.labels.check import CheckFrame

log = logging.getLogger("bevlab.prepare")

CAMERA_NAMES: tuple[str, ...] = NUSCENES_CAMERAS
LIDAR = "LIDAR_TOP"


def lidar_points_world(nusc, lidar_sd: dict) -> np.ndarray:
    """``(n, 3)`` the sweep of a LIDAR_TOP sample_data in the global frame."""
    path = sample_data_file(nusc, lidar_sd)
    hint = "restore the file from the dataset's archive, then rerun the same command"
    if not path.is_file():
        raise DataError(f"LiDAR sweep of sample_data {lidar_sd['token']} is missing", path=path, hint=hint)
    size = path.stat().st_size
    if size == 0 or size % (5 * 4):
        raise DataError(
            f"LiDAR sweep is truncated or corrupt ({size} bytes, not a whole number of 5 float32 points)",
            path=path, hint=hint,
        )  # fmt: skip
    pts = read_lidar_points(path)
    if not np.isfinite(pts).all():
        raise DataError("LiDAR sweep holds NaN or inf coordinates (corrupt file)", path=path, hint=hint)
    t = world_from_sensor(nusc, lidar_sd)
    world = pts @ t[:3, :3].T
    for j in range(3):  # ``+ t[:3, 3]`` column by column: the same sums, no 3-wide inner loop per point
        world[:, j] += t[j, 3]
    return world


def camera_keyframe(nusc, cam_sd: dict, lidar_world: np.ndarray) -> CameraKeyframe:
    """The :class:`CameraKeyframe` of one camera keyframe sample_data: calibration, pose, boxes, LiDAR.

    The box footprints are those of its sample's annotations, as ``NuScenes.get_boxes`` gives them for a
    keyframe; ``lidar_world`` is passed through.

    Raises:
        DataError: a record it needs is missing or broken (the error names it).
    """
    referrer = f"sample_data {cam_sd['token']!r}"
    calib_token = sample_data_field(nusc, cam_sd, "calibrated_sensor_token")
    calib = nuscenes_record(nusc, "calibrated_sensor", calib_token, referrer)
    sample = nuscenes_record(nusc, "sample", sample_data_field(nusc, cam_sd, "sample_token"), referrer)
    records = [
        nuscenes_record(nusc, "sample_annotation", t, f"sample {sample['token']!r}") for t in sample["anns"]
    ]
    footprints = _box_footprints(nusc, records)
    return CameraKeyframe(
        token=cam_sd["token"],
        intrinsics=checked_intrinsics(calib, nusc),
        world_from_cam=world_from_sensor(nusc, cam_sd),
        image_hw=image_size(nusc, cam_sd),
        box_footprints=footprints,
        box_classes=[category_to_detection_name(r["category_name"]) for r in records],
        lidar_world=lidar_world,
    )


def _box_footprints(nusc, records: list[dict]) -> np.ndarray:
    """``(n, 4, 2)`` :func:`box_bottom_corners` of annotation records.

    The records are converted once; only a failure looks for the record that caused it.

    Raises:
        DataError: a record's translation, size or rotation is missing, of the wrong length or not finite
            (the error names the record).
    """
    try:
        with np.errstate(invalid="ignore"):  # a NaN field is reported below, by its record
            corners = box_bottom_corners(records)  # n 4 2
        finite = np.isfinite(corners).all(axis=(1, 2))
        bad = [r for r, ok in zip(records, finite, strict=True) if not ok]
    except (KeyError, TypeError, ValueError):
        bad = [r for r in records if not _box_fields_ok(r)] or records[:1]
    if bad:
        raise DataError(
            "holds NaN or inf, or lacks a number (translation, size or rotation)",
            path=table_file(nusc, "sample_annotation"), field=f"sample_annotation {bad[0].get('token')!r}",
            hint="fix or restore this record",
        )  # fmt: skip
    return corners


def _box_fields_ok(record: dict) -> bool:
    try:
        values = [np.asarray(record[k], dtype=np.float64) for k in ("translation", "size", "rotation")]
    except (KeyError, TypeError, ValueError):
        return False
    return [v.shape for v in values] == [(3,), (3,), (4,)] and all(np.isfinite(v).all() for v in values)


# the work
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
    """The tables (of ``sample_data`` and ``ego_pose``: the keyframes of the cameras and LiDAR) and maps."""
    channels = (*job.cameras, LIDAR)
    key = (job.dataroot, job.version, channels)
    if _STATE.get("key") != key:
        _STATE.clear()
        nusc = load_tables(job.dataroot, job.version, keyframes_only=True, channels=channels)
        _STATE.update(key=key, nusc=nusc, maps={})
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
    location = scene_location(nusc, scene)
    maps = _maps_for(location, job)
    result = SceneResult(scene_name, {cam: SceneStats() for cam in job.cameras})
    for sample in scene_samples(nusc, scene):
        sweep = functools.cache(partial(_sample_lidar, nusc, sample, scene_name))  # read once, when needed
        for cam in job.cameras:
            if cam not in sample["data"]:
                raise ValueError(f"sample {sample['token']} of {scene_name} has no {cam} (cameras)")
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
    # maps.query_rings(bev_patch_world(...)) without making the patch polygon: the query reads its bounds
    rings = maps.rings.select(maps.rings.near(bev_patch_bounds(frame.world_from_cam, grid)))
    return render_camera_labels(frame, rings, grid)


# the command
def _select_scenes(nusc, scenes: Sequence[str] | None) -> list[str]:
    names = [s["name"] for s in nusc.scene]
    if not scenes:
        return sorted(names)
    unknown = sorted(set(scenes) - set(names))
    if unknown:
        raise ConfigError(
            f"{', '.join(unknown)} not in this dataset ({len(names)} scenes, e.g. "
            f"{', '.join(sorted(names)[:3])})",
            field="scenes",
        )
    return sorted(set(scenes))


def _check_cameras(nusc, cameras: Sequence[str]) -> None:
    channels = {s["channel"] for s in nusc.sensor}
    missing = [c for c in cameras if c not in channels]
    if missing:
        known = sorted(c for c in channels if c.startswith("CAM"))
        raise ConfigError(
            f"{', '.join(missing)} not in this dataset's sensors ({', '.join(known)})", field="cameras"
        )


@locked_output("out", "bevlab prepare")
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
    """Generate the labels of ``scenes`` (default: all) for ``cameras`` into ``out``; see the module doc.

    The descriptions below are also the help of ``bevlab prepare nuscenes`` (its options are these
    parameters, :mod:`bevlab.cli.prepare`).

    Args:
        dataroot: nuScenes dataroot (holds <version>/, maps/, samples/)
        version: table folder, e.g. v1.0-trainval, v1.0-mini, v1.0-synth
        out: label folder to write (created; reruns resume)
        cameras: cameras to label
        workers: parallel processes over scenes
        scenes: only these scene names (default: all)
        overwrite: rewrite label files that exist (default: keep every valid file)
        check: render K samples (image, BEV labels, masks) to <out>/check/ for a person to look at
        grid: the BEV grid of the labels
        progress: show a progress bar

    Returns:
        What was written and kept, and the check renders.
    """
    from bevlab import __version__

    start = time.perf_counter()
    dataroot, out = Path(dataroot), Path(out)
    if not dataroot.is_dir():
        raise ConfigError("is not a folder", path=dataroot, field="dataroot")
    check_options(workers, check)
    cameras = tuple(dict.fromkeys(cameras))
    if not cameras:
        raise ConfigError("give at least one camera", field="cameras")
    bad = [c for c in cameras if c not in CAMERA_NAMES]
    if bad:
        raise ConfigError(
            f"unknown {', '.join(bad)}; nuScenes cameras are {', '.join(CAMERA_NAMES)}", field="cameras"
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
    for loc in sorted({scene_location(nusc, s) for s in nusc.scene if s["name"] in names}):
        _maps_for(loc, job)

    results = run_scenes(process_scene, names, job, workers, progress, version)
    report = finish_prepare(out, manifest, names, results, start)
    if check:
        from bevlab.data.labels.check import render_checks  # matplotlib and torch: only for --check

        report.check_files = render_checks(check_frames(nusc, report.tokens), out, check, grid)
    return report


def check_frames(nusc, tokens: Sequence[str]) -> list[CheckFrame]:
    """The :class:`CheckFrame` of camera sample_data ``tokens`` (for ``--check``)."""
    from bevlab.data.labels.check import CheckFrame

    frames = []
    for token in tokens:
        sd = nusc.get("sample_data", token)
        calib = nusc.get("calibrated_sensor", sd["calibrated_sensor_token"])
        scene = nusc.get("scene", nusc.get("sample", sd["sample_token"])["scene_token"])["name"]
        frames.append(
            CheckFrame(
                token,
                sample_data_file(nusc, sd),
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
    "open_label_folder",
    "prepare_nuscenes",
    "process_scene",
    "read_camera_labels",
]

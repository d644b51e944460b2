"""Argoverse 2 label generation (``bevlab prepare argoverse2``): both label files for every camera frame.

Reads one split of an Argoverse 2 Sensor Dataset (``<root>/<split>/<log_id>/``) with av2's own loaders (pose
and calibration tables, ``PinholeCamera``, ``Sweep``, ``ArgoverseStaticMap``, the ground-height raster). A
*frame* is a LiDAR sweep (every ``every``-th of the log) together with the camera image that av2's
``SynchronizationDB`` rule pairs with it (:func:`log_frames`); sweeps without such an image are left out.
Each frame's labels are on the BEV grid (docs/protocol.md) in that camera's frame, over the frame's *ground
frame*: its ego frame at the image's timestamp, lowered onto the road (see
:meth:`Av2Log.city_from_ground`). Written to ``<out>/pon/<log_id>/<camera>/<image ts>.png`` and
``<out>/bevlab/...`` with :data:`~bevlab.data.protocol.ARGOVERSE2_LAYOUT`, atomically, parallel over logs,
resumable, with a manifest and per-log class statistics (:mod:`bevlab.data.labels.folder`). See
docs/labels.md.
"""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property, partial
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import shapely

from bevlab.data.labels.folder import (
    PrepareReport,
    SceneResult,
    check_options,
    finish_prepare,
    open_label_folder,
    run_scenes,
    write_or_keep,
)
from bevlab.data.labels.manifest import Manifest, SceneStats, file_formats
from bevlab.data.labels.maps import MapPolygons, areal_parts
from bevlab.data.labels.render import CameraKeyframe, CameraLabels, bev_patch_world, render_camera_labels
from bevlab.data.locking import locked_output
from bevlab.data.protocol import (
    ARGOVERSE2_CAMERAS,
    ARGOVERSE2_LABEL_EVERY,
    ARGOVERSE2_LAYOUT,
    ARGOVERSE2_SPLITS,
    ARGOVERSE_MAP_LAYERS,
    argoverse2_class,
)
from bevlab.data.records import image_side
from bevlab.errors import ConfigError, DataError
from bevlab.geometry.grid import BEVGrid

if TYPE_CHECKING:
    from bevlab.data.labels.check import CheckFrame

RESTORE = "restore the log's files from the Argoverse 2 archive"
log = logging.getLogger("bevlab.prepare")

SPLITS, CAMERAS, DEFAULT_EVERY = ARGOVERSE2_SPLITS, ARGOVERSE2_CAMERAS, ARGOVERSE2_LABEL_EVERY
MAP_QUERY_MARGIN = 5.0
"""Metres around the grid's ground patch searched for map polygons (the ground frame is tilted)."""


@dataclass(frozen=True)
class Av2Frame:
    """One camera frame: a LiDAR sweep and the image synchronised with it."""

    log_id: str
    camera: str
    lidar_ts: int
    image_ts: int
    image: Path

    @property
    def key(self) -> str:
        """The label file's name: ``<log_id>/<camera>/<image timestamp ns>``."""
        return f"{self.log_id}/{self.camera}/{self.image_ts}"


def list_logs(split_dir: Path) -> list[str]:
    """The log ids of a split folder (sub-folders holding ``city_SE3_egovehicle.feather``)."""
    return sorted(p.name for p in split_dir.iterdir() if (p / "city_SE3_egovehicle.feather").is_file())


def log_frames(split_dir: str | Path, log_id: str, camera: str, every: int = 1) -> list[Av2Frame]:
    """Every ``every``-th LiDAR sweep of a log that has a synchronised ``camera`` image, in time order.

    A sweep is paired with the ``camera`` image closest in time (the earlier one on a tie) when it is within
    half a camera period (25 ms), av2's ``SynchronizationDB.get_closest_cam_channel_timestamp`` rule; a sweep
    without one is left out. Only the log's LiDAR folder and that camera's folder are listed (av2's database
    lists all nine cameras' folders: on a full split most of ``Argoverse2DataModule.setup``'s time).

    Raises:
        ValueError: the log has no LiDAR sweeps.
    """
    split_dir = Path(split_dir)
    lidar_dir = split_dir / log_id / "sensors" / "lidar"
    stamps = _timestamps(lidar_dir, ".feather")
    if not len(stamps):
        raise ValueError(f"log {log_id}: no LiDAR sweeps in {lidar_dir}")
    camera_dir = split_dir / log_id / "sensors" / "cameras" / camera
    images = _timestamps(camera_dir, ".jpg")
    frames = []
    if not len(images):
        return frames
    sweeps = stamps[::every]
    after = np.searchsorted(images, sweeps)  # images[after - 1] < sweep <= images[after]
    left, right = np.clip(after - 1, 0, len(images) - 1), np.clip(after, 0, len(images) - 1)
    closest = np.where(np.abs(images[right] - sweeps) < np.abs(sweeps - images[left]), right, left)
    for ts, cam_ts in zip(sweeps.tolist(), images[closest].tolist(), strict=True):
        if abs(cam_ts - ts) <= MAX_SYNC_NS:
            frames.append(Av2Frame(log_id, camera, ts, cam_ts, camera_dir / f"{cam_ts}.jpg"))
    return frames


MAX_SYNC_NS = 25_000_000
"""Largest sweep-to-image time difference of a frame: half the 20 Hz camera period (av2's
``SynchronizationDB.MAX_LIDAR_RING_CAM_TIMESTAMP_DIFF``, the same for its stereo cameras)."""


def _timestamps(folder: Path, suffix: str) -> np.ndarray:
    """Sorted int64 timestamps of the ``<ns><suffix>`` files of ``folder``; none for a missing folder.

    As in av2, the timestamp is the last ``_``-separated part of the name; hidden files (``glob``'s rule) and
    other suffixes are left out.
    """
    try:
        with os.scandir(folder) as entries:
            names = [e.name for e in entries if e.name.endswith(suffix) and not e.name.startswith(".")]
    except FileNotFoundError:
        names = []
    return np.sort(np.array([int(n[: -len(suffix)].split("_")[-1]) for n in names], dtype=np.int64))


_MAP_VERTICES = {
    "vector_drivable_areas": lambda area: area.xyz,
    "vector_pedestrian_crossings": lambda crossing: crossing.polygon,
    "vector_lane_segments": lambda segment: segment.polygon_boundary,
}
"""The ``(n, 3)`` city vertices of an element of each av2 map layer."""


def _translation_z(h: float) -> np.ndarray:
    t = np.eye(4)
    t[2, 3] = h
    return t


class Av2Log:
    """The geometry and annotations of one log (``<split_dir>/<log_id>``), read with av2's loaders once."""

    def __init__(self, split_dir: str | Path, log_id: str, camera: str) -> None:
        """Read the log's calibration of ``camera`` and its ego poses (maps and annotations: on first use).

        Args:
            split_dir: the split folder holding the log (``<root>/train``, ...).
            log_id: the log's folder name.
            camera: the camera whose frames are labelled (e.g. ``ring_front_center``).

        Raises:
            DataError: a calibration or pose file is missing or holds a broken value.
            ConfigError: the log has no ``camera``.
        """
        from av2.geometry.camera.pinhole_camera import Intrinsics, PinholeCamera
        from av2.geometry.geometry import quat_to_mat
        from av2.utils.io import read_ego_SE3_sensor, read_feather

        self.dir = Path(split_dir) / log_id
        self.log_id, self.camera = log_id, camera
        for name in (
            "city_SE3_egovehicle.feather",
            "calibration/intrinsics.feather",
            "calibration/egovehicle_SE3_sensor.feather",
        ):
            if not (self.dir / name).is_file():
                raise DataError(f"{name} of log {log_id} is missing", path=self.dir / name, hint=RESTORE)
        calib = read_feather(self.dir / "calibration" / "intrinsics.feather").set_index("sensor_name")
        if camera not in calib.index:
            raise ConfigError(
                f"{camera}: not in {self.dir / 'calibration' / 'intrinsics.feather'} "
                f"({', '.join(calib.index)})",
                field="camera",
            )
        intrinsics_file = self.dir / "calibration" / "intrinsics.feather"
        try:  # PinholeCamera.from_feather's construction, on the table read above (not read again)
            params = calib.loc[camera]
            intrinsics = Intrinsics(
                fx_px=params["fx_px"], fy_px=params["fy_px"], cx_px=params["cx_px"], cy_px=params["cy_px"],
                width_px=int(params["width_px"]), height_px=int(params["height_px"]),
            )  # fmt: skip
            pinhole = PinholeCamera(read_ego_SE3_sensor(self.dir)[camera], intrinsics, camera)
        except (KeyError, ValueError, IndexError) as err:
            raise DataError(
                f"the calibration of {camera} is malformed ({type(err).__name__}: {err})",
                path=self.dir / "calibration", hint=RESTORE,
            ) from err  # fmt: skip
        self.intrinsics = np.asarray(pinhole.intrinsics.K, dtype=np.float64)
        k = self.intrinsics
        if not (np.isfinite(k).all() and k[0, 0] > 0 and k[1, 1] > 0):
            raise DataError(
                f"the intrinsics of {camera} are not a finite pinhole matrix: {k.tolist()}",
                path=intrinsics_file, field=f"{camera}: fx_px, fy_px, cx_px, cy_px", hint=RESTORE,
            )  # fmt: skip
        self.distortion = tuple(float(calib.loc[camera, k]) for k in ("k1", "k2", "k3"))
        if not np.isfinite(self.distortion).all():
            raise DataError(f"NaN or inf distortion {self.distortion}", path=intrinsics_file,
                            field=f"{camera}: k1, k2, k3", hint=RESTORE)  # fmt: skip
        """Radial distortion of the images (av2 ships them unrectified; ``PinholeCamera`` ignores it)."""
        self.image_hw = tuple(
            image_side(getattr(pinhole, n), source=intrinsics_file, field=f"{camera}: {n}")
            for n in ("height_px", "width_px")
        )
        self.ego_from_cam = np.asarray(pinhole.ego_SE3_cam.transform_matrix, dtype=np.float64)
        if not np.isfinite(self.ego_from_cam).all():
            raise DataError(f"the pose of {camera} holds NaN or inf",
                            path=self.dir / "calibration" / "egovehicle_SE3_sensor.feather", field=camera,
                            hint=RESTORE)  # fmt: skip
        # av2's read_city_SE3_ego, without an SE3 object per row (real logs have ~2700 rows, ~30 are used)
        poses = read_feather(self.dir / "city_SE3_egovehicle.feather")
        self._rotations = quat_to_mat(poses.loc[:, ["qw", "qx", "qy", "qz"]].to_numpy())  # n 3 3
        self._translations = poses.loc[:, ["tx_m", "ty_m", "tz_m"]].to_numpy()  # n 3
        self._pose_row = {ts: i for i, ts in enumerate(poses["timestamp_ns"].to_numpy().tolist())}
        self._ground_warned = False

    # geometry
    def city_from_ego(self, timestamp_ns: int) -> np.ndarray:
        """``(4, 4)`` ego pose at a sensor timestamp (exact, like av2's ``get_city_SE3_ego``)."""
        row = self._pose_row.get(int(timestamp_ns))
        path = self.dir / "city_SE3_egovehicle.feather"
        if row is None:
            raise DataError(f"no ego pose at timestamp {timestamp_ns}", path=path, field="timestamp_ns",
                            hint=RESTORE)  # fmt: skip
        matrix = np.eye(4)  # av2's SE3.transform_matrix
        matrix[:3, :3], matrix[:3, 3] = self._rotations[row], self._translations[row]
        if not np.isfinite(matrix).all():
            raise DataError(f"the ego pose at timestamp {timestamp_ns} holds NaN or inf", path=path,
                            field="tx_m, ty_m, tz_m, qw, qx, qy, qz", hint=RESTORE)  # fmt: skip
        return matrix

    @cached_property
    def _ground(self):
        from av2.map.map_api import GroundHeightLayer

        try:
            return GroundHeightLayer.from_file(self.dir / "map")
        except (RuntimeError, FileNotFoundError, ValueError) as err:
            raise ValueError(
                f"log {self.log_id}: no ground-height raster in {self.dir / 'map'} ({err})"
            ) from err

    def ego_height(self, city_from_ego: np.ndarray) -> float:
        """Height (m) of the ego origin (the rear axle, about 0.33 m on real logs) above the map's ground."""
        ground = float(self._ground.get_ground_height_at_xy(city_from_ego[None, :3, 3])[0])
        if not np.isfinite(ground):
            if not self._ground_warned:
                log.warning("log %s: ego outside the ground-height raster; ground = ego z = 0", self.log_id)
                self._ground_warned = True
            return 0.0
        return float(city_from_ego[2, 3] - ground)

    def city_from_ground(self, timestamp_ns: int) -> np.ndarray:
        """``(4, 4)`` float64: the ground frame of the frame at ``timestamp_ns`` -> city.

        It is the ego frame at ``timestamp_ns`` moved down its z axis by :meth:`ego_height`, so that its plane
        z = 0 is the road under the ego (docs/protocol.md asks for the reference ego frame; av2's ego origin
        is the rear axle, above the road).
        """
        city_from_ego = self.city_from_ego(timestamp_ns)
        return city_from_ego @ _translation_z(-self.ego_height(city_from_ego))

    def city_from_cam(self, timestamp_ns: int) -> np.ndarray:
        """``(4, 4)`` float64 pose of the camera in the city frame at a sensor timestamp (ns)."""
        return self.city_from_ego(timestamp_ns) @ self.ego_from_cam

    # labels inputs
    @cached_property
    def map_polygons(self) -> MapPolygons:
        """Drivable areas, pedestrian crossings and lane segments of the log's vector map (city, with z)."""
        from av2.map.map_api import ArgoverseStaticMap

        map_dir = self.dir / "map"
        try:
            avm = ArgoverseStaticMap.from_map_dir(map_dir, build_raster=False)
        except (RuntimeError, FileNotFoundError, KeyError) as err:
            raise ValueError(f"log {self.log_id}: cannot read the vector map in {map_dir} ({err})") from err
        vertices = {
            name: [_MAP_VERTICES[layer](element) for element in getattr(avm, layer).values()]
            for name, layer in ARGOVERSE_MAP_LAYERS.items()
        }
        polygons = {
            name: [p for v in rings if len(v) >= 3 for p in areal_parts(shapely.Polygon(v))]
            for name, rings in vertices.items()
        }
        for name, polys in polygons.items():
            if not polys:
                log.warning("log %s: the vector map has no %s: its labels are all 0", self.log_id, name)
        return MapPolygons(self.log_id, polygons)

    @cached_property
    def _annotations(self) -> dict[int, tuple[np.ndarray, list[str | None]]]:
        from av2.utils.io import read_feather

        path = self.dir / "annotations.feather"
        if not path.is_file():
            raise ValueError(
                f"log {self.log_id}: {path} does not exist (Argoverse 2's test split has no public cuboids, "
                f"so it cannot be labelled)"
            )
        table = read_feather(path)
        corners = bottom_corners_ego(table)  # all at once, then split by sweep
        classes = np.array([argoverse2_class(c) for c in table["category"]], dtype=object)
        return {
            int(ts): (corners[rows], classes[rows].tolist())
            for ts, rows in table.groupby("timestamp_ns").indices.items()
        }

    def cuboids(self, lidar_ts: int) -> tuple[np.ndarray, list[str | None]]:
        """Bottom corners ``(n, 4, 3)`` and PON class (or ``None``) of each cuboid annotated at a sweep.

        The corners are in the ego frame at ``lidar_ts`` (metres); a sweep without annotations has none.
        """
        return self._annotations.get(int(lidar_ts), (np.zeros((0, 4, 3)), []))

    def sweep(self, lidar_ts: int) -> np.ndarray:
        """``(n, 3)`` the sweep's returns in the ego frame at ``lidar_ts`` (av2's ``Sweep``)."""
        from av2.structures.sweep import Sweep

        path = self.dir / "sensors" / "lidar" / f"{lidar_ts}.feather"
        if not path.is_file():
            raise DataError(f"LiDAR sweep of log {self.log_id} does not exist", path=path, hint=RESTORE)
        return Sweep.from_feather(path).xyz.astype(np.float64)

    def camera_frame(self, frame: Av2Frame) -> CameraKeyframe:
        """Everything the labels of ``frame`` depend on, in its ground frame."""
        ground_from_city = np.linalg.inv(self.city_from_ground(frame.image_ts))
        ground_from_lidar_ego = ground_from_city @ self.city_from_ego(frame.lidar_ts)
        corners, classes = self.cuboids(frame.lidar_ts)
        corners = corners @ ground_from_lidar_ego[:3, :3].T + ground_from_lidar_ego[:3, 3]
        points = self.sweep(frame.lidar_ts)
        return CameraKeyframe(
            token=frame.key,
            intrinsics=self.intrinsics,
            world_from_cam=ground_from_city @ self.city_from_cam(frame.image_ts),
            image_hw=self.image_hw,
            box_footprints=corners[..., :2],
            box_classes=classes,
            lidar_world=points @ ground_from_lidar_ego[:3, :3].T + ground_from_lidar_ego[:3, 3],
        )

    def static_polygons(self, frame: Av2Frame, world_from_cam: np.ndarray, grid: BEVGrid) -> dict[str, list]:
        """The map polygons near the frame's grid, in its ground frame (``x, y``; projected along its z)."""
        city_from_ground = self.city_from_ground(frame.image_ts)
        ground_from_city = np.linalg.inv(city_from_ground)
        patch = bev_patch_world(world_from_cam, grid, margin=MAP_QUERY_MARGIN)
        patch_city = shapely.transform(
            patch, lambda p: p @ city_from_ground[:2, :2].T + city_from_ground[:2, 3]
        )
        return {
            name: transform_polygons(polys, ground_from_city)
            for name, polys in self.map_polygons.query(patch_city).items()
            if polys
        }

    def render(self, frame: Av2Frame, grid: BEVGrid) -> CameraLabels:
        """The label masks of ``frame`` on ``grid`` (the camera's BEV frame); both files come from them."""
        keyframe = self.camera_frame(frame)
        return render_camera_labels(
            keyframe, self.static_polygons(frame, keyframe.world_from_cam, grid), grid, ARGOVERSE2_LAYOUT
        )


def transform_polygons(polygons: Sequence[shapely.Polygon], b_from_a: np.ndarray) -> list[shapely.Polygon]:
    """3D polygons of frame ``a`` -> 2D polygons in frame ``b`` (``x, y`` after the 4x4 ``b_from_a``)."""
    lin, off = b_from_a[:3, :3], b_from_a[:3, 3]
    moved = shapely.transform(np.asarray(polygons, dtype=object), lambda p: p @ lin.T + off, include_z=True)
    return list(shapely.force_2d(moved))


def bottom_corners_ego(rows) -> np.ndarray:
    """``(n, 4, 3)`` bottom corners of av2 cuboid rows, in ring order, in the frame the rows are given in.

    A row holds ``qw..qz``, ``tx_m..tz_m``, ``length_m`` along the object's x, ``width_m`` along y and
    ``height_m`` (metres).
    """
    from bevlab.geometry import quaternion_to_matrix

    rot = quaternion_to_matrix(np.array(rows[["qw", "qx", "qy", "qz"]], dtype=np.float64)).numpy()  # n 3 3
    centre = rows[["tx_m", "ty_m", "tz_m"]].to_numpy(np.float64)
    half = rows[["length_m", "width_m", "height_m"]].to_numpy(np.float64) / 2
    signs = np.array([[1, 1, -1], [1, -1, -1], [-1, -1, -1], [-1, 1, -1]], dtype=np.float64)
    local = signs[None] * half[:, None]  # n 4 3
    return np.einsum("nij,nkj->nki", rot, local) + centre[:, None]


# the work
@dataclass
class _Job:
    split_dir: str
    out: str
    camera: str
    grid: BEVGrid
    overwrite: bool
    every: int


def process_log(log_id: str, job: _Job) -> SceneResult:
    """Write (or keep) the labels of every frame of one log; return its statistics."""
    frames = log_frames(job.split_dir, log_id, job.camera, job.every)
    result = SceneResult(log_id, {job.camera: SceneStats()})
    result.skipped = len(_sweeps(job.split_dir, log_id)[:: job.every]) - len(frames)
    log_data = Av2Log(job.split_dir, log_id, job.camera)
    for frame in frames:
        write_or_keep(
            job.out,
            frame.key,
            job.grid,
            job.overwrite,
            partial(log_data.render, frame, job.grid),
            result,
            job.camera,
            ARGOVERSE2_LAYOUT,
        )
    return result


def _sweeps(split_dir: str | Path, log_id: str) -> list[Path]:
    return sorted((Path(split_dir) / log_id / "sensors" / "lidar").glob("*.feather"))


# the command
def _select_logs(split_dir: Path, logs: Sequence[str] | None) -> list[str]:
    names = list_logs(split_dir)
    if not names:
        raise ConfigError(
            "holds no Argoverse 2 log (no <log_id>/city_SE3_egovehicle.feather)", path=split_dir, field="root"
        )
    if not logs:
        return names
    unknown = sorted(set(logs) - set(names))
    if unknown:
        raise ConfigError(
            f"{', '.join(unknown)} not in {split_dir} ({len(names)} logs, e.g. {', '.join(names[:3])})",
            field="logs",
        )
    return sorted(set(logs))


@locked_output("out", "bevlab prepare")
def prepare_argoverse2(
    root: str | Path,
    split: str,
    out: str | Path,
    camera: str = "ring_front_center",
    workers: int = 1,
    logs: Sequence[str] | None = None,
    every: int = DEFAULT_EVERY,
    overwrite: bool = False,
    check: int = 0,
    grid: BEVGrid = BEVGrid(),
    progress: bool = True,
) -> PrepareReport:
    """Label ``logs`` (default: all) of ``<root>/<split>`` into ``out``; see the module doc.

    The descriptions below are also the help of ``bevlab prepare argoverse2`` (its options are these
    parameters, :mod:`bevlab.cli.prepare`).

    Args:
        root: Argoverse 2 Sensor Dataset root (holds train/ val/ test/)
        split: the split folder to label
        out: label folder of that split (created; reruns resume)
        camera: the camera to label
        workers: parallel processes over logs
        logs: only these log ids (default: all)
        every: label every K-th LiDAR sweep (10 Hz; the default 5 gives 2 Hz, nuScenes' keyframe rate)
        overwrite: rewrite label files that exist (default: keep every valid file)
        check: render K frames (image, BEV labels, masks) to <out>/check/ for a person to look at
        grid: the BEV grid of the labels
        progress: show a progress bar

    Returns:
        What was written and kept, and the check renders.
    """
    from bevlab import __version__

    start = time.perf_counter()
    root, out = Path(root), Path(out)
    if not root.is_dir():
        raise ConfigError("is not a folder", path=root, field="root")
    if split not in SPLITS:
        raise ConfigError(f"must be one of {', '.join(SPLITS)}, got {split!r}", field="split")
    split_dir = root / split
    if not split_dir.is_dir():
        found = [s for s in SPLITS if (root / s).is_dir()]
        raise ConfigError(
            f"has no {split}/ folder (found: {', '.join(found) or 'none'})", path=root, field="root"
        )
    check_options(workers, check)
    if camera not in CAMERAS:
        raise ConfigError(f"unknown {camera!r}; Argoverse 2 cameras are {', '.join(CAMERAS)}", field="camera")
    if not isinstance(every, int) or every < 1:
        raise ConfigError(f"must be an integer >= 1, got {every!r}", field="every")
    names = _select_logs(split_dir, logs)
    manifest = Manifest(
        "argoverse2",
        split,
        grid,
        formats=file_formats(ARGOVERSE2_LAYOUT),
        cameras=[camera],
        bevlab_version=__version__,
        options={"every": every},
    )
    manifest = open_label_folder(out, manifest)
    manifest.complete = False
    manifest.write(out)

    job = _Job(str(split_dir.resolve()), str(out), camera, grid, overwrite, every)
    results = run_scenes(process_log, names, job, workers, progress, f"argoverse2 {split}", unit="logs")
    report = finish_prepare(out, manifest, names, results, start)
    if report.skipped:
        log.warning(
            "%d of %d LiDAR sweeps (every %d) have no synchronised %s image: left out",
            report.skipped,
            report.skipped + report.samples,
            every,
            camera,
        )
    if not report.tokens:
        raise ValueError(
            f"no frame labelled: none of the LiDAR sweeps of {len(names)} logs in {split_dir} has a "
            f"synchronised {camera} image (sensors/cameras/{camera}/<timestamp>.jpg)"
        )
    if check:
        from bevlab.data.labels.check import render_checks  # matplotlib and torch: only for --check

        report.check_files = render_checks(
            check_frames(split_dir, report.tokens), out, check, grid, ARGOVERSE2_LAYOUT
        )
    return report


def check_frames(split_dir: str | Path, keys: Sequence[str]) -> list[CheckFrame]:
    """The :class:`CheckFrame` of label ``keys`` (``log_id/camera/image_ts``) for ``--check``."""
    from bevlab.data.labels.check import CheckFrame

    logs: dict[tuple[str, str], Av2Log] = {}
    frames = []
    for key in keys:
        log_id, camera, ts = key.split("/")
        if (log_id, camera) not in logs:
            logs[log_id, camera] = Av2Log(split_dir, log_id, camera)
        data = logs[log_id, camera]
        ground_from_city = np.linalg.inv(data.city_from_ground(int(ts)))
        frames.append(
            CheckFrame(
                key,
                Path(split_dir) / log_id / "sensors" / "cameras" / camera / f"{ts}.jpg",
                data.intrinsics,
                ground_from_city @ data.city_from_cam(int(ts)),
                f"{log_id}  {camera}  {ts}",
                data.distortion,
            )
        )
    return frames


__all__ = [
    "CAMERAS",
    "DEFAULT_EVERY",
    "SPLITS",
    "Av2Frame",
    "Av2Log",
    "bottom_corners_ego",
    "check_frames",
    "list_logs",
    "log_frames",
    "prepare_argoverse2",
    "process_log",
]

"""The nuScenes tables as label generation reads them, without nuscenes-devkit's import cost.

``import nuscenes`` loads the devkit's plotting, lidarseg and evaluation stack (matplotlib, scikit-learn,
scipy): about 4 s on a 2-core machine, more than labelling 400 keyframes. :class:`NuScenesTables` reads the
same 13 JSON tables with the ``json`` module and builds the devkit's token index and reverse index
(``sample['data']``, ``sample['anns']``, ``sample_annotation['category_name']``, ``sample_data['channel']``
and ``['sensor_modality']``), so records are the dicts ``NuScenes`` would hold and ``get(table, token)``
behaves like ``NuScenes.get`` (a ``KeyError`` for a missing token). The data modules' camera index reads
only :data:`CAMERA_INDEX_TABLES`, and of ``sample_data`` and ``ego_pose`` only the records of its camera's
keyframes (``keyframes_only``, ``channels``); label generation only the keyframes of its cameras and LiDAR.
Where the devkit itself is wanted (the tests' independent checks),
:func:`bevlab.data.nuscenes_records.load_nuscenes` loads ``NuScenes``.

Also here, for the same reason: the devkit's ``category_to_detection_name``, ``LidarPointCloud.from_file``
and ``Box.bottom_corners`` (vectorised), computing exactly what the devkit computes (tested against it).
"""

from __future__ import annotations

import json
import logging
from collections.abc import Sequence
from functools import partial
from pathlib import Path

import numpy as np

log = logging.getLogger("bevlab.data")

TABLE_NAMES: tuple[str, ...] = (
    "category",
    "attribute",
    "visibility",
    "instance",
    "sensor",
    "calibrated_sensor",
    "ego_pose",
    "log",
    "scene",
    "sample",
    "sample_data",
    "sample_annotation",
    "map",
)
"""The tables ``NuScenes`` loads (a missing one is an error there and here)."""

CAMERA_INDEX_TABLES: tuple[str, ...] = ("sensor", "calibrated_sensor", "ego_pose", "log", "scene", "sample",
                                        "sample_data")  # fmt: skip
"""The tables a camera-keyframe index reads (the data modules' ``setup``): not the 1.2 M annotations of
v1.0-trainval nor the instances, categories and maps they need."""

DETECTION_NAMES: dict[str, str] = {
    "movable_object.barrier": "barrier",
    "vehicle.bicycle": "bicycle",
    "vehicle.bus.bendy": "bus",
    "vehicle.bus.rigid": "bus",
    "vehicle.car": "car",
    "vehicle.construction": "construction_vehicle",
    "vehicle.motorcycle": "motorcycle",
    "human.pedestrian.adult": "pedestrian",
    "human.pedestrian.child": "pedestrian",
    "human.pedestrian.construction_worker": "pedestrian",
    "human.pedestrian.police_officer": "pedestrian",
    "movable_object.trafficcone": "traffic_cone",
    "vehicle.trailer": "trailer",
    "vehicle.truck": "truck",
}
"""nuscenes-devkit's ``category_to_detection_name`` mapping (``nuscenes.eval.detection.utils``)."""


def category_to_detection_name(category_name: str) -> str | None:
    """The nuScenes detection class of a category, ``None`` for the categories it does not map."""
    return DETECTION_NAMES.get(category_name)


class NuScenesTables:
    """The tables of ``<dataroot>/<version>/`` with nuscenes-devkit's indexes (see the module docstring).

    Attributes named after the tables hold their records (lists of dicts), like ``NuScenes``.

    Args:
        dataroot: the folder holding ``<version>/`` (and the sensor files).
        version: the table folder, e.g. ``v1.0-trainval``.
        tables: the tables to load (default all 13, as ``NuScenes``; :data:`CAMERA_INDEX_TABLES` for a
            camera-keyframe index). The reverse index covers what they hold: ``sample['anns']`` and
            ``sample_annotation['category_name']`` only with the annotation tables.
        keyframes_only: keep only the keyframe ``sample_data`` records (``is_key_frame``) and the
            ``ego_pose`` records they refer to (``ego_pose_token``): the same dicts, in file order, as
            filtering the whole tables, read without parsing the rest
            (:mod:`bevlab.data.labels.nuscenes_keyframes`; about 10 times faster on v1.0-trainval). Needs
            ``sample_data``, ``sensor`` and ``calibrated_sensor``; ``sample['data']`` then names what is kept.
        channels: with ``keyframes_only``, keep only the keyframes of these sensor channels (e.g.
            ``["CAM_FRONT"]``); ``None``: every channel.
    """

    def __init__(
        self,
        dataroot: str | Path,
        version: str,
        tables: Sequence[str] = TABLE_NAMES,
        keyframes_only: bool = False,
        channels: Sequence[str] | None = None,
    ) -> None:
        """Read the tables of ``<dataroot>/<version>/`` and build the devkit's reverse indexes.

        Raises:
            ValueError: ``tables`` names a table that nuScenes does not have, or ``keyframes_only`` /
                ``channels`` are given without the tables they need.
            FileNotFoundError: a table file is missing (:func:`~bevlab.data.nuscenes_records.load_tables`
                turns this and the other errors into a :class:`~bevlab.errors.DataError`).
            json.JSONDecodeError: a table does not parse.
            KeyError: a record refers to a missing one.
        """
        self.dataroot = str(dataroot)
        self.version = version
        unknown = sorted(set(tables) - set(TABLE_NAMES))
        if unknown:
            raise ValueError(f"tables: {unknown} are not nuScenes tables (known: {', '.join(TABLE_NAMES)})")
        self.table_names = [t for t in TABLE_NAMES if t in tables]
        if channels is not None and not keyframes_only:
            raise ValueError("channels: only with keyframes_only=True")
        if keyframes_only and not {"sample_data", "sensor", "calibrated_sensor"} <= set(self.table_names):
            raise ValueError("keyframes_only: needs the sample_data, sensor and calibrated_sensor tables")
        self.keyframes_only = keyframes_only
        self.channels = None if channels is None else tuple(channels)
        self._token2ind: dict[str, dict[str, int]] = {}
        later = ("ego_pose",) if keyframes_only else ()  # after sample_data: the poses it refers to
        for table_name in [t for t in self.table_names if t not in later] + [t for t in later if t in tables]:
            setattr(self, table_name, self._load_table(table_name))
        self._make_reverse_index()

    @property
    def table_root(self) -> str:
        """The folder of the table files, ``<dataroot>/<version>``."""
        return str(Path(self.dataroot) / self.version)

    def _load_table(self, table_name: str) -> list[dict]:
        path = Path(self.table_root) / f"{table_name}.json"
        if self.keyframes_only and table_name in ("sample_data", "ego_pose"):
            table = self._load_keyframe_records(table_name, path)
        else:
            with open(path) as f:
                table = json.load(f)
        self._token2ind[table_name] = {record["token"]: i for i, record in enumerate(table)}
        return table

    def _load_keyframe_records(self, table_name: str, path: Path) -> list[dict]:
        """The keyframe ``sample_data`` (of :attr:`channels`) or the ``ego_pose`` records they refer to.

        Scanned (:mod:`bevlab.data.labels.nuscenes_keyframes`); where the file does not look as the scan
        expects, read whole and filtered, with the same result. A keyframe whose channel the
        ``calibrated_sensor`` and ``sensor`` tables cannot tell is kept: the reverse index reports it.
        """
        from bevlab.data.labels.nuscenes_keyframes import (
            ScanError,
            keyframe_sample_data,
            records_by_token,
            sample_data_of,
        )

        if table_name == "sample_data":
            other: set[str] = set()
            if self.channels is not None:
                channel = {r["token"]: r["channel"] for r in self.sensor}
                other = {
                    r["token"] for r in self.calibrated_sensor
                    if r["sensor_token"] in channel and channel[r["sensor_token"]] not in self.channels
                }  # fmt: skip
            scan = partial(keyframe_sample_data, path, other)
            select = partial(sample_data_of, other_calibrations=other)
        else:
            # a missing or unhashable token: the index reports the record
            poses = {
                r["ego_pose_token"] for r in self.sample_data
                if "ego_pose_token" in r and not isinstance(r["ego_pose_token"], list | dict)
            }  # fmt: skip
            scan = partial(records_by_token, path, poses)

            def select(table: list[dict]) -> list[dict]:
                return [record for record in table if record["token"] in poses]

        try:
            return scan()
        except ScanError as err:
            log.warning("%s: %s; reading the whole table", path, err)
        with open(path) as f:
            return select(json.load(f))

    def _make_reverse_index(self) -> None:
        """``NuScenes.__make_reverse_index__`` (without the map records' masks), for the tables loaded."""
        annotations = {"sample_annotation", "instance", "category"} <= set(self.table_names)
        if annotations:
            for record in self.sample_annotation:
                inst = self.get("instance", record["instance_token"])
                record["category_name"] = self.get("category", inst["category_token"])["name"]
        for record in self.sample_data:
            sensor = self.get(
                "sensor", self.get("calibrated_sensor", record["calibrated_sensor_token"])["sensor_token"]
            )
            record["sensor_modality"] = sensor["modality"]
            record["channel"] = sensor["channel"]
        for record in self.sample:
            record["data"] = {}
            record["anns"] = []
        for record in self.sample_data:
            if record["is_key_frame"]:
                self.get("sample", record["sample_token"])["data"][record["channel"]] = record["token"]
        if annotations:
            for record in self.sample_annotation:
                self.get("sample", record["sample_token"])["anns"].append(record["token"])

    def get(self, table_name: str, token: str) -> dict:
        """The record of ``token`` in ``table_name`` (``KeyError`` when there is none)."""
        return getattr(self, table_name)[self._token2ind[table_name][token]]


def read_lidar_points(path: str | Path) -> np.ndarray:
    """``(n, 3)`` float64 ``x, y, z`` of a nuScenes ``.pcd.bin`` sweep (5 float32 per point), LiDAR frame.

    The same as the devkit's ``LidarPointCloud.from_file(path).points[:3].T``.
    """
    raw = np.fromfile(path, dtype=np.float32).reshape(-1, 5)
    points = np.empty((len(raw), 3))
    for j in range(3):  # column by column: a strided (n, 3) copy runs 3 values per inner loop
        points[:, j] = raw[:, j]
    return points


def box_bottom_corners(records: list[dict]) -> np.ndarray:
    """``(n, 4, 2)`` world ``X, Y`` of the bottom corners of ``sample_annotation`` records, devkit order.

    The devkit's ``Box(translation, size, Quaternion(rotation)).bottom_corners()[:2].T``, vectorised over the
    boxes with pyquaternion's and the devkit's arithmetic (the same sums in the same order: bit-identical).
    """
    if not records:
        return np.zeros((0, 4, 2))
    q = np.array([r["rotation"] for r in records], dtype=np.float64)  # n 4: w x y z
    wlh = np.array([r["size"] for r in records], dtype=np.float64) * 1.0  # n 3: width, length, height
    centre = np.array([r["translation"] for r in records], dtype=np.float64)  # n 3
    # pyquaternion's rotation_matrix: normalise unless unit within 1e-14, then (Q Qbar^T)[1:, 1:]
    squares = ((q[:, 0] * q[:, 0] + q[:, 1] * q[:, 1]) + q[:, 2] * q[:, 2]) + q[:, 3] * q[:, 3]
    q = np.where((np.abs(1.0 - squares) < 1e-14)[:, None], q, q / np.sqrt(squares)[:, None])
    a, b, c, d = q.T
    q_matrix = np.stack([a, -b, -c, -d, b, a, -d, c, c, d, a, -b, d, -c, b, a], axis=-1).reshape(-1, 4, 4)
    q_bar = np.stack([a, -b, -c, -d, b, a, d, -c, c, -d, a, b, d, c, -b, a], axis=-1).reshape(-1, 4, 4)
    rotation = np.matmul(q_matrix, np.swapaxes(q_bar, 1, 2))[:, 1:, 1:]  # n 3 3
    # Box.corners: the eight corners in the box frame, rotated, translated; bottom_corners: [2, 3, 7, 6]
    w, l, h = wlh.T  # noqa: E741  (the devkit's names)
    local = np.stack(
        [
            l[:, None] / 2 * np.array([1, 1, 1, 1, -1, -1, -1, -1]),
            w[:, None] / 2 * np.array([1, -1, -1, 1, 1, -1, -1, 1]),
            h[:, None] / 2 * np.array([1, 1, -1, -1, 1, 1, -1, -1]),
        ],
        axis=1,
    )  # n 3 8
    corners = np.matmul(rotation, local)[:, :2, [2, 3, 7, 6]]  # n 2 4
    return np.stack([corners[:, 0] + centre[:, 0, None], corners[:, 1] + centre[:, 1, None]], axis=-1)


__all__ = [
    "CAMERA_INDEX_TABLES",
    "DETECTION_NAMES",
    "NuScenesTables",
    "TABLE_NAMES",
    "box_bottom_corners",
    "category_to_detection_name",
    "read_lidar_points",
]

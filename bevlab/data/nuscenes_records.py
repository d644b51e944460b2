"""The nuScenes tables and records, checked: what the data module's index and the label pipeline both read.

Loading (:func:`load_nuscenes` with nuscenes-devkit, :func:`load_tables` without it), record lookups that name
the table file and the referring record, a scene's keyframe chain, a camera's ``sample_data``, image sizes,
poses and calibration. Every broken record is a :class:`~bevlab.errors.DataError` naming the table, the record
and the field. :mod:`bevlab.data.nuscenes` (indexing) and :mod:`bevlab.data.labels.nuscenes` (labels) use it.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from bevlab.data.labels.nuscenes_tables import TABLE_NAMES, NuScenesTables
from bevlab.data.records import MAX_IMAGE_SIDE, file_key, image_side, path_under, record_field
from bevlab.errors import DataError


def check_dataroot(dataroot: str | Path, version: str) -> None:
    """A :class:`DataError` naming the option when the dataroot or its version folder does not exist."""
    root = Path(dataroot)
    if not root.is_dir():
        raise DataError(
            "the nuScenes dataroot does not exist", path=root, field="dataroot",
            hint="point it at the folder holding <version>/, maps/ and samples/ (or run 'bevlab synth')",
        )  # fmt: skip
    table_root = root / version
    if not table_root.is_dir():
        found = sorted(p.name for p in root.glob("v1.0-*"))
        raise DataError(
            "no such table folder in the dataroot", path=table_root, field="version",
            hint=f"the versions there are: {', '.join(found)}" if found else "check the dataroot and version",
        )  # fmt: skip


def load_nuscenes(dataroot: str | Path, version: str):
    """``NuScenes(version, dataroot)`` without its chatter.

    Raises:
        DataError: a missing dataroot, version folder or table, a table that does not parse or a record that
            refers to a missing one (the error names the file).
    """
    from nuscenes import NuScenes

    return _load_checked(
        lambda: NuScenes(version=version, dataroot=str(dataroot), verbose=False), dataroot, version
    )


def load_tables(
    dataroot: str | Path,
    version: str,
    tables: Sequence[str] = TABLE_NAMES,
    keyframes_only: bool = False,
    channels: Sequence[str] | None = None,
) -> NuScenesTables:
    """The tables as :class:`NuScenesTables`: the devkit's records, read without importing it.

    Label generation reads all 13 (the keyframes of its cameras and LiDAR); a camera-keyframe index only
    :data:`CAMERA_INDEX_TABLES` (the keyframes of its camera). ``keyframes_only`` and ``channels``: as
    :class:`NuScenesTables`. Errors as :func:`load_nuscenes`.
    """
    return _load_checked(
        lambda: NuScenesTables(dataroot, version, tables, keyframes_only, channels), dataroot, version
    )


def _load_checked(load: Callable, dataroot: str | Path, version: str):
    import json

    check_dataroot(dataroot, version)
    table_root = Path(dataroot) / version
    hint = "re-extract the dataset's metadata archive (the tables must come from one release)"
    try:
        tables = load()
        _check_tables(tables, table_root, hint)
        return tables
    except FileNotFoundError as err:
        raise DataError("a table file is missing", path=err.filename, hint=hint) from err
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        table = _innermost(err, "table_name")
        path = table_root / f"{table}.json" if table else table_root
        raise DataError(f"the table does not parse as JSON ({err})", path=path, hint=hint) from err
    except DataError:
        raise
    except (KeyError, TypeError, IndexError) as err:  # a record refers to a missing one (devkit's index)
        table = _innermost(err, "table_name")
        missing_field = _missing_field(err)
        if missing_field is not None:
            raise DataError("is missing", path=table_root / f"{missing_field[0]}.json",
                            field=missing_field[1], hint=hint) from None  # fmt: skip
        path = table_root / f"{table}.json" if table else table_root
        what = f"{table} {err} is missing, but other records refer to it" if table else f"malformed ({err!r})"
        raise DataError(f"the tables are inconsistent: {what}", path=path, hint=hint) from None
    except Exception as err:  # noqa: BLE001 - the devkit's own checks raise plain Exceptions about the tables
        what = f"nuscenes-devkit cannot read the tables ({type(err).__name__}: {err})"
        raise DataError(what, path=table_root, hint=hint) from None  # fmt: skip


def _missing_field(err: BaseException) -> tuple[str, str] | None:
    """``(table, "<table> '<token>': <field>")`` when the devkit's index failed on a field a record lacks."""
    import traceback

    if not isinstance(err, KeyError) or not err.args:
        return None
    key = err.args[0]
    frames = list(traceback.walk_tb(err.__traceback__))
    frame = frames[-1][0]  # where the KeyError was raised: a record subscripted by a field name
    nusc = frame.f_locals.get("self")
    for name in ("record", "member", "ann_record", "map_record", "log_record"):
        record = frame.f_locals.get(name)
        if isinstance(record, dict) and key not in record and nusc is not None:
            for table in getattr(nusc, "table_names", []):
                if any(r is record for r in getattr(nusc, table, [])):
                    return table, f"{table} {record.get('token')!r}: {key}"
    return None


def _check_tables(nusc, table_root: Path, hint: str) -> None:
    """Every table a list of records (JSON objects), with at least one scene."""
    for table in nusc.table_names:
        records = getattr(nusc, table, [])
        if not isinstance(records, list) or not all(isinstance(r, dict) for r in records):
            raise DataError(
                "must be a JSON list of records (objects)", path=table_root / f"{table}.json", hint=hint
            )
    if not nusc.scene:
        raise DataError("holds no scene", path=table_root / "scene.json", hint=hint)


def _innermost(err: BaseException, name: str):
    """The value of local ``name`` in the innermost frame of ``err``'s traceback that has one."""
    import traceback

    found = None
    for frame, _ in traceback.walk_tb(err.__traceback__):
        if name in frame.f_locals:
            found = frame.f_locals[name]
    return found


def table_file(nusc, table: str) -> Path:
    """``<dataroot>/<version>/<table>.json``."""
    return _table_file(str(nusc.dataroot), nusc.version, table)


@functools.lru_cache(maxsize=256)
def _table_file(dataroot: str, version: str, table: str) -> Path:
    return Path(dataroot) / version / f"{table}.json"


def nuscenes_record(nusc, table: str, token: str, referrer: str) -> dict:
    """``nusc.get(table, token)``, checked to be a record.

    Raises:
        DataError: the record is missing or not a JSON object; the error names the table file and the record
            that refers to it (``referrer``, e.g. ``sample_data <token>``).
    """
    try:
        record = nusc.get(table, token)
    except (KeyError, TypeError):  # TypeError: a token that is not a string (unhashable)
        raise DataError(
            f"{referrer} refers to {table} {token!r}, which is not in the table",
            path=table_file(nusc, table),
            hint="re-extract the dataset's metadata archive (the tables must come from one release)",
        ) from None
    if not isinstance(record, dict):
        raise DataError(f"{table} {token!r} is not a record (a JSON object)", path=table_file(nusc, table),
                        hint="re-extract the dataset's metadata archive")  # fmt: skip
    return record


def scene_location(nusc, scene: dict) -> str:
    """The map location of a scene (its log's ``location``), checked."""
    what = f"scene {scene.get('name')!r}"
    token = record_field(scene, "log_token", source=table_file(nusc, "scene"), what=what)
    log_record = nuscenes_record(nusc, "log", token, f"{what}: log_token")
    return record_field(log_record, "location", source=table_file(nusc, "log"), what=f"log {token!r}")


def sample_data_field(nusc, sample_data: dict, name: str):
    """A field of a ``sample_data`` record.

    Raises:
        DataError: the field is missing (the error names table, token and field).
    """
    if isinstance(sample_data, dict) and name in sample_data:  # the common case: no error path is built
        return sample_data[name]
    return record_field(sample_data, name, source=table_file(nusc, "sample_data"),
                        what=f"sample_data {sample_data.get('token')!r}")  # fmt: skip


def sample_data_file(nusc, sample_data: dict) -> Path:
    """``<dataroot>/<filename>`` of a ``sample_data`` record.

    Raises:
        DataError: the filename is missing or leaves the dataroot (absolute, ``..``).
    """
    filename = sample_data_field(nusc, sample_data, "filename")
    return path_under(nusc.dataroot, filename, source=table_file(nusc, "sample_data"),
                      field=f"sample_data {sample_data.get('token')!r}: filename")  # fmt: skip


def image_size(nusc, sample_data: dict) -> tuple[int, int]:
    """``(height, width)`` of a camera ``sample_data`` record, checked (whole pixels, 1..100000)."""
    sides = []
    for name in ("height", "width"):
        value = sample_data_field(nusc, sample_data, name)
        if not (type(value) is int and 1 <= value <= MAX_IMAGE_SIDE):  # else image_side returns it as is
            what = f"sample_data {sample_data.get('token')!r}"
            value = image_side(value, source=table_file(nusc, "sample_data"), field=f"{what}: {name}")
        sides.append(value)
    return sides[0], sides[1]


def camera_sample_data(nusc, sample: dict, camera: str, scene_name: str) -> dict:
    """The ``sample_data`` record of ``camera`` of a keyframe, checked.

    Raises:
        DataError: the record is missing, its token cannot name a label file, its filename leaves the
            dataroot or its width or height is not a whole number of pixels.
    """
    data = record_field(
        sample, "data", source=table_file(nusc, "sample"), what=f"sample {sample.get('token')!r}"
    )
    if not isinstance(data, dict) or camera not in data:
        raise DataError(
            f"sample {sample.get('token')!r} of {scene_name} has no {camera} image", field="camera",
            path=table_file(nusc, "sample_data"),
        )  # fmt: skip
    sd = nuscenes_record(nusc, "sample_data", data[camera], f"sample {sample['token']!r}: data.{camera}")
    file_key(
        sd.get("token"), source=table_file(nusc, "sample_data"), field=f"sample_data {sd.get('token')!r}"
    )
    sample_data_file(nusc, sd)
    image_size(nusc, sd)
    return sd


def checked_rigid(record: dict, table: str, nusc=None) -> np.ndarray:
    """``(4, 4)`` float64 transform of a nuScenes ``ego_pose`` / ``calibrated_sensor`` record.

    Raises:
        DataError: ``translation`` or ``rotation`` is missing, non-finite or a zero quaternion (the error
            names the table and record).
    """
    from bevlab.data.labels.frames import rigid_from_nuscenes

    key = None
    if table == "calibrated_sensor":  # one per camera and drive: every keyframe reuses it
        key = ("rigid", _numbers_key(record.get("translation")), _numbers_key(record.get("rotation")))
        if None in key:
            key = None
        elif key in _CALIBRATIONS:
            return _CALIBRATIONS[key].copy()
    for name, size in (("translation", 3), ("rotation", 4)):
        value = record.get(name)
        try:
            array = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError):
            array = np.full(0, np.nan)
        problem = None
        if array.shape != (size,):
            problem = f"must be {size} numbers, got {value!r}"
        elif not np.isfinite(array).all():
            problem = f"holds NaN or inf: {value!r}"
        elif name == "rotation" and np.linalg.norm(array) < 1e-9:
            problem = "is a zero quaternion"
        if problem:
            where = table_file(nusc, table) if nusc is not None else f"{table}.json"
            raise DataError(
                problem, path=where, field=f"{table} {record.get('token')!r}: {name}",
                hint="fix or restore this record (a broken pose would silently misplace every label)",
            )  # fmt: skip
    rigid = rigid_from_nuscenes(record["translation"], record["rotation"])
    if key is not None:
        _remember(key, rigid)
    return rigid


def checked_intrinsics(record: dict, nusc=None) -> np.ndarray:
    """``(3, 3)`` float64 ``camera_intrinsic`` of a ``calibrated_sensor`` record.

    Raises:
        DataError: it is anything but a finite pinhole matrix (fx, fy > 0, last row 0 0 1); the error names
            the table and record.
    """
    value = record.get("camera_intrinsic")
    key = ("intrinsics", _numbers_key(value))
    if key[1] is not None and key in _CALIBRATIONS:
        return _CALIBRATIONS[key].copy()
    try:
        k = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        k = np.full(0, np.nan)
    ok = (
        k.shape == (3, 3)
        and np.isfinite(k).all()
        and k[0, 0] > 0
        and k[1, 1] > 0
        and np.array_equal(k[2], [0.0, 0.0, 1.0])
    )
    if not ok:
        where = table_file(nusc, "calibrated_sensor") if nusc is not None else None
        raise DataError(
            f"must be a finite 3 x 3 pinhole matrix (fx, fy > 0, last row 0 0 1), got {value!r}",
            path=where or "calibrated_sensor.json",
            field=f"calibrated_sensor {record.get('token')!r}: camera_intrinsic",
            hint="fix or restore this record of the camera's calibration",
        )
    if key[1] is not None:
        _remember(key, k)
    return k


_CALIBRATIONS: dict[tuple, np.ndarray] = {}
"""Checked calibrated_sensor transforms and intrinsics by the exact numbers they were made from."""


def _numbers_key(value) -> tuple | str | None:
    """The float64 bits of a (nested) list of JSON numbers, or ``None`` for anything else.

    Equal keys give equal float64 arrays, hence equal checked results; ``None`` is checked every time.
    """
    if type(value) is list and all(type(v) is float for v in value):  # what JSON tables hold
        return tuple(map(float.hex, value))
    if type(value) is float or type(value) is int:
        try:
            return float(value).hex()  # as np.asarray(value, dtype=np.float64) converts it
        except OverflowError:
            return None
    if type(value) is list or type(value) is tuple:
        parts = tuple(_numbers_key(v) for v in value)
        return None if None in parts else parts
    return None


def _remember(key: tuple, value: np.ndarray) -> None:
    if len(_CALIBRATIONS) >= 4096:
        _CALIBRATIONS.clear()
    _CALIBRATIONS[key] = value.copy()


def world_from_sensor(nusc, sample_data: dict) -> np.ndarray:
    """``(4, 4)`` float64 pose of a sample_data's sensor in the global frame (ego pose @ calibration).

    Raises:
        DataError: the ego pose or calibration is missing or broken (the error names the table and record).
    """
    referrer = f"sample_data {sample_data.get('token')!r} ({sample_data.get('filename')})"
    pose = nuscenes_record(nusc, "ego_pose", sample_data_field(nusc, sample_data, "ego_pose_token"), referrer)
    calib_token = sample_data_field(nusc, sample_data, "calibrated_sensor_token")
    calib = nuscenes_record(nusc, "calibrated_sensor", calib_token, referrer)
    return checked_rigid(pose, "ego_pose", nusc) @ checked_rigid(calib, "calibrated_sensor", nusc)


def scene_samples(nusc, scene: dict) -> list[dict]:
    """The keyframes (sample records) of a scene in time order: its ``first_sample_token`` / ``next`` chain.

    The walk stops at a token seen before (a cycle) and at a sample of another scene, so it ends within the
    sample table's size; both, a missing field and a dangling token are a :class:`DataError` naming the
    table, the record and the field.
    """
    name = scene.get("name") if isinstance(scene, dict) else None
    what = f"scene {name!r}"
    token = record_field(scene, "first_sample_token", source=table_file(nusc, "scene"), what=what)
    referrer = f"{what}: first_sample_token"
    out: list[dict] = []
    seen: set[str] = set()
    hint = "fix or restore the sample table (re-extract the dataset's metadata archive)"
    while token:
        if not isinstance(token, str):
            raise DataError(f"must be a token (a string), got {token!r}", path=table_file(nusc, "sample"),
                            field=referrer, hint=hint)  # fmt: skip
        if token in seen:
            raise DataError(
                f"the samples of {what} form a cycle: it leads back to sample {token!r} after {len(out)} "
                "samples",
                path=table_file(nusc, "sample"), field=referrer, hint=hint,
            )  # fmt: skip
        seen.add(token)
        sample = nuscenes_record(nusc, "sample", token, referrer)
        if sample.get("scene_token") != scene.get("token"):
            raise DataError(
                f"leads to sample {token!r} of another scene ({sample.get('scene_token')!r}, not {what}'s)",
                path=table_file(nusc, "sample"), field=referrer, hint=hint,
            )  # fmt: skip
        out.append(sample)
        token = record_field(sample, "next", source=table_file(nusc, "sample"), what=f"sample {token!r}")
        referrer = f"sample {sample['token']!r}: next"
    return out


__all__ = [
    "camera_sample_data",
    "check_dataroot",
    "checked_intrinsics",
    "checked_rigid",
    "image_size",
    "load_nuscenes",
    "load_tables",
    "nuscenes_record",
    "sample_data_field",
    "sample_data_file",
    "scene_location",
    "scene_samples",
    "table_file",
    "world_from_sensor",
]

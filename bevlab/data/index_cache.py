"""A cache of the nuScenes camera-keyframe index, so that ``NuScenesDataModule.setup`` loads the tables once.

Loading v1.0-trainval's tables (2.6 M ``sample_data`` and ``ego_pose`` records, 1.2 M annotations) takes the
devkit tens of seconds and several GB; the data module needs only each scene's camera keyframes
(:class:`~bevlab.data.clip_dataset.FrameRecord`: a token, a path, K and a pose), about 10 MB for all of
trainval. The first ``setup`` builds that index from the tables and stores it in the data home
(``<data home>/index/<key>.pkl``, :mod:`bevlab.data.home`); later ones read it in a fraction of a second.

The key is the dataroot, the version, the camera, the index format and the size and modification time of
every table file, so editing or replacing a table rebuilds the index. A cache that cannot be read or written
is ignored (logged), never an error.
"""

from __future__ import annotations

import hashlib
import logging
import os
import pickle
from dataclasses import dataclass, field
from pathlib import Path

from bevlab.data.clip_dataset import FrameRecord
from bevlab.io import atomic_write

log = logging.getLogger("bevlab.data")

INDEX_FORMAT = 1
"""Bumped whenever :class:`FrameRecord` or the index's content changes."""


@dataclass
class CameraIndex:
    """What ``setup`` needs of the tables, picklable: channels, scene names and the indexed keyframes.

    ``channels`` are the sensors' channels, ``scene_names`` every scene's name and ``scenes`` the camera
    keyframes of the scenes indexed so far (more are added as other splits need them).
    """

    channels: list[str]
    scene_names: list[str]
    scenes: dict[str, list[FrameRecord]] = field(default_factory=dict)


def cache_path(dataroot: Path, version: str, camera: str) -> Path | None:
    """The cache file of an index (``None`` when a table file cannot be stat'ed)."""
    from bevlab.data.home import data_home
    from bevlab.data.labels.nuscenes_tables import TABLE_NAMES

    parts = [str(INDEX_FORMAT), str(Path(dataroot).resolve()), version, camera]
    try:
        for table in TABLE_NAMES:
            st = os.stat(Path(dataroot) / version / f"{table}.json")
            parts.append(f"{table}:{st.st_size}:{st.st_mtime_ns}")
    except OSError:
        return None
    return data_home() / "index" / f"{hashlib.sha256('|'.join(parts).encode()).hexdigest()[:32]}.pkl"


def read_index(path: Path | None) -> CameraIndex | None:
    """The cached index at ``path``, or None when there is none or it does not unpickle (never an error)."""
    if path is None or not path.is_file():
        return None
    try:
        with open(path, "rb") as f:
            index = pickle.load(f)
        return index if isinstance(index, CameraIndex) else None
    except Exception as err:  # noqa: BLE001 - a broken cache is rebuilt, never an error
        log.info("ignoring the unreadable index cache %s (%s)", path, err)
        return None


def write_index(path: Path | None, index: CameraIndex) -> None:
    """Write ``index`` to ``path`` atomically (nothing for None); a failed write is logged, never raised."""
    if path is None:
        return

    def write(tmp: Path) -> None:
        with open(tmp, "wb") as f:
            pickle.dump(index, f, protocol=pickle.HIGHEST_PROTOCOL)

    try:
        atomic_write(path, write)
    except OSError as err:  # a WriteError: the cache is an optimisation, never an error
        log.info("could not write the index cache %s (%s); setup will load the tables again", path, err)


__all__ = ["INDEX_FORMAT", "CameraIndex", "cache_path", "read_index", "write_index"]

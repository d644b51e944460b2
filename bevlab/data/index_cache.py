"""Caches of the frame indexes of nuScenes and Argoverse 2, so that ``setup`` reads the dataset's tables once.

Loading v1.0-trainval's tables (2.6 M ``sample_data`` and ``ego_pose`` records, 1.2 M annotations) takes the
devkit tens of seconds and several GB; the data module needs only each scene's camera keyframes
(:class:`~bevlab.data.clip_dataset.FrameRecord`: a token, a path, K and a pose), about 10 MB for all of
trainval. Argoverse 2's index reads, per log, three feather tables, the ground-height raster and two
folder listings (13-16 s for the 850 train + val logs). The first ``setup`` builds the index and stores it in
the data home (``<data home>/index/<key>.pkl``, :mod:`bevlab.data.home`); later ones read it in a fraction
of a second.

A cache is keyed by what was indexed (the dataroot, the version or split, the camera, the index format) and
the size and modification time (ns) of every input file or folder (:func:`input_stats`; a folder's changes
when a file is added, removed or renamed in it), so a changed input rebuilds what it went into: the whole
nuScenes index (:func:`cache_path`), one Argoverse 2 log (:class:`Av2SplitIndex`). A cache that cannot be read
or written is ignored (logged), never an error.
"""

from __future__ import annotations

import gc
import hashlib
import logging
import os
import pickle
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TypeVar

from bevlab.data.clip_dataset import FrameRecord
from bevlab.io import atomic_write

log = logging.getLogger("bevlab.data")

INDEX_FORMAT = 1
"""Bumped whenever :class:`FrameRecord` or the index's content changes (both datasets' caches)."""

InputStats = tuple[tuple[int, int], ...]
"""``(size, mtime_ns)`` of each input path, in the caller's order."""
T = TypeVar("T")


def input_stats(paths: Iterable[str | os.PathLike]) -> InputStats | None:
    """``(size, mtime_ns)`` of each file or folder in ``paths``; None when one of them cannot be stat'ed.

    Symbolic links are followed (the stats are the target's).
    """
    try:
        return tuple((st.st_size, st.st_mtime_ns) for st in map(os.stat, paths))
    except OSError:
        return None


def cache_file(parts: Sequence[object]) -> Path:
    """The cache file of a key (``<data home>/index/<sha256 of the parts>.pkl``).

    Args:
        parts: what the cached content depends on (formats, paths, options, :func:`input_stats`), as text.
    """
    from bevlab.data.home import data_home

    digest = hashlib.sha256("|".join(map(str, parts)).encode()).hexdigest()[:32]
    return data_home() / "index" / f"{digest}.pkl"


def read_cache(path: Path | None, kind: type[T]) -> T | None:
    """The cached ``kind`` at ``path``; None when there is none or it does not unpickle to one (logged).

    Never an error: a broken cache is rebuilt.
    """
    if path is None or not path.is_file():
        return None
    collecting = gc.isenabled()
    gc.disable()  # unpickling makes ~100 k objects, none of them garbage: the collector's passes took 60 %
    try:
        with open(path, "rb") as f:
            obj = pickle.load(f)
    except Exception as err:  # noqa: BLE001 - a broken cache is rebuilt, never an error
        log.info("ignoring the unreadable index cache %s (%s)", path, err)
        return None
    finally:
        if collecting:
            gc.enable()
    if not isinstance(obj, kind):
        log.info("ignoring the index cache %s: a %s, not a %s", path, type(obj).__name__, kind.__name__)
        return None
    return obj


def write_cache(path: Path | None, obj: object) -> None:
    """Write ``obj`` to ``path`` atomically (nothing for None); a failed write is logged, never raised."""
    if path is None:
        return

    def write(tmp: Path) -> None:
        with open(tmp, "wb") as f:
            pickle.dump(obj, f, protocol=pickle.HIGHEST_PROTOCOL)

    try:
        atomic_write(path, write)
    except OSError as err:  # a WriteError: the cache is an optimisation, never an error
        log.info("could not write the index cache %s (%s); the next setup indexes again", path, err)


# nuScenes: one index of a dataroot's version and camera, keyed by every table file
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
    """The cache file of a nuScenes index (``None`` when a table file cannot be stat'ed)."""
    from bevlab.data.labels.nuscenes_tables import TABLE_NAMES

    stats = input_stats(Path(dataroot) / version / f"{table}.json" for table in TABLE_NAMES)
    if stats is None:
        return None
    tables = [f"{table}:{size}:{mtime}" for table, (size, mtime) in zip(TABLE_NAMES, stats, strict=True)]
    return cache_file([INDEX_FORMAT, Path(dataroot).resolve(), version, camera, *tables])


def read_index(path: Path | None) -> CameraIndex | None:
    """The cached nuScenes index at ``path``, or None (:func:`read_cache`)."""
    return read_cache(path, CameraIndex)


def write_index(path: Path | None, index: CameraIndex) -> None:
    """Write a nuScenes index to ``path`` (:func:`write_cache`)."""
    write_cache(path, index)


# Argoverse 2: one file per split folder, camera and ``every``, an entry per log, each keyed by its inputs
@dataclass
class Av2LogIndex:
    """One log's labelled frames and the :func:`input_stats` of the files and folders they were built from."""

    inputs: InputStats
    frames: list[FrameRecord]


@dataclass
class Av2SplitIndex:
    """The indexed logs of one Argoverse 2 split folder (those indexed so far; more are added as needed)."""

    logs: dict[str, Av2LogIndex] = field(default_factory=dict)


__all__ = [
    "INDEX_FORMAT",
    "Av2LogIndex",
    "Av2SplitIndex",
    "CameraIndex",
    "InputStats",
    "cache_file",
    "cache_path",
    "input_stats",
    "read_cache",
    "read_index",
    "write_cache",
    "write_index",
]

"""The dataset-neutral half of ``bevlab prepare``: the label folder, resumable writes, parallel runs.

A dataset's generator (:mod:`bevlab.data.labels.nuscenes`, :mod:`bevlab.data.labels.argoverse2`) supplies
a function that labels one scene (nuScenes scene, Argoverse 2 log) and returns a :class:`SceneResult`;
this module opens the folder (refusing one made for something else), runs the scenes over forked workers
with a progress bar, and writes the statistics and the manifest at the end. See docs/labels.md.
"""

from __future__ import annotations

import logging
import multiprocessing as mp
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from bevlab.data.labels.io import try_read_label, write_label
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
from bevlab.data.labels.render import CameraLabels
from bevlab.data.protocol import LabelLayout
from bevlab.data.records import file_key
from bevlab.errors import ConfigError
from bevlab.geometry.grid import BEVGrid
from bevlab.io import remove_stale_temp_files

log = logging.getLogger("bevlab.prepare")


@dataclass
class SceneResult:
    """What labelling one scene (or log) did: statistics per camera, files written and kept, label keys."""

    scene: str
    stats: dict[str, SceneStats]
    written: int = 0
    kept: int = 0
    tokens: list[str] = field(default_factory=list)
    skipped: int = 0
    """Frames left out (Argoverse 2: LiDAR sweeps without a synchronised image)."""


@dataclass
class PrepareReport:
    """What one ``bevlab prepare`` run did (the CLI prints it)."""

    out: Path
    """The label folder."""
    scenes: int
    """Scenes (logs) labelled by this run."""
    samples: int
    """Camera frames labelled (written or kept)."""
    written: int
    """Frames whose label files were rendered and written."""
    kept: int
    """Frames whose valid label files were kept."""
    seconds: float
    """Wall time of the run."""
    tokens: list[str]
    """The label keys of the frames, by scene."""
    check_files: list[Path] = field(default_factory=list)
    """The ``--check`` renders."""
    skipped: int = 0
    """Frames left out (Argoverse 2: LiDAR sweeps without a synchronised image)."""


def label_paths(out: str | Path, key: str) -> tuple[Path, Path]:
    """The PON file and the bevlab file of label ``key`` in folder ``out``.

    Raises:
        DataError: a key from the dataset that would leave the folder (``../x``, absolute, NUL).
    """
    out = Path(out)
    file_key(key, source=out, field="label key (a token of the dataset)")
    return out / PON_DIR / f"{key}.png", out / BEVLAB_DIR / f"{key}.png"


_MADE_DIRS: set[Path] = set()
"""Folders this process made or found (label keys with a folder part, Argoverse 2, share them)."""


def write_or_keep(
    out: str | Path,
    key: str,
    grid: BEVGrid,
    overwrite: bool,
    render: Callable[[], CameraLabels],
    result: SceneResult,
    camera: str,
    layout: LabelLayout,
) -> None:
    """Keep both label files of ``key``, or render and write them; count the frame into ``result``.

    The files are kept when they decode to labels of the grid's size (unless ``overwrite``); otherwise
    ``render()`` makes them and they are written atomically.
    """
    paths = label_paths(out, key)
    labels = None if overwrite else [try_read_label(p, grid.shape) for p in paths]
    if labels is None or any(lab is None for lab in labels):
        rendered = render()
        labels = [rendered.pon_file(), rendered.bevlab_file()]
        for path, label in zip(paths, labels, strict=True):
            if path.parent not in _MADE_DIRS:  # one mkdir per folder, not per file
                path.parent.mkdir(parents=True, exist_ok=True)
                _MADE_DIRS.add(path.parent)
            write_label(path, label)
        result.written += 1
    else:
        result.kept += 1
    result.stats.setdefault(camera, SceneStats()).add(sample_stats(*labels, layout))
    result.tokens.append(key)


def open_label_folder(out: Path, manifest: Manifest) -> Manifest:
    """Create or reuse ``out``; refuse a folder whose labels were made for another dataset version or grid."""
    if out.exists() and not out.is_dir():
        raise ConfigError("exists and is not a folder", path=out, field="out")
    existing = read_manifest(out) if out.is_dir() else None
    if (
        existing is None
        and out.is_dir()
        and any((out / d).is_dir() and any((out / d).iterdir()) for d in (PON_DIR, BEVLAB_DIR))
    ):
        raise ConfigError(
            "holds label files but no manifest.json: not a bevlab label folder",
            path=out,
            field="out",
            hint="choose another folder",
        )
    if existing is not None:
        problem = manifest.mismatch(existing)
        if problem:
            raise ConfigError(
                f"holds labels of another kind ({problem}); refusing to mix them",
                path=out,
                field="out",
                hint="choose another folder or delete that one",
            )
        manifest.cameras = sorted(set(existing.cameras) | set(manifest.cameras))
        manifest.scenes = sorted(set(existing.scenes))
    for d in (PON_DIR, BEVLAB_DIR):
        (out / d).mkdir(parents=True, exist_ok=True)
        removed = remove_stale_temp_files(out / d)
        if removed:
            log.info("removed %d temp files an interrupted run left in %s", removed, out / d)
    return manifest


def _in_worker(args: tuple[Callable[[str, Any], SceneResult], str, Any]) -> SceneResult:
    fn, name, job = args
    return fn(name, job)


def _init_worker() -> None:
    # a forked child must not enter the OpenMP thread team its parent started (it would hang); the work is
    # parallel over processes anyway. Label generation itself does not use torch: only a caller's matters.
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_num_threads(1)


def run_scenes(
    process: Callable[[str, Any], SceneResult],
    names: Sequence[str],
    job: Any,
    workers: int,
    progress: bool,
    description: str,
    unit: str = "scenes",
) -> list[SceneResult]:
    """``process(name, job)`` for every scene, over ``workers`` forked processes, with a progress bar.

    ``process`` must be a module-level function and ``job`` picklable; the results are sorted by scene.
    torch, when the caller imported it, runs single-threaded meanwhile: extra threads only contend (100x
    slower on a loaded machine). Label generation itself is numpy only.
    """
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    columns = (
        TextColumn("[bold]labels[/bold] {task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn(unit),
        TimeRemainingColumn(),
    )
    results: list[SceneResult] = []
    torch = sys.modules.get("torch")
    threads = torch.get_num_threads() if torch is not None else 0
    if torch is not None:
        torch.set_num_threads(1)
    try:
        with Progress(*columns, disable=not progress, transient=False) as bar:
            task = bar.add_task(description, total=len(names))
            if workers == 1 or len(names) == 1:
                for name in names:
                    results.append(process(name, job))
                    bar.advance(task)
            else:
                method = "fork" if "fork" in mp.get_all_start_methods() else None
                with mp.get_context(method).Pool(min(workers, len(names)), initializer=_init_worker) as pool:
                    for r in pool.imap_unordered(_in_worker, [(process, n, job) for n in names]):
                        results.append(r)
                        bar.advance(task)
    finally:
        if torch is not None:
            torch.set_num_threads(threads)
    return sorted(results, key=lambda r: r.scene)


def finish_label_folder(out: Path, manifest: Manifest, names: Sequence[str], results: Sequence[SceneResult]):
    """Merge the run's statistics into ``stats.json``, then write the manifest with its counts, complete."""
    stats = read_stats(out)
    for r in results:
        stats.setdefault(r.scene, {}).update(r.stats)
    write_stats(out, stats)
    manifest.scenes = sorted(set(manifest.scenes) | set(names))
    manifest.counts = {
        "scenes": len(manifest.scenes),
        "camera_keyframes": sum(s.samples for cams in stats.values() for s in cams.values()),
        "pon_files": sum(1 for _ in (out / PON_DIR).rglob("*.png")),
        "bevlab_files": sum(1 for _ in (out / BEVLAB_DIR).rglob("*.png")),
    }
    manifest.complete = True
    manifest.write(out)


def finish_prepare(
    out: Path, manifest: Manifest, names: Sequence[str], results: Sequence[SceneResult], start: float
) -> PrepareReport:
    """The end of a ``bevlab prepare`` run: finish the folder (:func:`finish_label_folder`) and report it.

    Args:
        out: the label folder.
        manifest: its manifest (marked complete and written here).
        names: the scenes (logs) of this run.
        results: what labelling each of them did.
        start: :func:`time.perf_counter` when the run began (the report's ``seconds`` count from it).

    Returns:
        The run's counts over ``results`` (``check_files`` empty: the caller renders them).
    """
    finish_label_folder(out, manifest, names, results)
    tokens = [t for r in results for t in r.tokens]
    return PrepareReport(
        out,
        len(names),
        len(tokens),
        sum(r.written for r in results),
        sum(r.kept for r in results),
        time.perf_counter() - start,
        tokens,
        skipped=sum(r.skipped for r in results),
    )


def check_options(workers: int, check: int) -> None:
    if workers < 1:
        raise ConfigError(f"must be >= 1, got {workers}", field="workers")
    if check < 0:
        raise ConfigError(f"must be >= 0, got {check}", field="check")


def read_camera_labels(
    folder: str | Path, key: str, grid: BEVGrid = BEVGrid()
) -> tuple[np.ndarray, np.ndarray]:
    """Both label files of one camera frame of a bevlab label folder (``pon``, ``bevlab``)."""
    from bevlab.data.labels.io import read_label

    pon, bevlab = label_paths(folder, key)
    return read_label(pon, grid.shape), read_label(bevlab, grid.shape)


__all__ = [
    "PrepareReport",
    "SceneResult",
    "finish_label_folder",
    "finish_prepare",
    "label_paths",
    "open_label_folder",
    "read_camera_labels",
    "run_scenes",
    "write_or_keep",
]

"""The label folder's manifest and class statistics.

A label folder written by ``bevlab prepare`` holds::

    manifest.json   what made it: generator version, dataset and version, grid, file formats, cameras, scenes,
                    counts; ``complete`` is false while a run is under way (or was interrupted)
    stats.json      per scene and camera: labelled cells and positive cells per class (focal-loss alpha)
    pon/<key>.png       PON's classes + ignore (bit-compatible with PON's generator)
    bevlab/<key>.png    bevlab's static file (static classes, FOV, occluded, unmapped)
    check/*.png         renders made by ``--check K``

``<key>`` is the camera sample_data token (nuScenes) or ``<log_id>/<camera>/<image timestamp ns>``
(Argoverse 2); :class:`~bevlab.data.protocol.LabelLayout` gives each dataset's classes.

A folder made by PON's own generator is just ``<token>.png`` files (no manifest).
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from bevlab.data.protocol import (
    BIT_FOV,
    BIT_OCCLUDED,
    BIT_UNMAPPED,
    NUSCENES_LAYOUT,
    OCCLUSION,
    LabelLayout,
)
from bevlab.geometry import BEVGrid
from bevlab.io import atomic_write_json

MANIFEST = "manifest.json"
STATS = "stats.json"
PON_DIR = "pon"
BEVLAB_DIR = "bevlab"
CHECK_DIR = "check"

GENERATOR_VERSION = 1
"""Bumped whenever label content changes for the same inputs; folders of another version are refused."""


def file_formats(layout: LabelLayout = NUSCENES_LAYOUT) -> dict[str, Any]:
    """The bit layouts of both label files, as recorded in the manifest."""
    return {
        PON_DIR: {"classes": list(layout.pon_classes), "ignore_bit": layout.pon_ignore_bit},
        BEVLAB_DIR: {
            "classes": list(layout.static_classes),
            "fov_bit": BIT_FOV,
            "occluded_bit": BIT_OCCLUDED,
            "unmapped_bit": BIT_UNMAPPED,
        },
    }


@dataclass
class Manifest:
    """What made a label folder (its ``manifest.json``, see the module doc)."""

    dataset: str
    """``nuscenes`` or ``argoverse2``."""
    dataset_version: str
    """nuScenes table folder (``v1.0-trainval``, ...) or Argoverse 2 split (``train``, ``val``, ``test``)."""
    grid: BEVGrid
    generator_version: int = GENERATOR_VERSION
    formats: dict[str, Any] = field(default_factory=file_formats)
    """The bit layouts of both label files (:func:`file_formats`)."""
    cameras: list[str] = field(default_factory=list)
    scenes: list[str] = field(default_factory=list)
    """Scene names (nuScenes) or log ids (Argoverse 2) labelled so far."""
    counts: dict[str, int] = field(default_factory=dict)
    """Scenes, camera keyframes and files of each kind, written when a run finishes."""
    complete: bool = False
    """False while a run is under way or after one was interrupted."""
    bevlab_version: str = ""
    options: dict[str, Any] = field(default_factory=dict)
    """Generator options that change which frames are labelled (Argoverse 2: ``every``); must match."""

    def to_dict(self) -> dict[str, Any]:
        """The JSON content of ``manifest.json`` (lists sorted)."""
        return {
            "generator": "bevlab prepare",
            "generator_version": self.generator_version,
            "bevlab_version": self.bevlab_version,
            "dataset": self.dataset,
            "dataset_version": self.dataset_version,
            "grid": self.grid.to_dict(),
            "formats": self.formats,
            "cameras": sorted(self.cameras),
            "scenes": sorted(self.scenes),
            "counts": dict(self.counts),
            "complete": self.complete,
            "options": dict(self.options),
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], source: str = "manifest") -> Manifest:
        """The manifest of :meth:`to_dict`'s content.

        Raises:
            DataError: a field is missing or of the wrong type (the error names ``source``).
        """
        try:
            return cls(
                dataset=d["dataset"],
                dataset_version=d["dataset_version"],
                grid=BEVGrid(**d["grid"]),
                generator_version=int(d["generator_version"]),
                formats=d["formats"],
                cameras=list(d.get("cameras", [])),
                scenes=list(d.get("scenes", [])),
                counts=dict(d.get("counts", {})),
                complete=bool(d.get("complete", False)),
                bevlab_version=str(d.get("bevlab_version", "")),
                options=dict(d.get("options", {})),
            )
        except (KeyError, TypeError, ValueError, AttributeError) as err:
            from bevlab.errors import DataError

            raise DataError(
                f"is not a bevlab label manifest ({type(err).__name__}: {err})", path=source,
                hint="rerun the 'bevlab prepare' command that made this folder, into a new folder",
            ) from None  # fmt: skip

    def write(self, folder: str | Path) -> None:
        """Write ``<folder>/manifest.json`` atomically."""
        atomic_write_json(Path(folder) / MANIFEST, self.to_dict())

    def mismatch(self, other: Manifest) -> str | None:
        """A sentence naming the first field that makes the two label sets incompatible, else ``None``."""
        for name in ("dataset", "dataset_version", "generator_version"):
            if getattr(self, name) != getattr(other, name):
                return f"{name} is {getattr(other, name)!r} there, {getattr(self, name)!r} here"
        if self.grid != other.grid:
            return f"the grid is {other.grid} there, {self.grid} here"
        if self.formats != other.formats:
            return "the label file formats differ"
        if self.options != other.options:
            return f"the options are {other.options} there, {self.options} here"
        return None


def read_manifest(folder: str | Path) -> Manifest | None:
    """The manifest of a bevlab label folder, ``None`` when there is none."""
    path = Path(folder) / MANIFEST
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        from bevlab.errors import DataError

        hint = "rerun the 'bevlab prepare' command that made this folder"
        raise DataError(f"is not valid JSON ({err})", path=path, hint=hint) from None
    if not isinstance(data, dict):
        data = {}
    return Manifest.from_dict(data, source=str(path))


# statistics
@dataclass
class ClassCounts:
    """Positive cells per class and the number of cells they were counted on (one scene, one camera)."""

    cells: int = 0
    positive: dict[str, int] = field(default_factory=dict)

    def add(self, other: ClassCounts) -> None:
        """Add ``other``'s counts into these."""
        self.cells += other.cells
        for k, v in other.positive.items():
            self.positive[k] = self.positive.get(k, 0) + v

    def to_dict(self) -> dict[str, Any]:
        """``{"cells": N, "positive": {class: N}}`` (classes sorted), as in ``stats.json``."""
        return {"cells": self.cells, "positive": dict(sorted(self.positive.items()))}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> ClassCounts:
        """The counts of :meth:`to_dict`'s content (``KeyError``, ``ValueError`` when malformed)."""
        return cls(int(d["cells"]), {k: int(v) for k, v in d["positive"].items()})


@dataclass
class SceneStats:
    """Counts of one scene and camera for both label files.

    The PON file's classes on non-ignored cells; bevlab's static classes on visible cells (FOV, not occluded,
    not unmapped) and occlusion on FOV cells.
    """

    samples: int = 0
    pon: ClassCounts = field(default_factory=ClassCounts)
    static_visible: ClassCounts = field(default_factory=ClassCounts)
    occlusion_fov: ClassCounts = field(default_factory=ClassCounts)

    def add(self, other: SceneStats) -> None:
        """Add ``other``'s samples and counts into these."""
        self.samples += other.samples
        self.pon.add(other.pon)
        self.static_visible.add(other.static_visible)
        self.occlusion_fov.add(other.occlusion_fov)

    def to_dict(self) -> dict[str, Any]:
        """The JSON content of one scene and camera in ``stats.json``."""
        return {
            "samples": self.samples,
            "pon": self.pon.to_dict(),
            "static_visible": self.static_visible.to_dict(),
            "occlusion_fov": self.occlusion_fov.to_dict(),
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> SceneStats:
        """The statistics of :meth:`to_dict`'s content (``KeyError``, ``ValueError`` when malformed)."""
        return cls(
            int(d["samples"]),
            ClassCounts.from_dict(d["pon"]),
            ClassCounts.from_dict(d["static_visible"]),
            ClassCounts.from_dict(d["occlusion_fov"]),
        )

    def frequencies(self, layout: LabelLayout = NUSCENES_LAYOUT) -> dict[str, float]:
        """Positive fraction per class of ``layout`` and ``occlusion`` (0 where no cell was counted).

        Static classes on visible cells (bevlab file), objects on PON's non-ignored cells, ``occlusion`` on
        FOV cells.
        """
        out: dict[str, float] = {}
        for name in layout.object_classes:
            out[name] = self.pon.positive.get(name, 0) / max(self.pon.cells, 1)
        for name in layout.static_classes:
            out[name] = self.static_visible.positive.get(name, 0) / max(self.static_visible.cells, 1)
        out[OCCLUSION] = self.occlusion_fov.positive.get(OCCLUSION, 0) / max(self.occlusion_fov.cells, 1)
        return out


MAX_CELLS_PER_SAMPLE = 10**7
"""More labelled cells per keyframe than this in ``stats.json`` is corrupt (bevlab's grid has 39 200)."""


def read_stats(folder: str | Path) -> dict[str, dict[str, SceneStats]]:
    """``stats.json`` as ``{scene: {camera: SceneStats}}`` (empty when there is none).

    Its counts set the focal loss' alpha, so they are checked: a file that is not JSON or not of this layout,
    a count that is not a whole number >= 0, more positive cells than cells, or more cells than
    ``MAX_CELLS_PER_SAMPLE`` per keyframe is a :class:`~bevlab.errors.DataError` naming the file and field.
    """
    from bevlab.errors import DataError

    path = Path(folder) / STATS
    if not path.is_file():
        return {}
    hint = "rerun the 'bevlab prepare' command that made this label folder with --overwrite (or restore it)"
    try:
        data = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise DataError(f"is not valid JSON ({err})", path=path, hint=hint) from None
    scenes = data.get("scenes") if isinstance(data, dict) else None
    if not isinstance(scenes, dict):
        raise DataError("must be an object with 'scenes': {scene: {camera: counts}}", path=path, hint=hint)
    out: dict[str, dict[str, SceneStats]] = {}
    for scene, cams in scenes.items():
        if not isinstance(cams, dict):
            raise DataError("must map cameras to counts", path=path, field=f"scenes.{scene}", hint=hint)
        out[scene] = {}
        for cam, counts in cams.items():
            where = f"scenes.{scene}.{cam}"
            _check_counts(counts, path, where, hint)
            out[scene][cam] = SceneStats.from_dict(counts)
    return out


def _check_counts(counts: Any, path: Path, where: str, hint: str) -> None:
    from bevlab.errors import DataError

    def whole(value: Any, field: str) -> int:
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            raise DataError(f"must be a whole number >= 0, got {value!r}", path=path, field=field, hint=hint)
        return value

    if not isinstance(counts, dict):
        raise DataError(f"must be an object of counts, got {counts!r}", path=path, field=where, hint=hint)
    for key in ("samples", "pon", "static_visible", "occlusion_fov"):
        if key not in counts:
            raise DataError("is missing", path=path, field=f"{where}.{key}", hint=hint)
    samples = whole(counts["samples"], f"{where}.samples")
    for part in ("pon", "static_visible", "occlusion_fov"):
        block, field = counts[part], f"{where}.{part}"
        if not isinstance(block, dict) or not isinstance(block.get("positive"), dict) or "cells" not in block:
            raise DataError("must be {cells: N, positive: {class: N}}", path=path, field=field, hint=hint)
        cells = whole(block["cells"], f"{field}.cells")
        if cells > samples * MAX_CELLS_PER_SAMPLE:
            raise DataError(f"{cells} cells for {samples} keyframes is impossible", path=path,
                            field=f"{field}.cells", hint=hint)  # fmt: skip
        for name, value in block["positive"].items():
            if whole(value, f"{field}.positive.{name}") > cells:
                raise DataError(f"{value} positive cells of {cells} cells is impossible", path=path,
                                field=f"{field}.positive.{name}", hint=hint)  # fmt: skip


def write_stats(folder: str | Path, stats: Mapping[str, Mapping[str, SceneStats]]) -> None:
    """Write ``<folder>/stats.json`` atomically from the statistics per scene and camera."""
    atomic_write_json(
        Path(folder) / STATS,
        {
            "scenes": {
                scene: {cam: s.to_dict() for cam, s in sorted(cams.items())}
                for scene, cams in sorted(stats.items())
            },
        },
    )


def total_stats(
    stats: Mapping[str, Mapping[str, SceneStats]], scenes: Iterable[str], camera: str
) -> SceneStats:
    """Sum of the statistics of ``scenes`` for ``camera`` (scenes without statistics are skipped)."""
    total = SceneStats()
    for scene in scenes:
        s = stats.get(scene, {}).get(camera)
        if s is not None:
            total.add(s)
    return total


def sample_stats(pon: np.ndarray, bevlab: np.ndarray, layout: LabelLayout = NUSCENES_LAYOUT) -> SceneStats:
    """Class counts of one keyframe's two label files (see :class:`SceneStats`).

    Counted bit by bit on the values of the cells each count is over, not on a histogram of the values (PON's
    15 bits would take 32768 bins).
    """
    assert BIT_OCCLUDED == BIT_FOV + 1 and BIT_UNMAPPED == BIT_FOV + 2
    pon = np.asarray(pon, dtype=np.uint16).ravel()
    valid = pon[(pon >> layout.pon_ignore_bit) & 1 == 0]  # the values of the PON file's non-ignored cells
    bevlab = np.asarray(bevlab, dtype=np.uint16).ravel()
    flags = (bevlab >> BIT_FOV) & 0b111  # bit 0 FOV, 1 occluded, 2 unmapped
    visible = bevlab[flags == 0b001]  # in the FOV, neither occluded nor unmapped
    occluded = int(np.count_nonzero(flags == 0b011))  # in the FOV and occluded, not unmapped
    pon_counts = {name: _bit_count(valid, k) for k, name in enumerate(layout.pon_classes)}
    static_counts = {name: _bit_count(visible, k) for k, name in enumerate(layout.static_classes)}
    return SceneStats(
        samples=1,
        pon=ClassCounts(len(valid), pon_counts),
        static_visible=ClassCounts(len(visible), static_counts),
        occlusion_fov=ClassCounts(len(visible) + occluded, {OCCLUSION: occluded}),
    )


def _bit_count(values: np.ndarray, bit: int) -> int:
    """How many of the uint16 ``values`` have ``bit`` set."""
    return int(np.count_nonzero(values & np.uint16(1 << bit)))

"""Reading label folders into the channels of a class setting: bevlab's (``bevlab prepare``) or PON's."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from bevlab.data.labels.io import read_label
from bevlab.data.labels.manifest import BEVLAB_DIR, MANIFEST, PON_DIR
from bevlab.data.labels.visibility import horizontal_fov_mask
from bevlab.data.protocol import (
    BIT_FOV,
    BIT_OCCLUDED,
    BIT_UNMAPPED,
    NUSCENES_LAYOUT,
    OCCLUSION,
    LabelLayout,
    decode_bits,
)
from bevlab.data.records import file_key
from bevlab.errors import ConfigError, DataError
from bevlab.geometry import BEVGrid


def check_label_classes(
    fmt: str,
    static: Sequence[str],
    objects: Sequence[str],
    occlusion: bool,
    layout: LabelLayout = NUSCENES_LAYOUT,
    folder: str | Path = "(pon)",
) -> None:
    """Raise a :class:`ConfigError` when label folders of format ``fmt`` (``bevlab``, ``pon``) lack a class.

    PON-generated folders hold neither bevlab's extra static classes nor occlusion; every class must be one of
    the ``layout``'s dataset.
    """
    if fmt == "pon":
        missing = [c for c in static if c not in layout.pon_static_classes] + (
            [OCCLUSION] if occlusion else []
        )
        if missing:
            raise ConfigError(
                f"classes {missing} are not in PON-generated label folders ({folder}); "
                f"use classes=static_object or labels made by 'bevlab prepare nuscenes'"
            )
    unknown = [c for c in static if c not in layout.static_classes] + [
        c for c in objects if c not in layout.object_classes
    ]
    if unknown:
        raise ConfigError(
            f"classes {unknown} are not {layout.dataset} classes (static: "
            f"{', '.join(layout.static_classes)}; objects: {', '.join(layout.object_classes)})"
        )


class LabelReader:
    """Decodes the label files of one keyframe into the channels of a class setting.

    ``bevlab`` folders: static classes and masks from ``bevlab/``, objects from ``pon/``; occlusion target =
    FOV & occluded; ``visible`` = FOV & not occluded; ``valid`` = not under an unmapped box.
    ``pon`` folders (PON's generator: ``<token>.png`` with 14 classes + ignore): ``fov`` is PON's horizontal
    FOV rule, ``visible`` = FOV & not ignored, ``valid`` everywhere (PON's ignore bit merges occlusion and
    unmapped boxes, so the FOV setting cannot separate them).
    ``layout`` gives the dataset's classes and bits (default nuScenes).
    """

    def __init__(
        self,
        folder: str | Path,
        fmt: str,
        static: Sequence[str],
        objects: Sequence[str],
        occlusion: bool,
        grid: BEVGrid,
        layout: LabelLayout = NUSCENES_LAYOUT,
    ) -> None:
        """Read the labels of ``folder`` as the channels of a class setting.

        Args:
            folder: the label folder.
            fmt: ``bevlab`` (``bevlab prepare``) or ``pon`` (PON's generator).
            static: the static classes, in channel order.
            objects: the object classes, after them.
            occlusion: whether an ``occlusion`` channel comes last.
            grid: the labels' BEV grid.
            layout: the dataset's classes and bits.

        Raises:
            ConfigError: a class the folder's format does not hold, or not of ``layout``'s dataset.
        """
        check_label_classes(fmt, static, objects, occlusion, layout, folder)
        self.folder, self.fmt, self.grid, self.layout = Path(folder), fmt, grid, layout
        self.static, self.objects, self.occlusion = tuple(static), tuple(objects), occlusion

    def read(
        self, token: str, intrinsics: np.ndarray | None = None, image_width: int | None = None
    ) -> dict[str, np.ndarray]:
        """``labels`` ``(K, gh, gw)`` and ``fov``, ``visible``, ``valid`` ``(gh, gw)``, all bool.

        ``intrinsics`` and ``image_width`` (of the stored image) are needed for PON folders (their FOV).
        """
        shape = self.grid.shape
        pon_classes, ignore_bit = self.layout.pon_classes, self.layout.pon_ignore_bit
        if self.fmt == "pon":
            bits = decode_bits(read_label(self.folder / f"{token}.png", shape), ignore_bit + 1)
            chans = [bits[pon_classes.index(c)] for c in (*self.static, *self.objects)]
            fov = horizontal_fov_mask(intrinsics, image_width, self.grid)
            return {
                "labels": np.stack(chans),
                "fov": fov,
                "visible": fov & ~bits[ignore_bit],
                "valid": np.ones(shape, dtype=bool),
            }
        bits = decode_bits(read_label(self.folder / BEVLAB_DIR / f"{token}.png", shape), BIT_UNMAPPED + 1)
        chans = [bits[self.layout.static_classes.index(c)] for c in self.static]
        if self.objects:
            pon = decode_bits(read_label(self.folder / PON_DIR / f"{token}.png", shape), ignore_bit)
            chans += [pon[pon_classes.index(c)] for c in self.objects]
        fov, occluded = bits[BIT_FOV], bits[BIT_OCCLUDED]
        if self.occlusion:
            chans.append(occluded & fov)
        return {
            "labels": np.stack(chans),
            "fov": fov,
            "visible": fov & ~occluded,
            "valid": ~bits[BIT_UNMAPPED],
        }

    def path(self, token: str) -> Path:
        """The file that holds the static labels and masks of label key ``token``.

        Raises:
            DataError: ``token`` cannot name a file inside the folder (``../x``, absolute, NUL).
        """
        file_key(token, source=self.folder, field="label key (a token of the dataset)")
        return self.folder / (f"{token}.png" if self.fmt == "pon" else f"{BEVLAB_DIR}/{token}.png")


def detect_label_format(folder: Path) -> str:
    """``bevlab`` (a manifest) or ``pon`` (PON's flat ``<token>.png`` folder)."""
    if (folder / MANIFEST).is_file():
        return "bevlab"
    if folder.is_dir() and next(folder.glob("*.png"), None) is not None:
        return "pon"
    raise DataError(
        f"labels {folder}: neither a bevlab label folder (no {MANIFEST}) nor a PON label folder "
        f"(no <token>.png files)"
    )

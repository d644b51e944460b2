"""The label protocol: class lists, bit packing and the on-disk label files (docs/protocol.md, "Labels").

Two uint16 PNG files per camera frame, laid out by the dataset's :class:`LabelLayout`:

- ``pon/``: PON's format, bit-compatible with labels PON's own generator wrote: bit ``k`` is
  ``layout.pon_classes[k]``, bit ``layout.pon_ignore_bit`` = ignore (outside the camera's horizontal FOV,
  LiDAR-occluded, or under a box of an unmapped category). nuScenes: ``PON_NUSCENES_CLASSES`` (4 static + 10
  object classes), ignore bit 14; Argoverse 2: drivable_area + PON's 7 Argoverse object classes, ignore bit 8.
- ``bevlab/``: bevlab's static file: bits 0.. ``layout.static_classes`` (nuScenes: the six ``STATIC_CLASSES``;
  Argoverse 2: ``ARGOVERSE_STATIC_CLASSES``, bits 3-5 zero), bit 6 ``BIT_FOV`` (inside the camera FOV), bit 7
  ``BIT_OCCLUDED`` (inside the FOV and LiDAR-occluded), bit 8 ``BIT_UNMAPPED`` (under a box of an unmapped
  category).

Files are named ``<camera sample_data token>.png`` (nuScenes) and ``<log_id>/<camera>/<image timestamp
ns>.png`` (Argoverse 2). Arrays are ``(rows, cols)`` of the BEV grid (docs/protocol.md; row 0 nearest).
Classes overlap freely (multi-label).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

PON_NUSCENES_CLASSES: tuple[str, ...] = (
    "drivable_area", "ped_crossing", "walkway", "carpark",
    "car", "truck", "bus", "trailer", "construction_vehicle",
    "pedestrian", "motorcycle", "bicycle", "traffic_cone", "barrier",
)
PON_IGNORE_BIT = 14

STATIC_CLASSES: tuple[str, ...] = (
    "drivable_area", "ped_crossing", "walkway", "carpark", "road_segment", "lane",
)
"""The static-only setting's six classes (paper Tab. 1 and the main ablation)."""
PON_STATIC_CLASSES: tuple[str, ...] = PON_NUSCENES_CLASSES[:4]
"""The four static classes shared with PON (the 4-Mean)."""
OBJECT_CLASSES: tuple[str, ...] = PON_NUSCENES_CLASSES[4:]
"""nuScenes detection classes, in PON's order."""
OCCLUSION = "occlusion"
"""Name of the predicted occlusion map (target: inside the FOV and LiDAR-occluded)."""

# nuScenes map-expansion layer of each static class
NUSCENES_MAP_LAYERS: dict[str, str] = {
    "drivable_area": "drivable_area",
    "ped_crossing": "ped_crossing",
    "walkway": "walkway",
    "carpark": "carpark_area",
    "road_segment": "road_segment",
    "lane": "lane",
}

BIT_FOV = 6
BIT_OCCLUDED = 7
BIT_UNMAPPED = 8

ARGOVERSE_OBJECT_CLASSES: tuple[str, ...] = (
    "vehicle", "pedestrian", "large_vehicle", "bicycle", "bus", "trailer", "motorcycle",
)
"""PON's Argoverse object classes, in PON's order."""
ARGOVERSE_STATIC_CLASSES: tuple[str, ...] = ("drivable_area", "ped_crossing", "lane")
"""drivable_area is PON's; ped_crossing and lane are av2 extras that no published method reports."""
PON_ARGOVERSE_CLASSES: tuple[str, ...] = ("drivable_area", *ARGOVERSE_OBJECT_CLASSES)
"""PON's Argoverse label file: bit 0 drivable_area, bits 1-7 the objects, bit 8 ignore."""

# Argoverse 2 vector-map element of each static class
ARGOVERSE_MAP_LAYERS: dict[str, str] = {
    "drivable_area": "vector_drivable_areas",
    "ped_crossing": "vector_pedestrian_crossings",
    "lane": "vector_lane_segments",
}

ARGOVERSE2_CATEGORY_CLASSES: dict[str, str] = {
    "REGULAR_VEHICLE": "vehicle",
    "PEDESTRIAN": "pedestrian",
    "OFFICIAL_SIGNALER": "pedestrian",
    "LARGE_VEHICLE": "large_vehicle",
    "BOX_TRUCK": "large_vehicle",
    "TRUCK": "large_vehicle",
    "TRUCK_CAB": "large_vehicle",
    "BICYCLE": "bicycle",
    "BICYCLIST": "bicycle",
    "BUS": "bus",
    "SCHOOL_BUS": "bus",
    "ARTICULATED_BUS": "bus",
    "VEHICULAR_TRAILER": "trailer",
    "MOTORCYCLE": "motorcycle",
    "MOTORCYCLIST": "motorcycle",
}
"""Argoverse 2 sensor-dataset categories -> PON's Argoverse classes (``ARGOVERSE_OBJECT_CLASSES``).

PON mapped Argoverse 1 (VEHICLE and EMERGENCY_VEHICLE -> vehicle, BICYCLIST -> bicycle, MOTORCYCLIST and MOPED
-> motorcycle; ON_ROAD_OBSTACLE, OTHER_MOVER, STROLLER, ANIMAL -> ignore). Argoverse 2 splits AV1's classes
further; each AV2 category goes to the AV1 class it was part of. Every category not listed (ANIMAL,
BOLLARD, CONSTRUCTION_BARREL, CONSTRUCTION_CONE, DOG, MESSAGE_BOARD_TRAILER, MOBILE_PEDESTRIAN_CROSSING_SIGN,
RAILED_VEHICLE, SIGN, STOP_SIGN, STROLLER, TRAFFIC_LIGHT_TRAILER, WHEELCHAIR, WHEELED_DEVICE, WHEELED_RIDER,
and any future one) is unmapped: the ignore bit. See docs/labels.md."""


def argoverse2_class(category: str) -> str | None:
    """PON's Argoverse class of an Argoverse 2 category, ``None`` for an unmapped one (the ignore bit)."""
    return ARGOVERSE2_CATEGORY_CLASSES.get(category)


@dataclass(frozen=True)
class LabelLayout:
    """The classes of a dataset's two label files (see the module docstring for the bit layout)."""

    dataset: str
    pon_classes: tuple[str, ...]
    """Bits ``0 .. n-1`` of the PON file; bit ``n`` is its ignore bit."""
    static_classes: tuple[str, ...]
    """Bits ``0 .. m-1`` (``m <= BIT_FOV``) of the bevlab static file."""

    def __post_init__(self) -> None:
        """Check that the classes fit the bit layout.

        Raises:
            ValueError: more static classes than ``BIT_FOV`` or more than 15 PON classes.
        """
        if len(self.static_classes) > BIT_FOV or len(self.pon_classes) > 15:
            raise ValueError(f"LabelLayout {self.dataset}: too many classes for the bit layout")

    @property
    def pon_ignore_bit(self) -> int:
        """The PON file's ignore bit: the bit after its classes'."""
        return len(self.pon_classes)

    @property
    def object_classes(self) -> tuple[str, ...]:
        """The PON file's object classes, in its order."""
        return tuple(c for c in self.pon_classes if c not in self.static_classes)

    @property
    def pon_static_classes(self) -> tuple[str, ...]:
        """The static classes the PON file holds too (PON's static classes)."""
        return tuple(c for c in self.pon_classes if c in self.static_classes)


NUSCENES_CAMERAS: tuple[str, ...] = (
    "CAM_FRONT",
    "CAM_FRONT_LEFT",
    "CAM_FRONT_RIGHT",
    "CAM_BACK_LEFT",
    "CAM_BACK_RIGHT",
    "CAM_BACK",
)
"""nuScenes' camera channels (the cameras ``bevlab prepare nuscenes`` labels)."""
ARGOVERSE2_CAMERAS: tuple[str, ...] = (
    "ring_front_center",
    "ring_front_left",
    "ring_front_right",
    "ring_side_left",
    "ring_side_right",
    "ring_rear_left",
    "ring_rear_right",
    "stereo_front_left",
    "stereo_front_right",
)
"""Argoverse 2 Sensor Dataset cameras."""
ARGOVERSE2_SPLITS: tuple[str, ...] = ("train", "val", "test")
ARGOVERSE2_LABEL_EVERY = 5
"""Argoverse 2 frames are labelled every 5th LiDAR sweep by default: 2 Hz, nuScenes' keyframe rate, so clip
gaps in frames mean the same time."""

NUSCENES_LAYOUT = LabelLayout("nuscenes", PON_NUSCENES_CLASSES, STATIC_CLASSES)
ARGOVERSE2_LAYOUT = LabelLayout("argoverse2", PON_ARGOVERSE_CLASSES, ARGOVERSE_STATIC_CLASSES)


def encode_bits(masks: np.ndarray) -> np.ndarray:
    """Pack ``(C, H, W)`` bool masks (C <= 16) into a ``(H, W)`` uint16 bitmask (bit k = mask k)."""
    planes = masks
    stacked = not (
        isinstance(masks, (list, tuple))
        and 0 < len(masks) <= 16
        and all(isinstance(m, np.ndarray) and m.dtype == bool and m.ndim == 2 for m in masks)
        and all(m.shape == masks[0].shape for m in masks)
    )
    if stacked:
        planes = np.asarray(masks)
        if planes.ndim != 3 or planes.shape[0] > 16:
            raise ValueError(f"encode_bits: expected (C <= 16, H, W) masks, got shape {planes.shape}")
        if planes.dtype != bool or not len(planes):
            weights = (1 << np.arange(planes.shape[0], dtype=np.uint32)).astype(np.uint16)
            return (planes.astype(np.uint16) * weights[:, None, None]).sum(axis=0, dtype=np.uint16)
    # bool planes (a list of them need not be stacked): bit k of every cell at once, plane by plane
    out = planes[0].astype(np.uint16)
    bit = np.empty_like(out)
    for k, plane in enumerate(planes[1:], 1):
        np.left_shift(plane, k, out=bit, dtype=np.uint16)
        out |= bit
    return out


def decode_bits(labels: np.ndarray, num_bits: int = 16) -> np.ndarray:
    """Unpack a ``(H, W)`` integer bitmask into ``(num_bits, H, W)`` bool masks."""
    labels = np.asarray(labels)
    if labels.ndim != 2 or not np.issubdtype(labels.dtype, np.integer):
        raise ValueError(f"decode_bits: expected a (H, W) integer array, got {labels.dtype} {labels.shape}")
    if not 0 < num_bits <= 16:
        raise ValueError(f"decode_bits: num_bits must be in 1..16, got {num_bits}")
    bits = np.arange(num_bits, dtype=np.uint32)
    return ((labels.astype(np.uint32)[None] >> bits[:, None, None]) & 1).astype(bool)

"""The label protocol: class lists, bit packing and the on-disk label files (SPEC §2).

Two uint16 PNG files per (keyframe, camera), named ``<camera sample_data token>.png``:

- ``pon/``: PON's format, bit-compatible with labels PON's own generator wrote: bit ``k`` is
  ``PON_NUSCENES_CLASSES[k]`` (4 static + 10 object classes), bit 14 (``PON_IGNORE_BIT``) = ignore (outside the
  camera's horizontal FOV, LiDAR-occluded, or under a box of an unmapped category).
- ``bevlab/``: bevlab's static file: bits 0-5 ``STATIC_CLASSES``, bit 6 ``BIT_FOV`` (inside the camera FOV),
  bit 7 ``BIT_OCCLUDED`` (inside the FOV and LiDAR-occluded), bit 8 ``BIT_UNMAPPED`` (under a box of an
  unmapped category).

Arrays are ``(rows, cols)`` of the BEV grid of SPEC §1 (row 0 nearest). Classes overlap freely (multi-label).
"""

from __future__ import annotations

import numpy as np

PON_NUSCENES_CLASSES: tuple[str, ...] = (
    "drivable_area", "ped_crossing", "walkway", "carpark",
    "car", "truck", "bus", "trailer", "construction_vehicle",
    "pedestrian", "motorcycle", "bicycle", "traffic_cone", "barrier",
)
PON_IGNORE_BIT = 14

STATIC_CLASSES: tuple[str, ...] = ("drivable_area", "ped_crossing", "walkway", "carpark", "road_segment", "lane")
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


def encode_bits(masks: np.ndarray) -> np.ndarray:
    """Pack ``(C, H, W)`` bool masks (C <= 16) into a ``(H, W)`` uint16 bitmask (bit k = mask k)."""
    masks = np.asarray(masks)
    if masks.ndim != 3 or masks.shape[0] > 16:
        raise ValueError(f"encode_bits: expected (C <= 16, H, W) masks, got shape {masks.shape}")
    weights = (1 << np.arange(masks.shape[0], dtype=np.uint32)).astype(np.uint16)
    return np.tensordot(weights, masks.astype(np.uint16), axes=1).astype(np.uint16)


def decode_bits(labels: np.ndarray, num_bits: int = 16) -> np.ndarray:
    """Unpack a ``(H, W)`` integer bitmask into ``(num_bits, H, W)`` bool masks."""
    labels = np.asarray(labels)
    if labels.ndim != 2 or not np.issubdtype(labels.dtype, np.integer):
        raise ValueError(f"decode_bits: expected a (H, W) integer array, got {labels.dtype} {labels.shape}")
    if not 0 < num_bits <= 16:
        raise ValueError(f"decode_bits: num_bits must be in 1..16, got {num_bits}")
    bits = np.arange(num_bits, dtype=np.uint32)
    return ((labels.astype(np.uint32)[None] >> bits[:, None, None]) & 1).astype(bool)

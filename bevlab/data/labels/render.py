"""Both label files of one camera keyframe from plain geometry, no dataset API (docs/protocol.md, "Labels").

Inputs are in the world frame (a ground frame whose plane z = 0 is the road); the labels are on the camera's
own BEV grid, reached with PON's affine map :func:`bevlab.geometry.ground2d_from_bev` (rows x, y of
``world_from_cam``; columns x, z). See :mod:`bevlab.data.protocol` for the bit layouts. numpy only: every
class of a keyframe is rasterised in one vectorised pass
(:func:`~bevlab.data.labels.rasterise.rasterise_edge_sets`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import shapely
from shapely.geometry.base import BaseGeometry

from bevlab.data.labels.frames import ground2d_from_bev
from bevlab.data.labels.rasterise import PolygonRings, quad_edges, rasterise_labelled_edges
from bevlab.data.labels.visibility import horizontal_fov_mask, occlusion_mask, true_fov_mask
from bevlab.data.protocol import (
    BIT_FOV,
    BIT_OCCLUDED,
    BIT_UNMAPPED,
    NUSCENES_LAYOUT,
    LabelLayout,
    encode_bits,
)
from bevlab.geometry.grid import BEVGrid


@dataclass
class CameraKeyframe:
    """Everything the labels of one camera keyframe depend on."""

    token: str
    """The label file's name (nuScenes: the camera's sample_data token; Argoverse 2: log/camera/timestamp)."""
    intrinsics: np.ndarray
    """``(3, 3)`` K of the stored image."""
    world_from_cam: np.ndarray
    """``(4, 4)`` camera pose in the world frame (a ground frame: plane z = 0 is the road)."""
    image_hw: tuple[int, int]
    """Stored image size (H, W)."""
    box_footprints: np.ndarray = field(default_factory=lambda: np.zeros((0, 4, 2)))
    """``(n, 4, 2)`` world ``(X, Y)`` of each box's four bottom corners."""
    box_classes: Sequence[str | None] = ()
    """Object class of each box (``layout.object_classes``) or ``None`` for an unmapped category."""
    lidar_world: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    """``(n, 3)`` one keyframe LiDAR sweep in the world frame."""


@dataclass
class CameraLabels:
    """The masks of one camera keyframe (``(h, w)`` bool each) and their two encoded files."""

    static: dict[str, np.ndarray]
    objects: dict[str, np.ndarray]
    unmapped: np.ndarray
    horizontal_fov: np.ndarray
    fov: np.ndarray
    occluded: np.ndarray
    layout: LabelLayout = NUSCENES_LAYOUT

    def pon_file(self) -> np.ndarray:
        """PON's uint16 label: bits ``0 .. n-1`` ``layout.pon_classes``, bit ``n`` ignore."""
        masks = [self.static[c] if c in self.static else self.objects[c] for c in self.layout.pon_classes]
        ignore = ~self.horizontal_fov | self.occluded | self.unmapped
        return encode_bits([*masks, ignore])

    def bevlab_file(self) -> np.ndarray:
        """The bevlab file, uint16: bits 0.. the static classes, 6 FOV, 7 FOV & occluded, 8 unmapped."""
        masks = [self.static[c] for c in self.layout.static_classes]
        empty = np.zeros(self.fov.shape, dtype=bool)
        masks += [empty] * (BIT_FOV - len(masks))
        assert BIT_OCCLUDED == BIT_FOV + 1 and BIT_UNMAPPED == BIT_FOV + 2
        return encode_bits([*masks, self.fov, self.fov & self.occluded, self.unmapped])


def bev_from_world2d(world_from_cam: np.ndarray) -> np.ndarray:
    """``(3, 3)`` affine: world ground ``(X, Y, 1)`` -> the camera's BEV ``(x, z, 1)`` (PON's, inverted)."""
    return np.linalg.inv(ground2d_from_bev(np.asarray(world_from_cam, dtype=np.float64)))


def bev_patch_world(world_from_cam: np.ndarray, grid: BEVGrid, margin: float = 1.0) -> shapely.Polygon:
    """The grid's area (plus ``margin`` metres) as a world polygon, for spatial queries."""
    return shapely.Polygon(_patch_corners(world_from_cam, grid, margin))


def bev_patch_bounds(
    world_from_cam: np.ndarray, grid: BEVGrid, margin: float = 1.0
) -> tuple[float, float, float, float]:
    """``(min X, min Y, max X, max Y)`` of :func:`bev_patch_world`'s polygon, without making it."""
    corners = _patch_corners(world_from_cam, grid, margin)
    (x0, y0), (x1, y1) = corners.min(axis=0), corners.max(axis=0)
    return float(x0), float(y0), float(x1), float(y1)


def _patch_corners(world_from_cam: np.ndarray, grid: BEVGrid, margin: float) -> np.ndarray:
    a = ground2d_from_bev(np.asarray(world_from_cam, dtype=np.float64))
    x0, z0, x1, z1 = grid.x_min - margin, grid.z_min - margin, grid.x_max + margin, grid.z_max + margin
    corners = np.array([[x0, z0, 1], [x1, z0, 1], [x1, z1, 1], [x0, z1, 1]]) @ a.T
    return corners[:, :2]


def _in_front(points_world: np.ndarray, world_from_cam: np.ndarray, margin: float = 1.0) -> np.ndarray:
    """The points less than ``margin`` metres behind the camera plane or in front of it.

    The occlusion mask ignores points behind the camera: leaving those out first only saves transforming
    them; each kept point is transformed exactly as before, row by row.
    """
    forward, centre = world_from_cam[:3, 2], world_from_cam[:3, 3]
    return np.compress(points_world @ forward - centre @ forward > -margin, points_world, axis=0)


def render_camera_labels(
    frame: CameraKeyframe,
    static_polygons: Mapping[str, Sequence[BaseGeometry]] | PolygonRings,
    grid: BEVGrid = BEVGrid(),
    layout: LabelLayout = NUSCENES_LAYOUT,
) -> CameraLabels:
    """All masks of one camera keyframe.

    Args:
        frame: the keyframe's calibration, pose, boxes and LiDAR sweep.
        static_polygons: world polygons near the camera per static class (names of ``layout.static_classes``;
            a missing class is empty): shapely geometries, or :class:`PolygonRings` grouped by class
            (:meth:`bevlab.data.labels.maps.MapPolygons.query_rings`).
        grid: the BEV grid (default: PON's).
        layout: the dataset's classes (default: nuScenes).
    """
    names = static_polygons.groups if isinstance(static_polygons, PolygonRings) else static_polygons
    unknown = set(names) - set(layout.static_classes)
    if unknown:
        raise ValueError(
            f"render_camera_labels: unknown static classes {sorted(unknown)}; "
            f"expected names of {layout.static_classes}"
        )
    bev_from_world = bev_from_world2d(frame.world_from_cam)
    lin, off = bev_from_world[:2, :2], bev_from_world[:2, 2]
    # static classes, object classes, unmapped boxes: one rasterising pass over the edges of every set
    static_set = {name: k for k, name in enumerate(layout.static_classes)}
    if isinstance(static_polygons, PolygonRings):
        static_edges, group = static_polygons.transformed(lin, off).edges_and_groups()
        static_which = np.array([static_set[g] for g in static_polygons.groups], dtype=np.int64)[group]
    else:
        parts = [
            PolygonRings.from_geometries(polys).transformed(lin, off).edges()
            for polys in static_polygons.values()
        ]
        static_edges = np.concatenate([np.zeros((0, 4)), *parts])
        static_which = np.repeat(
            np.array([static_set[name] for name in static_polygons], dtype=np.int64), [len(e) for e in parts]
        )

    footprints = np.asarray(frame.box_footprints, dtype=np.float64).reshape(-1, 4, 2)
    if len(footprints) != len(frame.box_classes):
        raise ValueError(
            f"render_camera_labels: {len(footprints)} box footprints but "
            f"{len(frame.box_classes)} box classes (keyframe {frame.token})"
        )
    if footprints.strides[1:] == (16, 8):  # every box's (4, 2) corners in one product, not one per box
        bev_corners = (footprints.reshape(-1, 2) @ lin.T).reshape(-1, 4, 2)
        for j in range(2):  # ``+ off``, column by column
            bev_corners[..., j] += off[j]
    else:
        bev_corners = footprints @ lin.T + off
    object_classes = layout.object_classes  # a property: computed on each access
    bad = set(frame.box_classes) - set(object_classes) - {None, ""}
    if bad:
        raise ValueError(
            f"render_camera_labels: unknown object classes {sorted(bad)} (keyframe {frame.token})"
        )
    box_sets = {name: k for k, name in enumerate(object_classes)}  # unmapped (None, ""): the last set
    box_labels = [len(static_set) + box_sets.get(name, len(box_sets)) for name in frame.box_classes]
    masks = rasterise_labelled_edges(
        np.concatenate([static_edges.T, quad_edges(bev_corners).T], axis=1).T,  # (n, 4), columns contiguous
        np.concatenate([static_which, np.repeat(np.asarray(box_labels, dtype=np.int64), 4)]),
        len(static_set) + len(box_sets) + 1,
        grid,
    )
    num_static = len(layout.static_classes)
    static = dict(zip(layout.static_classes, masks[:num_static], strict=True))
    objects = dict(zip(object_classes, masks[num_static:-1], strict=True))
    unmapped = masks[-1]

    cam_from_world = np.linalg.inv(np.asarray(frame.world_from_cam, dtype=np.float64))
    pts = _in_front(np.asarray(frame.lidar_world, dtype=np.float64).reshape(-1, 3), frame.world_from_cam)
    points_cam = pts @ cam_from_world[:3, :3].T
    for j in range(3):  # ``+ cam_from_world[:3, 3]``, column by column (the same sums, faster)
        points_cam[:, j] += cam_from_world[j, 3]
    return CameraLabels(
        static=static,
        objects=objects,
        unmapped=unmapped,
        horizontal_fov=horizontal_fov_mask(frame.intrinsics, frame.image_hw[1], grid),
        fov=true_fov_mask(frame.intrinsics, frame.world_from_cam, frame.image_hw, grid),
        occluded=occlusion_mask(points_cam, grid),
        layout=layout,
    )

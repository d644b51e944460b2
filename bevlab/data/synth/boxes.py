"""Upright 3D boxes in world metres: objects (nuScenes sizes ``w l h``) and static occluders alike."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Boxes:
    """``n`` upright boxes in world metres, as parallel per-box arrays.

    The length axis points along ``yaw`` (counter-clockwise from world x); the box stands on the ground when
    ``center[:, 2] == size[:, 2] / 2``.
    """

    center: np.ndarray
    """``(n, 3)`` float64 box centres, world metres."""
    size: np.ndarray
    """``(n, 3)`` float64 ``(width, length, height)`` (nuScenes order)."""
    yaw: np.ndarray
    """``(n,)`` float64 heading of the length axis, radians."""
    name: np.ndarray
    """``(n,)`` str: the nuScenes category of an object, or the occluder kind (``building``, ...)."""
    color: np.ndarray
    """``(n, 3)`` float32 base RGB in [0, 1] (per instance)."""
    ident: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    """``(n,)`` int64 instance index (objects) or occluder index (occluders)."""

    def __post_init__(self) -> None:
        """Cast the fields to the shapes and dtypes above; an ``ident`` of wrong length becomes ``arange(n)``.

        Raises:
            ValueError: a field does not hold ``n = len(yaw)`` entries of the shape above.
        """
        n = len(self.yaw)
        self.center = np.asarray(self.center, dtype=np.float64).reshape(n, 3)
        self.size = np.asarray(self.size, dtype=np.float64).reshape(n, 3)
        self.yaw = np.asarray(self.yaw, dtype=np.float64).reshape(n)
        self.name = np.asarray(self.name, dtype=str).reshape(n)
        self.color = np.asarray(self.color, dtype=np.float32).reshape(n, 3)
        if len(self.ident) != n:
            self.ident = np.arange(n, dtype=np.int64)
        self.ident = np.asarray(self.ident, dtype=np.int64)

    def __len__(self) -> int:
        """The number of boxes ``n``."""
        return len(self.yaw)

    @classmethod
    def empty(cls) -> Boxes:
        """No boxes (``n = 0``)."""
        return cls(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), np.zeros(0, dtype=str), np.zeros((0, 3)))

    @classmethod
    def concat(cls, parts: list[Boxes]) -> Boxes:
        """The boxes of ``parts`` one after another, ``ident`` kept as it is; no parts give ``empty()``."""
        parts = [p for p in parts if len(p)]
        if not parts:
            return cls.empty()
        return cls(
            *(
                np.concatenate([getattr(p, f) for p in parts])
                for f in ("center", "size", "yaw", "name", "color", "ident")
            )
        )

    def subset(self, index: np.ndarray) -> Boxes:
        """The boxes picked by ``index`` (integer indices, or an ``(n,)`` bool mask), ``ident`` kept."""
        return Boxes(
            self.center[index],
            self.size[index],
            self.yaw[index],
            self.name[index],
            self.color[index],
            self.ident[index],
        )

    def rotation(self) -> np.ndarray:
        """``(n, 3, 3)`` world_from_box rotations (box x = length axis, y = width axis, z up)."""
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        r = np.zeros((len(self), 3, 3))
        r[:, 0, 0], r[:, 0, 1], r[:, 1, 0], r[:, 1, 1], r[:, 2, 2] = c, -s, s, c, 1.0
        return r

    def half_extents(self) -> np.ndarray:
        """``(n, 3)`` half sizes along the box axes (length, width, height)."""
        return self.size[:, [1, 0, 2]] / 2

    def corners(self) -> np.ndarray:
        """``(n, 8, 3)`` world corners."""
        signs = np.array(
            [[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=np.float64
        )
        local = signs[None] * self.half_extents()[:, None]  # n 8 3
        return np.einsum("nij,nkj->nki", self.rotation(), local) + self.center[:, None]

    def footprints(self) -> np.ndarray:
        """``(n, 4, 2)`` ground corners, counter-clockwise."""
        signs = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], dtype=np.float64)
        local = signs[None] * self.half_extents()[:, None, :2]
        r = self.rotation()[:, :2, :2]
        return np.einsum("nij,nkj->nki", r, local) + self.center[:, None, :2]

    def contains(self, points: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """``(n, m)`` bool: point ``m`` lies inside box ``n`` grown by ``margin`` metres."""
        rel = points[None, :, :] - self.center[:, None, :]  # n m 3
        local = np.einsum("nji,nmj->nmi", self.rotation(), rel)
        return (np.abs(local) <= self.half_extents()[:, None] + margin).all(-1)


def footprints_overlap(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Separating-axis test of convex quads ``a (..., 4, 2)`` and ``b (..., 4, 2)`` (broadcast) -> bool."""
    a, b = np.broadcast_arrays(a, b)
    overlap = np.ones(a.shape[:-2], dtype=bool)
    for quad in (a, b):
        edges = np.roll(quad, -1, axis=-2) - quad
        normals = np.stack([-edges[..., 1], edges[..., 0]], axis=-1)  # ... 4 2
        for k in range(4):
            n = normals[..., k : k + 1, :]
            pa = (a * n).sum(-1)
            pb = (b * n).sum(-1)
            overlap &= (pa.max(-1) >= pb.min(-1)) & (pb.max(-1) >= pa.min(-1))
    return overlap

"""Sun shadows on the ground: every box's shadow polygon rasterised around the camera, looked up per point.

An upright box spanning heights ``[z0, z1]`` casts onto the ground plane the convex hull of its footprint
shifted away from the sun by ``z0 / tan(elevation)`` and ``z1 / tan(elevation)``. Shadows fall on the ground
only (not on other boxes), and on the raised ground as on the road plane (a few centimetres off).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from bevlab.data.synth.boxes import Boxes

_SHIFT = 3  # cv2 fixed-point bits


@dataclass
class ShadowMap:
    """Shadowed ground cells of a square window around the camera.

    Cell ``raster[i, j]`` covers world x in ``[x0 + j r, x0 + (j + 1) r)`` and y in
    ``[y0 + i r, y0 + (i + 1) r)`` (metres), where ``(x0, y0) = origin`` and ``r = resolution``.
    """

    raster: np.ndarray
    """``(n, n)`` uint8, 1 in shadow."""
    origin: tuple[float, float]
    resolution: float

    def lookup(self, xy: np.ndarray) -> np.ndarray:
        """``(m,)`` bool: world points ``(m, 2)`` in shadow (False outside the window)."""
        col = np.floor((xy[:, 0] - self.origin[0]) / self.resolution)
        row = np.floor((xy[:, 1] - self.origin[1]) / self.resolution)
        h, w = self.raster.shape
        inside = (col >= 0) & (col < w) & (row >= 0) & (row < h)
        out = np.zeros(len(xy), dtype=bool)
        out[inside] = self.raster[row[inside].astype(np.int64), col[inside].astype(np.int64)] > 0
        return out


def shadow_polygons(boxes: Boxes, sun: np.ndarray) -> list[np.ndarray]:
    """Per box, the ``(k, 2)`` convex ground polygon of its shadow, world metres.

    Args:
        boxes: the boxes casting shadows.
        sun: ``(3,)`` world vector towards the sun (any length); a sun lower than 5 degrees is taken at 5.
    """
    elevation = np.arcsin(np.clip(sun[2] / np.linalg.norm(sun), -1.0, 1.0))
    away = -sun[:2] / max(np.linalg.norm(sun[:2]), 1e-9) / np.tan(max(elevation, np.deg2rad(5.0)))
    feet = boxes.footprints()  # n 4 2
    z0 = boxes.center[:, 2] - boxes.size[:, 2] / 2
    z1 = boxes.center[:, 2] + boxes.size[:, 2] / 2
    out = []
    for foot, a, b in zip(feet, z0, z1, strict=True):
        pts = np.concatenate([foot + max(a, 0.0) * away, foot + b * away]).astype(np.float32)
        out.append(cv2.convexHull(pts)[:, 0].astype(np.float64))
    return out


def build_shadow_map(
    boxes: Boxes,
    sun: np.ndarray,
    centre: np.ndarray,
    radius: float = 110.0,
    resolution: float = 0.1,
    polygons: list[np.ndarray] | None = None,
) -> ShadowMap:
    """The shadows of ``boxes`` in a square window of half-side ``radius`` around ``centre``.

    Args:
        boxes: the boxes casting shadows.
        sun: ``(3,)`` world vector towards the sun.
        centre: ``(2,)`` world xy of the window's centre.
        radius: half the window's side, metres.
        resolution: cell size, metres.
        polygons: ``shadow_polygons(boxes, sun)`` computed beforehand, or None to compute them here.
    """
    x0, y0 = float(centre[0] - radius), float(centre[1] - radius)
    n = int(np.ceil(2 * radius / resolution))
    raster = np.zeros((n, n), dtype=np.uint8)
    reach = np.linalg.norm(boxes.size[:, :2], axis=1) / 2 + boxes.center[:, 2] + boxes.size[:, 2] * 4
    near = np.nonzero(np.linalg.norm(boxes.center[:, :2] - centre, axis=1) < radius + reach)[0]
    if len(near):
        polys = shadow_polygons(boxes.subset(near), sun) if polygons is None else [polygons[i] for i in near]
        pix = [np.round(((p - [x0, y0]) / resolution - 0.5) * (1 << _SHIFT)).astype(np.int32) for p in polys]
        cv2.fillPoly(raster, pix, 1, lineType=cv2.LINE_8, shift=_SHIFT)
    return ShadowMap(raster, (x0, y0), resolution)

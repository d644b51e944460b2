"""Exact rasterisation of polygons on a BEV grid (cell point inside the polygon, holes respected).

A cell belongs to a polygon when its point ``(x_min + j r, z_min + i r)`` (the PON cell convention of
:class:`~bevlab.geometry.BEVGrid`) lies inside it. Non-convex shapes, holes and overlapping polygons are
exact: every ring is oriented (exteriors counter-clockwise, holes clockwise) and a cell is inside the union
when its non-zero winding number is positive. Points exactly on an edge follow the half-open scanline rule
(a point on a left edge or on a lower edge is inside, on a right or upper edge outside), so polygons that
tile the plane claim every cell exactly once.

The work is one vectorised pass over all edges: each edge crossing of a cell row adds its winding sign at the
first column right of the crossing, and a cumulative sum along the row gives every cell's winding number.
Compare PON's generator, which fills the convex hull of rounded vertices (``cv2.fillConvexPoly``); see
docs/labels.md for the measured difference.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
import shapely
from shapely.geometry.base import BaseGeometry

from bevlab.geometry import BEVGrid


def _polygon_parts(geometries: Iterable[BaseGeometry]) -> list[shapely.Polygon]:
    parts: list[shapely.Polygon] = []
    for geom in geometries:
        if geom is None or geom.is_empty:
            continue
        if isinstance(geom, shapely.Polygon):
            parts.append(geom)
        elif isinstance(geom, (shapely.MultiPolygon, shapely.GeometryCollection)):
            parts.extend(_polygon_parts(geom.geoms))
        # points and lines have no area: nothing to fill
    return parts


def _signed_area(ring: np.ndarray) -> float:
    x, z = ring[:, 0], ring[:, 1]
    return 0.5 * float(np.dot(x[:-1], z[1:]) - np.dot(x[1:], z[:-1]))


def ring_edges(geometries: Iterable[BaseGeometry]) -> np.ndarray:
    """Directed edges ``(n, 4)`` = ``(x0, z0, x1, z1)`` of every ring, exteriors CCW and holes CW."""
    edges: list[np.ndarray] = []
    for poly in _polygon_parts(geometries):
        rings = [(np.asarray(poly.exterior.coords)[:, :2], 1.0)]
        rings += [(np.asarray(h.coords)[:, :2], -1.0) for h in poly.interiors]
        for ring, sign in rings:
            if len(ring) < 4:
                continue
            if _signed_area(ring) * sign < 0:
                ring = ring[::-1]
            edges.append(np.concatenate([ring[:-1], ring[1:]], axis=1))
    return np.concatenate(edges, axis=0) if edges else np.zeros((0, 4))


def winding_numbers(edges: np.ndarray, grid: BEVGrid) -> np.ndarray:
    """Winding number ``(h, w)`` int32 of every cell point with respect to directed ``edges`` ``(n, 4)``."""
    h, w = grid.shape
    out = np.zeros((h, w + 1), dtype=np.int32)
    if len(edges) == 0:
        return out[:, :w]
    r = grid.resolution
    x0, z0, x1, z1 = edges.T
    # rows as fractional indices; the half-open rule: an edge covers rows with lo <= row < hi
    row0 = (z0 - grid.z_min) / r
    row1 = (z1 - grid.z_min) / r
    lo = np.ceil(np.minimum(row0, row1))
    hi = np.ceil(np.maximum(row0, row1))  # exclusive
    col_min = (np.minimum(x0, x1) - grid.x_min) / r
    keep = (hi > lo) & (hi > 0) & (lo < h) & (col_min < w)
    x0, z0, x1, z1, lo, hi = x0[keep], z0[keep], x1[keep], z1[keep], lo[keep], hi[keep]
    if len(x0) == 0:
        return out[:, :w]
    lo = np.clip(lo, 0, h).astype(np.int64)
    hi = np.clip(hi, 0, h).astype(np.int64)
    counts = hi - lo
    edge = np.repeat(np.arange(len(x0)), counts)
    row = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts) + lo[edge]
    z = grid.z_min + r * row
    t = (z - z0[edge]) / (z1[edge] - z0[edge])
    x = x0[edge] + t * (x1[edge] - x0[edge])
    # first column whose point is at or right of the crossing (a point on the crossing is inside)
    col = np.clip(np.ceil((x - grid.x_min) / r), 0, w).astype(np.int64)
    # CCW exteriors go down on their left side: a crossing left of a point adds +1 when the edge descends
    sign = np.where(z1[edge] < z0[edge], 1, -1).astype(np.int32)
    np.add.at(out, (row, col), sign)
    return np.cumsum(out, axis=1, dtype=np.int32)[:, :w]


def rasterise_polygons(geometries: Iterable[BaseGeometry], grid: BEVGrid) -> np.ndarray:
    """``(h, w)`` bool: cells of ``grid`` whose point lies in the union of ``geometries`` (BEV metres).

    ``geometries`` may hold Polygons, MultiPolygons and collections (their areal parts count); coordinates are
    ``(x, z)`` of the BEV frame.
    """
    return winding_numbers(ring_edges(geometries), grid) > 0


def rasterise_quads(corners: np.ndarray, grid: BEVGrid) -> np.ndarray:
    """``(h, w)`` bool union of simple quadrilaterals ``corners`` ``(n, 4, 2)`` (BEV ``x, z``), e.g. box
    footprints.

    Equivalent to :func:`rasterise_polygons` on the quads, without building shapely objects.
    """
    corners = np.asarray(corners, dtype=np.float64).reshape(-1, 4, 2)
    if len(corners) == 0:
        return np.zeros(grid.shape, dtype=bool)
    # orient every quad counter-clockwise (positive signed area in the x-z plane)
    x, z = corners[..., 0], corners[..., 1]
    area = 0.5 * np.sum(x * np.roll(z, -1, axis=1) - np.roll(x, -1, axis=1) * z, axis=1)
    corners = np.where((area < 0)[:, None, None], corners[:, ::-1], corners)
    nxt = np.roll(corners, -1, axis=1)
    edges = np.concatenate([corners, nxt], axis=2).reshape(-1, 4)
    return winding_numbers(edges, grid) > 0

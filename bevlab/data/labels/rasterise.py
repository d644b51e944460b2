"""Exact rasterisation of polygons on a BEV grid (cell point inside the polygon, holes respected).

A cell belongs to a polygon when its point ``(x_min + j r, z_min + i r)`` (the PON cell convention of
:class:`~bevlab.geometry.BEVGrid`) lies inside it. Non-convex shapes, holes and overlapping polygons are
exact: every ring is oriented (exteriors counter-clockwise, holes clockwise) and a cell is inside the union
when its non-zero winding number is positive. Points exactly on an edge follow the half-open scanline rule
(a point on a left edge or on a lower edge is inside, on a right or upper edge outside), so polygons that
tile the plane claim every cell exactly once.

The work is one vectorised pass over all edges: each edge crossing of a cell row adds its winding sign at the
first column right of the crossing, and a cumulative sum along the row gives every cell's winding number. The
masks of several polygon sets (every class of a keyframe) come out of one such pass
(:func:`rasterise_edge_sets`). Polygons are read as :class:`PolygonRings`: flat coordinate arrays that map
layers store once, so that a keyframe selects, moves and orients its rings without building shapely objects.
Compare PON's generator, which fills the convex hull of rounded vertices (``cv2.fillConvexPoly``); see
docs/labels.md for the measured difference.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry.base import BaseGeometry

from bevlab.geometry.grid import BEVGrid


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


@dataclass(frozen=True)
class PolygonRings:
    """Polygons as flat arrays: ring coordinates, ring offsets and kinds, polygon bounds and groups.

    Every ring's closed coordinate sequence is in shapely's order (per polygon its exterior, then its holes);
    groups are the classes.

    The rasteriser's view of polygon lists, built once per map (:meth:`from_groups`); a keyframe takes the
    polygons near it (:meth:`near`, :meth:`select`), moves them into its BEV frame (:meth:`transformed`)
    and reads the oriented edges of each group (:meth:`group_edges`), all vectorised over the groups.
    """

    coords: np.ndarray
    """``(n, 2)`` float64 ``x, y`` of every ring point (first point repeated at the end of each ring)."""
    ring_start: np.ndarray
    """``(r + 1,)`` int64: ring ``i`` is ``coords[ring_start[i]:ring_start[i + 1]]``."""
    ring_sign: np.ndarray
    """``(r,)`` float64: +1 for an exterior, -1 for a hole."""
    ring_polygon: np.ndarray
    """``(r,)`` int64: the polygon of each ring."""
    bounds: np.ndarray
    """``(p, 4)`` float64 ``min x, min y, max x, max y`` of each polygon."""
    polygon_group: np.ndarray
    """``(p,)`` int64: the group (index into ``groups``) of each polygon; polygons are ordered by group."""
    groups: tuple[str, ...] = ("",)
    """Group names (e.g. the static classes)."""

    @classmethod
    def from_geometries(cls, geometries: Iterable[BaseGeometry], group: str = "") -> PolygonRings:
        """The areal parts of ``geometries`` (polygons, multipolygons, collections; z dropped), one group."""
        parts = np.asarray(_polygon_parts(geometries), dtype=object)
        if len(parts) == 0:
            return cls(
                np.zeros((0, 2)),
                np.zeros(1, np.int64),
                np.zeros(0),
                np.zeros(0, np.int64),
                np.zeros((0, 4)),
                np.zeros(0, np.int64),
                (group,),
            )
        rings, ring_polygon = shapely.get_rings(parts, return_index=True)
        coords, point_ring = shapely.get_coordinates(rings, return_index=True)
        counts = np.bincount(point_ring, minlength=len(rings))
        ring_start = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        first = np.ones(len(rings), dtype=bool)
        first[1:] = ring_polygon[1:] != ring_polygon[:-1]  # a polygon's first ring is its exterior
        return cls(
            coords,
            ring_start,
            np.where(first, 1.0, -1.0),
            ring_polygon.astype(np.int64),
            shapely.bounds(parts),
            np.zeros(len(parts), np.int64),
            (group,),
        )

    @classmethod
    def from_groups(cls, groups: Mapping[str, Iterable[BaseGeometry]]) -> PolygonRings:
        """Several named polygon lists (e.g. ``{class: polygons}``) as one set of groups, in that order."""
        parts = [cls.from_geometries(geoms) for geoms in groups.values()]
        points = np.cumsum([0] + [len(p.coords) for p in parts])
        polygons = np.cumsum([0] + [p.num_polygons for p in parts])
        return cls(
            np.concatenate([p.coords for p in parts]) if parts else np.zeros((0, 2)),
            np.concatenate([[0]] + [p.ring_start[1:] + points[i] for i, p in enumerate(parts)]).astype(
                np.int64
            ),
            np.concatenate([np.zeros(0)] + [p.ring_sign for p in parts]),
            np.concatenate(
                [np.zeros(0, np.int64)] + [p.ring_polygon + polygons[i] for i, p in enumerate(parts)]
            ),
            np.concatenate([np.zeros((0, 4))] + [p.bounds for p in parts]),
            np.repeat(np.arange(len(parts)), [p.num_polygons for p in parts]).astype(np.int64),
            tuple(groups),
        )

    @property
    def num_polygons(self) -> int:
        """The number of polygons (over all groups)."""
        return len(self.bounds)

    def near(self, bounds: Sequence[float]) -> np.ndarray:
        """Indices (ascending) of the polygons whose bounding box meets ``(min x, min y, max x, max y)``.

        What ``shapely.STRtree.query`` returns for a geometry of those ``bounds``.
        """
        x0, y0, x1, y1 = bounds
        b = self.bounds
        return np.flatnonzero((b[:, 0] <= x1) & (b[:, 2] >= x0) & (b[:, 1] <= y1) & (b[:, 3] >= y0))

    def select(self, polygons: np.ndarray) -> PolygonRings:
        """The polygons of ascending indices ``polygons``, in that order (groups kept)."""
        renumber = np.full(self.num_polygons, -1, dtype=np.int64)
        renumber[polygons] = np.arange(len(polygons))
        new_polygon = renumber[self.ring_polygon]
        keep_ring = new_polygon >= 0
        counts = np.diff(self.ring_start)
        return PolygonRings(
            self.coords[np.repeat(keep_ring, counts)],
            np.concatenate([[0], np.cumsum(counts[keep_ring])]).astype(np.int64),
            self.ring_sign[keep_ring],
            new_polygon[keep_ring],
            self.bounds[polygons],
            self.polygon_group[polygons],
            self.groups,
        )

    def transformed(self, linear: np.ndarray, offset: np.ndarray) -> PolygonRings:
        """Every point ``p`` to ``linear @ p + offset`` (``(2, 2)``, ``(2,)``); bounds are not kept.

        Each group's points are transformed as one array, as ``shapely.transform`` transforms a list of
        geometries (the same product, so bit for bit the same coordinates).
        """
        coords = np.empty_like(self.coords)
        ring_group = self.polygon_group[self.ring_polygon]  # ascending: polygons are ordered by group
        for g in np.unique(ring_group):
            lo, hi = self.ring_start[np.searchsorted(ring_group, [g, g + 1])]
            coords[lo:hi] = self.coords[lo:hi] @ linear.T
        offset = np.asarray(offset, dtype=np.float64)
        for j in range(2):  # ``+ offset``, column by column (the same sums, faster)
            coords[:, j] += offset[j]
        return PolygonRings(
            coords,
            self.ring_start,
            self.ring_sign,
            self.ring_polygon,
            np.full((self.num_polygons, 4), np.nan),
            self.polygon_group,
            self.groups,
        )

    def edges(self) -> np.ndarray:
        """Directed edges ``(n, 4)`` = ``(x0, z0, x1, z1)`` of every ring of >= 4 points.

        Exteriors are counter-clockwise and holes clockwise: the same edges as :func:`ring_edges` on the
        polygons.
        """
        return self._edges()[0]

    def group_edges(self) -> dict[str, np.ndarray]:
        """:meth:`edges` of each group."""
        edges, edge_group = self.edges_and_groups()
        return {name: edges[edge_group == g] for g, name in enumerate(self.groups)}

    def edges_and_groups(self) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`edges` ``(n, 4)`` and the group of each edge ``(n,)`` int64 (an index into ``groups``)."""
        edges, edge_ring = self._edges()
        return edges, self.polygon_group[self.ring_polygon][edge_ring]

    def _edges(self) -> tuple[np.ndarray, np.ndarray]:
        starts, ends = self.ring_start[:-1], self.ring_start[1:]
        keep = (ends - starts) >= 4
        flip = self._signed_areas() * self.ring_sign < 0
        counts = np.where(keep, ends - starts - 1, 0)
        edge_ring = np.repeat(np.arange(len(starts)), counts)
        first = np.arange(len(edge_ring)) + np.repeat(starts - (np.cumsum(counts) - counts), counts)
        flipped = flip[edge_ring]
        a, b = first + flipped, first + 1 - flipped  # a flipped ring's edges run from its next point back
        # column by column (a (4, n) array, returned as its (n, 4) view): 1-D gathers, contiguous coordinates
        edges = np.empty((4, len(first)))
        for k, (points, axis) in enumerate(((a, 0), (a, 1), (b, 0), (b, 1))):
            np.take(self.coords[:, axis], points, out=edges[k])
        return edges.T, edge_ring

    def _signed_areas(self) -> np.ndarray:
        """``(r,)`` signed area of every ring, with the sign :func:`_signed_area` gives it.

        Vectorised; where the rounding error of either computation could reach the area (a ring of almost no
        area), it is recomputed ring by ring with :func:`_signed_area` itself, so that orientations never
        differ from it.
        """
        r = len(self.ring_start) - 1
        if len(self.coords) < 2 or r == 0:
            return np.zeros(r)
        x, z = self.coords[:, 0], self.coords[:, 1]
        ahead, behind = x[:-1] * z[1:], x[1:] * z[:-1]  # the shoelace terms of consecutive points
        inside = np.ones(len(ahead), dtype=bool)
        joins = self.ring_start[1:-1] - 1
        inside[joins[joins >= 0]] = False  # no term joins two rings
        starts = np.minimum(self.ring_start[:-1], len(ahead) - 1)
        area = 0.5 * np.add.reduceat(np.where(inside, ahead - behind, 0.0), starts)
        scale = np.add.reduceat(np.where(inside, np.abs(ahead) + np.abs(behind), 0.0), starts)
        lengths = np.diff(self.ring_start)
        area = np.where(lengths >= 2, area, 0.0)
        # both sums lie within (n + 2) 2^-53 scale of the exact area: beyond 8 times that, the sign is certain
        unsure = np.abs(area) <= 8.0 * (lengths + 2) * 2.0**-53 * scale
        for i in np.flatnonzero(unsure & (lengths >= 2)):
            area[i] = _signed_area(self.coords[self.ring_start[i] : self.ring_start[i + 1]])
        return area


def ring_edges(geometries: Iterable[BaseGeometry]) -> np.ndarray:
    """Directed edges ``(n, 4)`` = ``(x0, z0, x1, z1)`` of every ring, exteriors CCW and holes CW."""
    return PolygonRings.from_geometries(geometries).edges()


def rasterise_edge_sets(edge_sets: Sequence[np.ndarray], grid: BEVGrid) -> np.ndarray:
    """``(k, h, w)`` bool: the cells of ``grid`` inside each of ``k`` sets of directed edges ``(n_i, 4)``.

    Inside: a positive winding number (the union of the rings). All sets in one vectorised pass.
    """
    edges, which = _concatenate_sets(edge_sets)
    return rasterise_labelled_edges(edges, which, len(edge_sets), grid)


def rasterise_labelled_edges(
    edges: np.ndarray, which: np.ndarray, num_sets: int, grid: BEVGrid
) -> np.ndarray:
    """:func:`rasterise_edge_sets` of edges given as one array.

    Args:
        edges: ``(n, 4)`` directed edges ``(x0, z0, x1, z1)``, BEV metres.
        which: ``(n,)`` int, the set ``0 .. num_sets - 1`` of each edge (any order).
        num_sets: number of sets ``k``.
        grid: the BEV grid.

    Returns:
        ``(k, h, w)`` bool, the cells of each set whose winding number is positive.
    """
    h, w = grid.shape
    out = np.zeros((num_sets, h, w), dtype=bool)
    rows, crossings = _row_crossings(edges, which, num_sets, grid)
    if len(rows):
        out.reshape(-1, w)[rows] = np.cumsum(crossings, axis=1, out=crossings) > 0
    return out


def winding_numbers(edges: np.ndarray, grid: BEVGrid) -> np.ndarray:
    """Winding number ``(h, w)`` int32 of every cell point with respect to directed ``edges`` ``(n, 4)``."""
    return winding_numbers_of_sets([edges], grid)[0]


def winding_numbers_of_sets(edge_sets: Sequence[np.ndarray], grid: BEVGrid) -> np.ndarray:
    """Winding numbers ``(k, h, w)`` int32 of every cell point with respect to each of ``k`` edge sets."""
    h, w = grid.shape
    out = np.zeros((len(edge_sets), h, w), dtype=np.int32)
    rows, crossings = _row_crossings(*_concatenate_sets(edge_sets), len(edge_sets), grid)
    if len(rows):
        out.reshape(-1, w)[rows] = np.cumsum(crossings, axis=1, dtype=np.int32)
    return out


def _concatenate_sets(edge_sets: Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """All edges ``(n, 4)`` float64 of ``edge_sets`` and the set of each ``(n,)`` int64."""
    used = [i for i, e in enumerate(edge_sets) if len(e)]  # sets without edges stay 0
    if not used:
        return np.zeros((0, 4)), np.zeros(0, np.int64)
    edges = np.concatenate([np.asarray(edge_sets[i], dtype=np.float64).reshape(-1, 4) for i in used])
    return edges, np.repeat(np.asarray(used, dtype=np.int64), [len(edge_sets[i]) for i in used])


def _row_crossings(
    edges: np.ndarray, which: np.ndarray, num_sets: int, grid: BEVGrid
) -> tuple[np.ndarray, np.ndarray]:
    """The cell rows that edges cross and the crossing signs of each such row.

    Rows are numbered ``set * h + row``, ascending; per row, ``(w,)`` int32 crossing signs at the first column
    right of each crossing (none right of the grid; a row no edge crosses has winding 0).
    """
    h, w = grid.shape
    none = np.zeros(0, np.int64), np.zeros((0, w), np.int32)
    if len(edges) == 0:
        return none
    r = grid.resolution
    x0, z0, x1, z1 = np.asarray(edges, dtype=np.float64).reshape(-1, 4).T
    # rows as fractional indices; the half-open rule: an edge covers rows with lo <= row < hi
    row0 = (z0 - grid.z_min) / r
    row1 = (z1 - grid.z_min) / r
    lo = np.ceil(np.minimum(row0, row1))
    hi = np.ceil(np.maximum(row0, row1))  # exclusive
    col_min = (np.minimum(x0, x1) - grid.x_min) / r
    keep = np.flatnonzero((hi > lo) & (hi > 0) & (lo < h) & (col_min < w))
    if len(keep) == 0:
        return none
    x0, z0, lo, hi = x0[keep], z0[keep], lo[keep], hi[keep]
    dx, dz = x1[keep] - x0, z1[keep] - z0
    key0 = np.asarray(which, dtype=np.int64)[keep] * h  # the set's first row
    lo = np.clip(lo, 0, h).astype(np.int64)
    hi = np.clip(hi, 0, h).astype(np.int64)
    counts = hi - lo
    edge = np.repeat(np.arange(len(x0)), counts)
    row = np.arange(len(edge)) - np.repeat(np.cumsum(counts) - counts, counts) + lo[edge]
    z = grid.z_min + r * row
    t = (z - z0[edge]) / dz[edge]
    x = x0[edge] + t * dx[edge]
    # first column whose point is at or right of the crossing (a point on the crossing is inside)
    col = np.ceil((x - grid.x_min) / r)
    # CCW exteriors go down on their left side: a crossing left of a point adds +1 when the edge descends
    key = key0[edge] + row
    per_row = np.bincount(key, minlength=num_sets * h)  # crossings of each row
    rows = np.flatnonzero(per_row)
    index = np.cumsum(per_row > 0) - 1  # of each crossed row in ``rows``
    sign = np.where(dz < 0, 1, -1).astype(np.int32)[edge]
    inside = col < w
    crossings = np.zeros((len(rows), w), dtype=np.int32)
    flat = index[key[inside]] * w + np.maximum(col[inside], 0).astype(np.int64)
    np.add.at(crossings.reshape(-1), flat, sign[inside])
    return rows, crossings


def rasterise_polygons(geometries: Iterable[BaseGeometry], grid: BEVGrid) -> np.ndarray:
    """``(h, w)`` bool: cells of ``grid`` whose point lies in the union of ``geometries`` (BEV metres).

    ``geometries`` may hold Polygons, MultiPolygons and collections (their areal parts count); coordinates are
    ``(x, z)`` of the BEV frame.
    """
    return winding_numbers(ring_edges(geometries), grid) > 0


def quad_edges(corners: np.ndarray) -> np.ndarray:
    """Directed edges ``(4 n, 4)`` of simple quadrilaterals ``corners`` ``(n, 4, 2)`` (BEV ``x, z``).

    Each quad is turned counter-clockwise (positive signed area in the x-z plane).
    """
    corners = np.asarray(corners, dtype=np.float64).reshape(-1, 4, 2)
    x, z = corners[..., 0], corners[..., 1]
    nxt = [1, 2, 3, 0]  # np.roll(..., -1, axis=1)
    area = 0.5 * np.sum(x * z[:, nxt] - x[:, nxt] * z, axis=1)
    corners = np.where((area < 0)[:, None, None], corners[:, ::-1], corners)
    return np.concatenate([corners, corners[:, nxt]], axis=2).reshape(-1, 4)


def quad_edge_sets(corners: np.ndarray, labels: np.ndarray, num_sets: int) -> list[np.ndarray]:
    """:func:`quad_edges` of the quads of each label ``0 .. num_sets - 1`` (``labels`` ``(n,)`` int)."""
    edges = quad_edges(corners)
    edge_label = np.repeat(np.asarray(labels), 4)
    return [edges[edge_label == k] for k in range(num_sets)]


def rasterise_quads(corners: np.ndarray, grid: BEVGrid) -> np.ndarray:
    """``(h, w)`` bool union of simple quadrilaterals ``corners`` ``(n, 4, 2)`` (BEV ``x, z``), e.g. boxes.

    Equivalent to :func:`rasterise_polygons` on the quads, without building shapely objects.
    """
    return winding_numbers(quad_edges(corners), grid) > 0

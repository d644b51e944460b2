"""The ground-material raster of a town (what the camera and the LiDAR see on the road surface).

Materials are painted in order: terrain, walkway, kerb stones along the edge of the drivable area (only in a
world with kerbs), asphalt (road segments, driveways), car park surface, lane markings (dashed/solid white,
double yellow), zebra stripes of the crossings, parking-bay lines. The raster's
row index grows with world y; cell ``(i, j)`` covers
``[x0 + j r, x0 + (j + 1) r) x [y0 + i r, y0 + (i + 1) r)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from shapely.geometry import Polygon

from bevlab.data.synth import polyline as pl
from bevlab.data.synth.layout import Location

TERRAIN, WALKWAY, ASPHALT, CARPARK, PAINT_WHITE, PAINT_YELLOW, ZEBRA, KERB = range(8)
MATERIAL_NAMES = ("terrain", "walkway", "asphalt", "carpark", "paint_white", "paint_yellow", "zebra", "kerb")
RAISED_MATERIALS = (TERRAIN, WALKWAY, KERB)
"""Materials outside the drivable area: raised above the road where the world has kerbs."""
_SHIFT = 3  # cv2 fixed-point bits


@dataclass
class MaterialMap:
    """The ground-material raster of a town, its row index growing with world y.

    Cell ``(i, j)`` covers world x in ``[x0 + j r, x0 + (j + 1) r)`` and y in ``[y0 + i r, y0 + (i + 1) r)``
    (metres), where ``(x0, y0) = origin`` and ``r = resolution``.
    """

    raster: np.ndarray
    """``(rows, cols)`` uint8 material ids."""
    origin: tuple[float, float]
    resolution: float

    def terrain(self, height: float):
        """The two-level ground of a world with kerbs, for the ray caster.

        Args:
            height: how far (metres) cells of ``RAISED_MATERIALS`` stand above the road; ``TERRAIN`` also
                outside the raster.

        Returns:
            A ``raycast.Terrain`` over this raster.
        """
        from bevlab.data.synth.raycast import Terrain

        raised = np.zeros(256, dtype=bool)
        raised[list(RAISED_MATERIALS)] = True  # TERRAIN: also outside the raster, as in lookup()
        return Terrain(self.raster, self.origin, self.resolution, raised, float(height))

    def lookup(self, xy: np.ndarray) -> np.ndarray:
        """Material ``(n,)`` of world points ``(n, 2)`` (nearest cell; ``TERRAIN`` outside the raster)."""
        col = np.floor((xy[:, 0] - self.origin[0]) / self.resolution)
        row = np.floor((xy[:, 1] - self.origin[1]) / self.resolution)
        h, w = self.raster.shape
        inside = (col >= 0) & (col < w) & (row >= 0) & (row < h)
        out = np.full(len(xy), TERRAIN, dtype=np.uint8)
        out[inside] = self.raster[row[inside].astype(np.int64), col[inside].astype(np.int64)]
        return out


class _Canvas:
    def __init__(self, extent: tuple[float, float, float, float], resolution: float):
        self.x0, self.y0 = extent[0], extent[1]
        self.r = resolution
        w = int(np.ceil((extent[2] - extent[0]) / resolution))
        h = int(np.ceil((extent[3] - extent[1]) / resolution))
        self.img = np.full((h, w), TERRAIN, dtype=np.uint8)

    def _pix(self, xy: np.ndarray) -> np.ndarray:
        px = np.stack([(xy[:, 0] - self.x0) / self.r - 0.5, (xy[:, 1] - self.y0) / self.r - 0.5], 1)
        return np.round(px * (1 << _SHIFT)).astype(np.int32)

    def polygon(self, poly, value: int) -> None:
        for part in getattr(poly, "geoms", [poly]):
            if part.is_empty:
                continue
            rings = [self._pix(np.asarray(part.exterior.coords))]
            rings += [self._pix(np.asarray(r.coords)) for r in part.interiors]
            cv2.fillPoly(self.img, rings, int(value), lineType=cv2.LINE_8, shift=_SHIFT)

    def line(self, xy: np.ndarray, value: int, width: float) -> None:
        thickness = max(1, int(round(width / self.r)))
        cv2.polylines(
            self.img,
            [self._pix(xy)],
            False,
            int(value),
            thickness=thickness,
            lineType=cv2.LINE_8,
            shift=_SHIFT,
        )


def _dashes(line: np.ndarray, on: float = 3.0, off: float = 5.0) -> list[np.ndarray]:
    s = pl.arc_length(line)
    out, pos = [], 1.0
    while pos < s[-1]:
        out.append(pl.substring(line, pos, min(pos + on, s[-1])))
        pos += on + off
    return out


def _zebra(canvas: _Canvas, quad: np.ndarray, stripe: float = 0.5) -> None:
    """White bars parallel to the road (edge 0-1), alternating across it, 0.3 m clear of the kerbs."""
    pix = canvas._pix(quad)
    c0, r0 = np.maximum(pix.min(0) >> _SHIFT, 0) - 1
    c1, r1 = (pix.max(0) >> _SHIFT) + 2
    h, w = canvas.img.shape
    c0, r0, c1, r1 = max(c0, 0), max(r0, 0), min(c1, w), min(r1, h)
    if c1 <= c0 or r1 <= r0:
        return
    mask = np.zeros((r1 - r0, c1 - c0), np.uint8)
    cv2.fillPoly(mask, [pix - (np.array([c0, r0]) << _SHIFT)], 1, lineType=cv2.LINE_8, shift=_SHIFT)
    rows, cols = np.nonzero(mask)
    x = canvas.x0 + (cols + c0 + 0.5) * canvas.r
    y = canvas.y0 + (rows + r0 + 0.5) * canvas.r
    across = quad[3] - quad[0]
    span = np.linalg.norm(across)
    v = ((x - quad[0, 0]) * across[0] + (y - quad[0, 1]) * across[1]) / span
    white = (np.floor((v - 0.3) / stripe) % 2 == 0) & (v > 0.3) & (v < span - 0.3)
    canvas.img[rows[white] + r0, cols[white] + c0] = ZEBRA


def build_material_map(location: Location, resolution: float, kerb_width: float = 0.0) -> MaterialMap:
    """Paint the town's ground materials in the order of the module docstring.

    Args:
        location: the town.
        resolution: cell size, metres.
        kerb_width: width (metres) of kerb stone just outside the drivable area's edge; 0 for none.

    Returns:
        The raster over ``location.extent``.
    """
    canvas = _Canvas(location.extent, resolution)
    canvas.polygon(location.static["walkway"], WALKWAY)
    if kerb_width > 0:
        for part in location.drivable.geoms:  # a band centred on the edge; the road half is painted over
            for ring in (part.exterior, *part.interiors):
                canvas.line(np.asarray(ring.coords), KERB, 2 * kerb_width)
    canvas.polygon(location.static["road_segment"], ASPHALT)
    for d in location.driveways:
        canvas.polygon(d, ASPHALT)
    for c in location.carparks:
        canvas.polygon(c.polygon, CARPARK)
    for m in location.markings:
        if m.paint == "dashed_white":
            for dash in _dashes(m.line):
                canvas.line(dash, PAINT_WHITE, 0.15)
        elif m.paint == "solid_white":
            canvas.line(m.line, PAINT_WHITE, 0.15)
        else:  # double yellow
            for side in (0.12, -0.12):
                canvas.line(pl.offset(m.line, side), PAINT_YELLOW, 0.1)
    for quad in location.crossings:
        canvas.polygon(Polygon(quad), ASPHALT)  # markings stop at the crossing
        _zebra(canvas, quad)
    for c in location.carparks:
        for seg in c.bay_lines:
            canvas.line(seg, PAINT_WHITE, 0.12)
    return MaterialMap(canvas.img, (location.extent[0], location.extent[1]), resolution)

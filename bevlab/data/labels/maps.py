"""nuScenes map expansion polygons of the static classes, loaded once per location and queried by patch."""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np
import shapely

from bevlab.data.labels.rasterise import PolygonRings
from bevlab.data.protocol import NUSCENES_MAP_LAYERS, STATIC_CLASSES
from bevlab.data.records import file_key
from bevlab.errors import DataError

log = logging.getLogger("bevlab.prepare")


@dataclass
class MapPolygons:
    """The static-class polygons of one location (world metres), queried by patch."""

    location: str
    polygons: dict[str, list[shapely.Polygon]]

    @cached_property
    def rings(self) -> PolygonRings:
        """Every polygon as flat ring arrays, grouped by class (built on first use)."""
        return PolygonRings.from_groups(self.polygons)

    @cached_property
    def _bounds(self) -> dict[str, np.ndarray]:
        return {name: shapely.bounds(polys) for name, polys in self.polygons.items() if polys}

    def query(self, patch: shapely.Polygon) -> dict[str, list[shapely.Polygon]]:
        """Polygons per static class whose bounding box meets the bounding box of ``patch``.

        The polygons ``shapely.STRtree.query`` finds, in their stored order.
        """
        return {
            name: [self.polygons[name][i] for i in _meeting(bounds, patch.bounds)]
            for name, bounds in self._bounds.items()
        }

    def query_rings(self, patch: shapely.Polygon) -> PolygonRings:
        """:meth:`query` as :class:`PolygonRings` grouped by class: the rasteriser's input.

        Selected from :attr:`rings` by bounding box, without making shapely objects.
        """
        return self.rings.select(self.rings.near(patch.bounds))


def _meeting(bounds: np.ndarray, box: tuple[float, float, float, float]) -> np.ndarray:
    x0, y0, x1, y1 = box
    return np.flatnonzero(
        (bounds[:, 0] <= x1) & (bounds[:, 2] >= x0) & (bounds[:, 1] <= y1) & (bounds[:, 3] >= y0)
    )


def areal_parts(geom) -> list[shapely.Polygon]:
    """The polygons of a geometry's area (invalid ones repaired with ``shapely.make_valid``; z kept)."""
    if geom.is_empty:
        return []
    if not geom.is_valid:
        geom = shapely.make_valid(geom)
    if isinstance(geom, shapely.Polygon):
        return [geom]
    if hasattr(geom, "geoms"):
        return [p for g in geom.geoms for p in areal_parts(g)]
    return []


def load_map_polygons(dataroot: str | Path, location: str) -> MapPolygons:
    """Every polygon of the static classes' map layers (``NUSCENES_MAP_LAYERS``) of ``location``.

    Reads the map expansion file (v1.3) as nuscenes-devkit's ``NuScenesMap.extract_polygon`` does (the same
    coordinates, holes without points dropped) without importing the devkit's plotting stack. Holes are
    kept; invalid polygons are repaired with ``shapely.make_valid`` (PON drops them). A missing map file is
    an error; missing or empty layers are warnings (their class is all 0).
    """
    file_key(location, source=Path(dataroot) / "maps" / "expansion", field="log location (a map name)")
    path = Path(dataroot) / "maps" / "expansion" / f"{location}.json"
    hint = f"download the nuScenes map expansion v1.3 into {path.parent}"
    if not path.is_file():
        raise DataError(f"the map expansion file of {location!r} does not exist", path=path, hint=hint)
    try:
        with open(path) as f:
            layers = json.load(f)
        if str(layers.get("version", "1.0")) < "1.3":
            raise ValueError(f"map version {layers.get('version', '1.0')!r} is older than 1.3")
        polygons = _layer_polygons(layers, path)
    # a JSONDecodeError is a ValueError; records of the wrong shape raise the others
    except (ValueError, KeyError, TypeError, IndexError, AttributeError) as err:
        raise DataError(f"the map expansion file is malformed ({type(err).__name__}: {err})", path=path,
                        hint=f"replace it: {hint}") from err  # fmt: skip
    return MapPolygons(location, polygons)


def _layer_polygons(layers: dict, path: Path) -> dict[str, list[shapely.Polygon]]:
    nodes = {n["token"]: (n["x"], n["y"]) for n in layers["node"]}
    polygon_records = {p["token"]: p for p in layers["polygon"]}

    def extract(token: str) -> shapely.Polygon:  # NuScenesMapExplorer.extract_polygon
        record = polygon_records[token]
        exterior = [nodes[t] for t in record["exterior_node_tokens"]]
        holes = [[nodes[t] for t in hole["node_tokens"]] for hole in record["holes"]]
        return shapely.Polygon(exterior, [h for h in holes if len(h) > 0])

    polygons: dict[str, list[shapely.Polygon]] = {}
    for name in STATIC_CLASSES:
        layer = NUSCENES_MAP_LAYERS[name]
        records = layers.get(layer)
        tokens = [
            t
            for r in records or []
            for t in (r["polygon_tokens"] if "polygon_tokens" in r else [r["polygon_token"]])
        ]
        polys = [p for t in tokens for p in areal_parts(extract(t))]
        polygons[name] = polys
        if records is None:
            log.warning("map %s has no layer %r: %s labels are all 0", path, layer, name)
        elif not polys:
            log.warning("map layer %r of %s is empty: %s labels are all 0", layer, path, name)
    return polygons

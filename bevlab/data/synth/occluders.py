"""Static occluders of a town as upright boxes: buildings, walls, trees and optionally street furniture.

Buildings stand along the blocks, trees along the streets and in parks. Street furniture is lamp posts, sign
posts and plates, bollards and bins at the kerb, and hedges at the back of the walkways.

Occluder ``Boxes.name`` is one of ``OCCLUDER_KINDS``. They are not annotated (nuScenes and Argoverse 2 do not
annotate buildings, trees or street furniture) but they block the camera and the LiDAR, so the BEV labels have
occluded regions; standing next to the classes, their pixels smear across them when an image is warped onto
the ground.
"""

from __future__ import annotations

import numpy as np
import shapely
from shapely.geometry import Polygon
from shapely.geometry.polygon import orient

from bevlab.data.synth import polyline as pl
from bevlab.data.synth.boxes import Boxes

OCCLUDER_KINDS = (
    "building",
    "wall",
    "tree_trunk",
    "tree_crown",
    "lamp_post",
    "lamp_head",
    "sign_post",
    "sign",
    "bollard",
    "bin",
    "hedge",
)
SOLID_KINDS = ("building", "wall", "tree_trunk", "lamp_post", "sign_post", "bollard", "bin", "hedge")
"""Occluders that stand on the ground (objects are placed clear of them)."""
_SIGN_COLOURS = np.array([[0.80, 0.10, 0.10], [0.10, 0.25, 0.65], [0.92, 0.92, 0.90], [0.10, 0.45, 0.25]])

_BUILDING_COLOURS = np.array(
    [
        [0.72, 0.66, 0.58],
        [0.60, 0.58, 0.56],
        [0.55, 0.36, 0.28],
        [0.80, 0.78, 0.72],
        [0.45, 0.47, 0.52],
        [0.70, 0.55, 0.42],
        [0.85, 0.82, 0.74],
        [0.50, 0.42, 0.38],
    ]
)


class _Placer:
    def __init__(self) -> None:
        self.centers, self.sizes, self.yaws, self.names, self.colors = [], [], [], [], []

    def add(self, center_xy, width, length, z0, height, yaw, name, color) -> None:
        self.centers.append([center_xy[0], center_xy[1], z0 + height / 2])
        self.sizes.append([width, length, height])
        self.yaws.append(yaw)
        self.names.append(name)
        self.colors.append(color)

    def boxes(self) -> Boxes:
        if not self.yaws:
            return Boxes.empty()
        return Boxes(
            np.array(self.centers),
            np.array(self.sizes),
            np.array(self.yaws),
            np.array(self.names),
            np.array(self.colors),
        )


def _tree(placer: _Placer, xy: np.ndarray, rng: np.random.Generator) -> None:
    base = rng.uniform(2.2, 3.2)
    crown_w, crown_h = rng.uniform(2.5, 5.0), rng.uniform(2.5, 5.0)
    yaw = rng.uniform(0, np.pi / 2)
    trunk = np.array([0.42, 0.30, 0.20]) * rng.uniform(0.8, 1.1)
    crown = np.array([0.20, 0.42, 0.16]) * rng.uniform(0.7, 1.25)
    w = rng.uniform(0.3, 0.45)
    placer.add(xy, w, w, 0.0, base + 0.3, yaw, "tree_trunk", trunk)
    placer.add(xy, crown_w, crown_w * rng.uniform(0.8, 1.2), base, crown_h, yaw, "tree_crown", crown)


def _rings(poly: Polygon) -> list[np.ndarray]:
    """Every ring of ``poly`` (exterior and holes), resampled every 0.5 m, with the polygon on its left."""
    poly = orient(poly)
    return [pl.resample(np.asarray(r.coords), 0.5) for r in (poly.exterior, *poly.interiors)]


def _edges(poly: Polygon, min_length: float) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """Straight pieces ``(start, unit direction, length)`` of the rings (polygon on the left)."""
    out = []
    for ring in (
        np.asarray(r.coords)
        for r in (orient(poly.simplify(0.8)).exterior, *orient(poly.simplify(0.8)).interiors)
    ):
        for a, b in zip(ring[:-1], ring[1:], strict=True):
            length = float(np.linalg.norm(b - a))
            if length >= min_length:
                out.append((a, (b - a) / length, length))
    return out


def _buildings(placer: _Placer, block: Polygon, style: dict, rng: np.random.Generator) -> None:
    """Buildings fronting every ring of the block, on chords of the ring (so curved blocks work too)."""
    inner = block.buffer(-style["setback"] * rng.uniform(0.7, 1.3))
    for part in getattr(inner, "geoms", [inner]):
        if part.is_empty or part.area < 60:
            continue
        placed: list[Polygon] = []
        for ring in _rings(part):
            s = pl.arc_length(ring)
            pos = rng.uniform(0.0, 4.0)
            while pos < s[-1] - 5.0:
                front = min(rng.uniform(9.0, 30.0), s[-1] - pos)
                a, b = pl.at(ring, np.array([pos, pos + front]), s)
                chord = float(np.linalg.norm(b - a))
                if chord < 5.0:
                    pos += 2.0
                    continue
                e = (b - a) / chord
                m = np.array([-e[1], e[0]])  # into the block
                height = float(np.clip(rng.lognormal(np.log(style["building_height"]), 0.45), 3.5, 45.0))
                done = False
                for inset in (0.1, 0.8, 2.0):
                    for depth in (rng.uniform(9.0, 24.0), 7.0):
                        a0 = a + m * inset
                        rect = Polygon([a0, a0 + e * chord, a0 + e * chord + m * depth, a0 + m * depth])
                        if part.contains(rect) and not any(rect.intersects(p) for p in placed):
                            placed.append(rect)
                            centre = np.asarray(rect.centroid.coords)[0]
                            colour = _BUILDING_COLOURS[rng.integers(len(_BUILDING_COLOURS))] * rng.uniform(
                                0.85, 1.1
                            )
                            placer.add(
                                centre,
                                depth,
                                chord,
                                0.0,
                                height,
                                float(np.arctan2(e[1], e[0])),
                                "building",
                                colour.clip(0, 1),
                            )
                            done = True
                            break
                    if done:
                        break
                pos += front + (rng.uniform(1.0, 9.0) if done else 2.0)


def _walls(placer: _Placer, block: Polygon, p_wall: float, rng: np.random.Generator) -> None:
    inner = block.buffer(-0.45)
    for part in getattr(inner, "geoms", [inner]):
        if part.is_empty:
            continue
        for start, e, length in _edges(part, 8.0):
            if rng.random() > p_wall:
                continue
            a, b = rng.uniform(0.5, 2.0), length - rng.uniform(0.5, 2.0)
            if b - a < 5.0:
                continue
            centre = start + e * (a + b) / 2
            grey = rng.uniform(0.45, 0.75)
            placer.add(
                centre,
                0.25,
                b - a,
                0.0,
                rng.uniform(1.2, 2.6),
                float(np.arctan2(e[1], e[0])),
                "wall",
                np.array([grey, grey * 0.97, grey * 0.92]),
            )


def _park(placer: _Placer, block: Polygon, rng: np.random.Generator) -> None:
    inner = block.buffer(-2.0)
    if inner.is_empty:
        return
    x0, y0, x1, y1 = inner.bounds
    n = int(inner.area / 260)
    pts = rng.uniform([x0, y0], [x1, y1], size=(n * 3, 2))
    pts = pts[shapely.contains_xy(inner, pts[:, 0], pts[:, 1])]
    kept: list[np.ndarray] = []
    for p in pts:
        if len(kept) >= n:
            break
        if all(np.hypot(*(p - q)) > 5.0 for q in kept[-60:]):
            kept.append(p)
            _tree(placer, p, rng)


def _street_trees(placer: _Placer, location, rng: np.random.Generator) -> None:
    drivable = location.drivable.buffer(1.5)
    crossings = [Polygon(q).buffer(2.0) for q in location.crossings]
    for road in location.roads:
        s = pl.arc_length(road.centerline)
        for side, width in ((1.0, road.left_width), (-1.0, road.right_width)):
            if rng.random() > location.style["p_street_trees"]:
                continue
            pos = road.s_start + rng.uniform(2, 8)
            while pos < road.s_end - 2:
                p = pl.at(road.centerline, np.array([pos - 0.5, pos + 0.5]), s)
                t = (p[1] - p[0]) / np.linalg.norm(p[1] - p[0])
                xy = p.mean(0) + side * np.array([-t[1], t[0]]) * (width + location.walk_width - 0.6)
                pt = shapely.points(xy)
                if not drivable.contains(pt) and not any(c.contains(pt) for c in crossings):
                    _tree(placer, xy, rng)
                pos += rng.uniform(8.0, 18.0)


def _along_kerbs(location, rng: np.random.Generator, gap: tuple[float, float], offset: float, keep_out):
    """Yield points ``(xy, t, side)`` along each road side, ``offset`` metres outside the road's edge.

    Consecutive points are a uniform draw from the ``gap`` range (metres) apart. ``t`` is the unit a -> b
    direction of the road, ``side`` +1 on its left and -1 on its right; points in ``keep_out`` are skipped.
    """
    for road in location.roads:
        s = pl.arc_length(road.centerline)
        for side, width in ((1.0, road.left_width), (-1.0, road.right_width)):
            pos = road.s_start + rng.uniform(0.5, gap[1])
            while pos < road.s_end - 1.0:
                p = pl.at(road.centerline, np.array([pos - 0.5, pos + 0.5]), s)
                t = (p[1] - p[0]) / np.linalg.norm(p[1] - p[0])
                xy = p.mean(0) + side * np.array([-t[1], t[0]]) * (width + offset)
                if not keep_out.contains(shapely.points(xy)):
                    yield xy, t, side
                pos += rng.uniform(*gap)


def _street_furniture(placer: _Placer, location, rng: np.random.Generator, density: float) -> None:
    """Lamp posts, sign posts, bins at the kerb, bollards at crossings and hedges behind the walkways.

    The kerb-side ones stand 0.35-0.5 m outside the road's edge. ``density`` scales them all: at 1, a lamp
    post every 22-35 m of road side.
    """
    drivable = location.drivable
    crossings = [Polygon(q) for q in location.crossings]
    keep_out = shapely.union_all([drivable.buffer(0.2), *[c.buffer(1.0) for c in crossings]])
    shapely.prepare(keep_out)
    grey = lambda: np.array([0.42, 0.43, 0.45]) * rng.uniform(0.8, 1.2)
    scale = 1.0 / max(density, 1e-6)
    for xy, t, side in _along_kerbs(location, rng, (22.0 * scale, 35.0 * scale), 0.45, keep_out):
        height = rng.uniform(6.0, 8.5)
        yaw = float(np.arctan2(t[1], t[0]))
        placer.add(xy, 0.2, 0.2, 0.0, height, yaw, "lamp_post", grey())
        arm = xy - side * np.array([-t[1], t[0]]) * 0.9  # the head hangs over the kerb
        placer.add(arm, 1.6, 0.3, height - 0.25, 0.25, yaw, "lamp_head", np.array([0.75, 0.75, 0.72]))
    for xy, t, side in _along_kerbs(location, rng, (30.0 * scale, 90.0 * scale), 0.35, keep_out):
        yaw = float(np.arctan2(t[1], t[0]))
        if rng.random() < 0.6:  # a sign: a post and a plate facing the traffic
            height = rng.uniform(2.1, 2.8)
            placer.add(xy, 0.08, 0.08, 0.0, height, yaw, "sign_post", grey())
            size = rng.uniform(0.5, 0.9)
            colour = _SIGN_COLOURS[rng.integers(len(_SIGN_COLOURS))]
            placer.add(xy, size, 0.05, height - 0.1, size, yaw, "sign", colour)
        else:
            colour = np.array([0.20, 0.32, 0.22]) if rng.random() < 0.5 else np.array([0.30, 0.30, 0.32])
            placer.add(xy + side * np.array([-t[1], t[0]]) * 0.1, 0.55, 0.55, 0.0, 1.0, yaw, "bin", colour)
    for quad in location.crossings:  # bollards at both ends of each kerb line of the crossing
        if rng.random() > 0.5 * density:
            continue
        across = (quad[3] - quad[0]) / max(np.linalg.norm(quad[3] - quad[0]), 1e-9)
        along = (quad[1] - quad[0]) / max(np.linalg.norm(quad[1] - quad[0]), 1e-9)
        yaw = float(np.arctan2(along[1], along[0]))
        for kerb, out in ((quad[:2], -across), (quad[2:], across)):
            for end, direction in ((kerb[0], -along), (kerb[1], along)):
                for j in range(int(rng.integers(1, 4))):
                    xy = end + direction * (0.6 + 1.3 * j) + out * 0.35
                    placer.add(
                        xy, 0.2, 0.2, 0.0, rng.uniform(0.8, 1.0), yaw, "bollard", np.array([0.2, 0.2, 0.22])
                    )
    if location.walk_width > 0:
        walk = location.static["walkway"]
        for road in location.roads:
            s = pl.arc_length(road.centerline)
            for side, width in ((1.0, road.left_width), (-1.0, road.right_width)):
                if rng.random() > 0.35 * density:
                    continue
                pos = road.s_start + rng.uniform(0.0, 10.0)
                while pos < road.s_end - 3.0:
                    length = rng.uniform(3.0, 12.0)
                    a, b = pl.at(road.centerline, np.array([pos, min(pos + length, road.s_end)]), s)
                    t = (b - a) / max(np.linalg.norm(b - a), 1e-9)
                    depth = rng.uniform(0.6, 1.0)
                    xy = (a + b) / 2 + side * np.array([-t[1], t[0]]) * (
                        width + location.walk_width + 0.1 + depth / 2
                    )
                    if not walk.contains(shapely.points(xy)) and not keep_out.contains(shapely.points(xy)):
                        colour = np.array([0.18, 0.36, 0.14]) * rng.uniform(0.75, 1.2)
                        placer.add(
                            xy,
                            depth,
                            float(np.linalg.norm(b - a)),
                            0.0,
                            rng.uniform(0.7, 1.4),
                            float(np.arctan2(t[1], t[0])),
                            "hedge",
                            colour,
                        )
                    pos += length + rng.uniform(2.0, 15.0)


def place_occluders(
    location, blocks: list[Polygon], rng: np.random.Generator, roadside: float = 0.0
) -> Boxes:
    """Buildings, walls and trees of a town, and its street furniture when ``roadside > 0``.

    Args:
        location: the town (a ``layout.Location``); its ``style`` sets the densities.
        blocks: the areas outside the walkways and car parks, where buildings, walls and parks go.
        rng: the stream every random choice is drawn from.
        roadside: density of the street furniture (``_street_furniture``); 0 for none.

    Returns:
        The occluders, ``name`` one of ``OCCLUDER_KINDS`` and ``ident`` their index.
    """
    placer = _Placer()
    style = location.style
    for block in blocks:
        if block.area < 150:
            continue
        kind = rng.random()
        if kind < style["p_park"] and not block.interiors:  # the block around the town is never a park
            _park(placer, block, rng)
            _walls(placer, block, style["p_wall"] * 0.5, rng)
        elif kind < style["p_park"] + 0.08 and not block.interiors:
            _walls(placer, block, style["p_wall"] * 2, rng)
        else:
            _walls(placer, block, style["p_wall"], rng)
            _buildings(placer, block, style, rng)
    _street_trees(placer, location, rng)
    if roadside > 0:
        _street_furniture(placer, location, rng, roadside)
    boxes = placer.boxes()
    boxes.ident = np.arange(len(boxes), dtype=np.int64)
    return boxes

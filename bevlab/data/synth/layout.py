"""The static town of one location: road network, map polygons per class, lane graph, car parks.

A town is a jittered lattice of junctions joined by straight or curved roads (some lattice edges removed),
with 1-2 lanes per direction, optional parking strips, walkways around every block, pedestrian crossings at
junction arms and mid-block, car parks with driveways. All geometry is in world metres (the nuScenes global /
Argoverse 2 city frame, ground at z = 0). Singapore locations drive on the left, Boston on the right.

Class geometry (``Location.static``, keys = ``bevlab.data.protocol.STATIC_CLASSES``): ``lane`` (lanes of road
segments) within ``road_segment`` (segments and junctions, parking strips included) within ``drivable_area``
(road segments, car parks and driveways); ``ped_crossing`` quads inside the drivable area; ``walkway`` bands
around the roads (outside the drivable area); ``carpark`` rectangles.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import shapely
from shapely.geometry import MultiPolygon, Polygon, box
from shapely.geometry.polygon import orient
from shapely.ops import unary_union

from bevlab.data.synth import polyline as pl
from bevlab.data.synth.boxes import Boxes
from bevlab.data.synth.presets import SynthParams

LOCATIONS: tuple[str, ...] = (
    "singapore-onenorth",
    "singapore-hollandvillage",
    "singapore-queenstown",
    "boston-seaport",
)
"""nuscenes-devkit's four map names (NuScenesMap asserts them)."""
AV2_CITIES: dict[str, str] = {
    "singapore-onenorth": "PIT",
    "singapore-hollandvillage": "WDC",
    "singapore-queenstown": "MIA",
    "boston-seaport": "ATX",
}
"""Argoverse 2 city code used for each location's logs."""
ORIGIN_MARGIN = 200.0
"""World coordinates of a town start this far from 0 (nuScenes maps have positive coordinates)."""


@dataclass
class Road:
    """A road from junction a = ``nodes[0]`` to junction b = ``nodes[1]``, in world metres.

    Offsets across it are metres to the left of the a -> b centreline (negative: to the right).
    """

    index: int
    nodes: tuple[int, int]
    centerline: np.ndarray
    """``(n, 2)`` dense polyline from junction a to junction b."""
    lanes: int
    """Lanes per direction."""
    lane_width: float
    parking: tuple[bool, bool]
    """Parking strip on the (left, right) side."""
    parking_width: float
    s_start: float = 0.0
    """Arc length where the road segment begins (end of junction a)."""
    s_end: float = 0.0
    """Arc length where the road segment ends (start of junction b)."""

    @property
    def length(self) -> float:
        """Arc length of the whole centreline, junction centre to junction centre (metres)."""
        return float(pl.arc_length(self.centerline)[-1])

    @property
    def left_width(self) -> float:
        """Paved width left of the a -> b centreline: its lanes plus any parking strip (metres)."""
        return self.lanes * self.lane_width + (self.parking_width if self.parking[0] else 0.0)

    @property
    def right_width(self) -> float:
        """Paved width right of the a -> b centreline: its lanes plus any parking strip (metres)."""
        return self.lanes * self.lane_width + (self.parking_width if self.parking[1] else 0.0)

    def lane_offset(self, direction: int, k: int, left_hand: bool) -> float:
        """Offset of a lane's centre line from the a -> b centreline (metres, positive to the left).

        Args:
            direction: direction of travel, +1 for a -> b, -1 for b -> a.
            k: lane index, 0 next to the centre line.
            left_hand: traffic drives on the left (Singapore), not the right (Boston).

        Returns:
            The signed offset, as ``polyline.offset`` takes it.
        """
        side = -1.0 if (direction > 0) != left_hand else 1.0
        return side * (k + 0.5) * self.lane_width

    def segment_line(self) -> np.ndarray:
        """``(m, 2)`` centreline between the junctions, arc lengths ``s_start`` to ``s_end``."""
        return pl.substring(self.centerline, self.s_start, self.s_end)


@dataclass
class Junction:
    """Where the ``arms`` meet at lattice node ``node``; their segments start ``radius`` m from ``center``."""

    node: int
    center: np.ndarray
    radius: float
    arms: list[tuple[int, int]]
    """``(road index, end)``: end 0 if the road starts here, 1 if it ends here."""
    polygon: Polygon | None = None


@dataclass
class Carpark:
    """A rectangular car park beside a road, reached by a driveway (metres; ``width`` along the road)."""

    polygon: Polygon
    origin: np.ndarray
    """Centre of the edge facing the road."""
    along: np.ndarray
    """Unit vector along the road-facing edge."""
    inward: np.ndarray
    """Unit vector from the road into the car park."""
    width: float
    depth: float
    bays: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    """``(m, 2)`` centres of parking bays (5.2 m deep, 2.6 m wide, cars parked along ``inward``)."""
    bay_lines: list[np.ndarray] = field(default_factory=list)
    """Painted bay separators, each ``(2, 2)``."""


@dataclass
class LanePiece:
    """One lane of a road segment in its direction of travel."""

    road: int
    direction: int
    k: int
    centerline: np.ndarray
    """``(n, 2)`` in the direction of travel."""
    polygon: Polygon
    left_boundary: np.ndarray
    right_boundary: np.ndarray
    """Lane edges, ``(n, 2)`` each, in the direction of travel."""


@dataclass
class Marking:
    """A painted line along road segment ``road`` (its road index), as in the nuScenes divider layers."""

    line: np.ndarray
    """``(n, 2)`` polyline."""
    kind: str
    """``road_divider`` (centre line) or ``lane_divider`` (between lanes, or lane edge next to parking)."""
    paint: str
    """``solid_white``, ``dashed_white``, ``double_yellow``."""
    road: int


@dataclass
class Location:
    """One town. See the module docstring for the class geometry."""

    name: str
    index: int
    left_hand: bool
    extent: tuple[float, float, float, float]
    """``(x_min, y_min, x_max, y_max)`` of the town, world metres."""
    roads: list[Road]
    junctions: list[Junction]
    lanes: list[LanePiece]
    segments: list[tuple[Polygon, bool, int]]
    """Road-segment polygons: ``(polygon, is_intersection, road or junction index)``."""
    crossings: list[np.ndarray]
    """Pedestrian crossings, quads ``(4, 2)`` counter-clockwise; edges 0-1 and 2-3 run along the road at its
    kerbs, edges 1-2 and 3-0 across it."""
    crossing_roads: list[int]
    walkways: list[Polygon]
    carparks: list[Carpark]
    driveways: list[Polygon]
    markings: list[Marking]
    drivable: MultiPolygon
    walk_width: float
    style: dict[str, float]
    """Per-location look: colours, building heights, densities (drawn once per location)."""
    static: dict[str, MultiPolygon] = field(default_factory=dict)
    occluders: Boxes = field(default_factory=Boxes.empty)
    """Buildings, walls, tree trunks and crowns (``occluders.place_occluders``)."""

    @property
    def canvas_edge(self) -> tuple[float, float]:
        """The nuScenes map canvas size ``(x, y)`` in metres from the world origin: the town plus a margin."""
        return (
            float(np.ceil(self.extent[2] + ORIGIN_MARGIN)),
            float(np.ceil(self.extent[3] + ORIGIN_MARGIN)),
        )

    def lane_pieces_from(self, node: int) -> list[int]:
        """Indices of lane pieces whose travel starts at junction ``node``."""
        out = []
        for i, lane in enumerate(self.lanes):
            a, b = self.roads[lane.road].nodes
            if (a if lane.direction > 0 else b) == node:
                out.append(i)
        return out

    def lane_end_node(self, piece: int) -> int:
        """The junction (node index) where travel along lane piece ``piece`` ends."""
        lane = self.lanes[piece]
        a, b = self.roads[lane.road].nodes
        return b if lane.direction > 0 else a


def _as_multi(geom) -> MultiPolygon:
    polys = [g for g in getattr(geom, "geoms", [geom]) if isinstance(g, Polygon) and not g.is_empty]
    return MultiPolygon(polys)


def _polygons(geom) -> list[Polygon]:
    return [g for g in getattr(geom, "geoms", [geom]) if isinstance(g, Polygon) and g.area > 1e-6]


GRID = 0.001
"""Map coordinates are snapped to this grid (m), so the written maps (3 decimals) equal the ground truth."""


def snap(geom):
    """``geom`` simplified by 1 cm and snapped to ``GRID`` (a Polygon stays a Polygon: its largest part)."""
    out = shapely.set_precision(geom.simplify(0.01), GRID)
    if isinstance(geom, Polygon) and not isinstance(out, Polygon):
        out = max(_polygons(out), key=lambda p: p.area)
    return out


# network
def _lattice(
    params: SynthParams, rng: np.random.Generator, p_remove: float = 0.22
) -> tuple[np.ndarray, list[tuple[int, int]]]:
    """Junction positions ``(n, 2)`` of a jittered lattice and the roads (index pairs) kept between them."""
    nx = int(rng.integers(params.blocks[0], params.blocks[1] + 1))
    ny = int(np.clip(nx + rng.integers(-1, 2), params.blocks[0], params.blocks[1]))
    lo, hi = params.block_size
    xs = np.concatenate([[0.0], np.cumsum(rng.uniform(lo, hi, nx - 1))])
    ys = np.concatenate([[0.0], np.cumsum(rng.uniform(lo, hi, ny - 1))])
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    jitter = rng.normal(0.0, 0.06 * lo, size=(nx, ny, 2)).clip(-0.12 * lo, 0.12 * lo)
    nodes = np.stack([gx, gy], -1) + jitter
    nodes = nodes.reshape(-1, 2)
    idx = lambda i, j: i * ny + j
    edges = [(idx(i, j), idx(i + 1, j)) for i in range(nx - 1) for j in range(ny)]
    edges += [(idx(i, j), idx(i, j + 1)) for i in range(nx) for j in range(ny - 1)]
    boundary = {e for e in edges if _on_boundary(e, nx, ny)}
    # remove some interior edges, keeping every junction at degree >= 2 and the network connected
    order = rng.permutation(len(edges))
    keep = set(edges)
    for k in order:
        e = edges[k]
        if e in boundary or rng.random() > p_remove:
            continue
        trial = keep - {e}
        deg = np.bincount(np.array(list(trial)).ravel(), minlength=len(nodes))
        if deg[e[0]] >= 2 and deg[e[1]] >= 2 and _connected(trial, len(nodes)):
            keep = trial
    return nodes, sorted(keep)


def _on_boundary(e: tuple[int, int], nx: int, ny: int) -> bool:
    (i0, j0), (i1, j1) = divmod(e[0], ny), divmod(e[1], ny)
    return (i0 == i1 and i0 in (0, nx - 1)) or (j0 == j1 and j0 in (0, ny - 1))


def _connected(edges: set[tuple[int, int]], n: int) -> bool:
    adj: dict[int, list[int]] = {i: [] for i in range(n)}
    for a, b in edges:
        adj[a].append(b)
        adj[b].append(a)
    seen, stack = {0}, [0]
    while stack:
        for m in adj[stack.pop()]:
            if m not in seen:
                seen.add(m)
                stack.append(m)
    return len(seen) == n


def _roads(
    nodes: np.ndarray, edges: list[tuple[int, int]], rng: np.random.Generator, style: dict
) -> list[Road]:
    roads = []
    for i, (a, b) in enumerate(edges):
        p0, p2 = nodes[a], nodes[b]
        length = float(np.linalg.norm(p2 - p0))
        if rng.random() < style["p_curve"]:
            normal = np.array([-(p2 - p0)[1], (p2 - p0)[0]]) / length
            bend = rng.choice([-1, 1]) * rng.uniform(*style.get("bend", (0.12, 0.32))) * length
            line = pl.bezier(p0, (p0 + p2) / 2 + bend * normal, p2, n=128)
        else:
            line = np.stack([p0, p2])
        line = pl.resample(line, 0.5)
        if "p_three_lanes" in style:  # varied: 1-3 lanes per direction
            u = rng.random()
            lanes = (
                3
                if u < style["p_three_lanes"]
                else 2
                if u < style["p_three_lanes"] + style["p_two_lanes"]
                else 1
            )
        else:
            lanes = 2 if rng.random() < style["p_two_lanes"] else 1
        roads.append(
            Road(
                index=i,
                nodes=(a, b),
                centerline=line,
                lanes=lanes,
                lane_width=float(rng.uniform(*style.get("lane_width", (3.0, 3.6)))),
                parking=(bool(rng.random() < style["p_parking"]), bool(rng.random() < style["p_parking"])),
                parking_width=float(rng.uniform(2.2, 2.6)),
            )
        )
    return roads


def _junctions(nodes: np.ndarray, roads: list[Road], corner: float) -> list[Junction]:
    junctions = [Junction(node=i, center=nodes[i], radius=0.0, arms=[]) for i in range(len(nodes))]
    for road in roads:
        junctions[road.nodes[0]].arms.append((road.index, 0))
        junctions[road.nodes[1]].arms.append((road.index, 1))
    for j in junctions:
        widest = max(max(roads[r].left_width, roads[r].right_width) for r, _ in j.arms)
        j.radius = widest + corner + 1.0
    for road in roads:
        road.s_start = junctions[road.nodes[0]].radius
        road.s_end = road.length - junctions[road.nodes[1]].radius
    for j in junctions:
        arms = []
        for r, end in j.arms:
            road = roads[r]
            s0, s1 = (0.0, j.radius + 0.05) if end == 0 else (road.length - j.radius - 0.05, road.length)
            arms.append(pl.band(pl.substring(road.centerline, s0, s1), road.left_width, -road.right_width))
        merged = unary_union(arms).buffer(corner, join_style="round").buffer(-corner, join_style="round")
        j.polygon = snap(max(_polygons(merged), key=lambda p: p.area))
    return junctions


def _lanes(roads: list[Road], left_hand: bool) -> list[LanePiece]:
    pieces = []
    for road in roads:
        seg = road.segment_line()
        for direction in (1, -1):
            for k in range(road.lanes):
                off = road.lane_offset(direction, k, left_hand)
                half = road.lane_width / 2
                centre = pl.offset(seg, off)
                left, right = pl.offset(seg, off + half), pl.offset(seg, off - half)
                if direction < 0:  # travel b -> a: reverse, and the a->b left edge becomes the right edge
                    centre, left, right = centre[::-1], right[::-1], left[::-1]
                poly = snap(Polygon(np.concatenate([left, right[::-1]])).buffer(0))
                pieces.append(LanePiece(road.index, direction, k, centre, poly, left, right))
    return pieces


def _markings(roads: list[Road], style: dict) -> list[Marking]:
    out = []
    centre_paint = "double_yellow" if style["us_paint"] else "solid_white"
    for road in roads:
        seg = road.segment_line()
        out.append(Marking(seg, "road_divider", centre_paint, road.index))
        for k in range(1, road.lanes):
            for side in (1.0, -1.0):
                out.append(
                    Marking(
                        pl.offset(seg, side * k * road.lane_width), "lane_divider", "dashed_white", road.index
                    )
                )
        for side, has in ((1.0, road.parking[0]), (-1.0, road.parking[1])):
            if has:
                out.append(
                    Marking(
                        pl.offset(seg, side * road.lanes * road.lane_width),
                        "lane_divider",
                        "solid_white",
                        road.index,
                    )
                )
    return out


def _crossing_quad(road: Road, s0: float, s1: float) -> np.ndarray:
    """The pedestrian crossing over ``road`` between arc lengths ``s0`` and ``s1``: a quad ``(4, 2)``.

    The quad is counter-clockwise: edges 0-1 and 2-3 run along the road (at its right and left kerbs),
    edges 3-0 (at ``s0``) and 1-2 (at ``s1``) across it, kerb to kerb. Corners are snapped to ``GRID``.
    """
    s = pl.arc_length(road.centerline)
    pts = pl.at(road.centerline, np.array([s0, s1]), s)
    t = pts[1] - pts[0]
    t = t / np.linalg.norm(t)
    n = np.array([-t[1], t[0]])
    left, right = road.left_width, road.right_width
    quad = np.array([pts[0] - right * n, pts[1] - right * n, pts[1] + left * n, pts[0] + left * n])
    return np.round(quad / GRID) * GRID


def _crossings(
    roads: list[Road], rng: np.random.Generator, style: dict
) -> tuple[list[np.ndarray], list[int]]:
    quads, owners = [], []
    for road in roads:
        for end in (0, 1):
            if rng.random() < style["p_crossing"]:
                w = rng.uniform(3.0, 5.0)
                s0 = road.s_start + 1.0 if end == 0 else road.s_end - 1.0 - w
                quads.append(_crossing_quad(road, s0, s0 + w))
                owners.append(road.index)
        if road.s_end - road.s_start > 70 and rng.random() < style["p_midblock"]:
            mid = (road.s_start + road.s_end) / 2 + rng.uniform(-10, 10)
            quads.append(_crossing_quad(road, mid - 2.0, mid + 2.0))
            owners.append(road.index)
    return quads, owners


def _carparks(
    roads: list[Road], blocks, walk_width: float, rng: np.random.Generator, count: int
) -> tuple[list[Carpark], list[Polygon]]:
    carparks: list[Carpark] = []
    driveways: list[Polygon] = []
    free = blocks.buffer(-0.2)
    for _ in range(count * 8):
        if len(carparks) >= count:
            break
        road = roads[int(rng.integers(len(roads)))]
        if road.s_end - road.s_start < 50:
            continue
        side = float(rng.choice([1.0, -1.0]))
        s_mid = rng.uniform(road.s_start + 22, road.s_end - 22)
        s = pl.arc_length(road.centerline)
        p = pl.at(road.centerline, np.array([s_mid - 1, s_mid, s_mid + 1]), s)
        t = (p[2] - p[0]) / np.linalg.norm(p[2] - p[0])
        n = side * np.array([-t[1], t[0]])  # outward, towards the car park
        edge = road.left_width if side > 0 else road.right_width
        width, depth = rng.uniform(26, 46), rng.uniform(18, 32)
        d0 = edge + walk_width + 0.3
        origin = p[1] + d0 * n
        corners = [
            origin - t * width / 2,
            origin + t * width / 2,
            origin + t * width / 2 + n * depth,
            origin - t * width / 2 + n * depth,
        ]
        rect = snap(orient(Polygon(corners)))
        if not free.contains(rect) or any(rect.distance(c.polygon) < 6 for c in carparks):
            continue
        carpark = Carpark(rect, origin, t, n, float(width), float(depth))
        _bays(carpark)
        carparks.append(carpark)
        dw = [
            p[1] + (edge - 0.3) * n - 3.2 * t,
            p[1] + (edge - 0.3) * n + 3.2 * t,
            origin + 0.5 * n + 3.2 * t,
            origin + 0.5 * n - 3.2 * t,
        ]
        driveways.append(snap(orient(Polygon(dw))))
    return carparks, driveways


def _bays(cp: Carpark, bay_w: float = 2.6, bay_d: float = 5.2) -> None:
    centres, lines = [], []
    rows = [cp.depth - bay_d / 2]
    if cp.depth >= 2 * bay_d + 6.0:
        rows.append(bay_d / 2)
    n_bays = int((cp.width - 1.0) // bay_w)
    u0 = -n_bays * bay_w / 2
    for v in rows:
        for i in range(n_bays):
            u = u0 + (i + 0.5) * bay_w
            if v < cp.depth / 2 and abs(u) < 4.5:
                continue  # the driveway enters here
            centres.append(cp.origin + u * cp.along + v * cp.inward)
        for i in range(n_bays + 1):
            u = u0 + i * bay_w
            if v < cp.depth / 2 and abs(u) < 4.0:
                continue
            a = cp.origin + u * cp.along + (v - bay_d / 2) * cp.inward
            lines.append(np.stack([a, a + bay_d * cp.inward]))
    cp.bays = np.array(centres).reshape(-1, 2)
    cp.bay_lines = lines


# build
def _style(rng: np.random.Generator, name: str) -> dict:
    return {
        "p_curve": rng.uniform(0.25, 0.5),
        "p_two_lanes": rng.uniform(0.25, 0.5),
        "p_parking": rng.uniform(0.2, 0.5),
        "p_crossing": rng.uniform(0.45, 0.8),
        "p_midblock": rng.uniform(0.2, 0.5),
        "corner": rng.uniform(3.0, 6.0),
        "walk_width": rng.uniform(2.2, 4.0),
        "carparks_per_block": rng.uniform(0.2, 0.45),
        "us_paint": float(name.startswith("boston")),
        "building_height": rng.uniform(8.0, 20.0),
        "setback": rng.uniform(1.0, 3.5),
        "p_wall": rng.uniform(0.1, 0.35),
        "p_street_trees": rng.uniform(0.3, 0.7),
        "p_park": rng.uniform(0.1, 0.25),
        "asphalt": rng.uniform(0.22, 0.34),
        "walkway_tint": rng.uniform(-0.06, 0.06),
        "terrain_green": rng.uniform(0.0, 1.0),
    }


def _varied_style(rng: np.random.Generator) -> dict:
    """The ``varied`` layout's wider ranges (drawn after, and overriding, ``_style``)."""
    return {
        "p_curve": rng.uniform(0.4, 0.7),
        "bend": (0.1, 0.4),
        "p_two_lanes": rng.uniform(0.3, 0.45),
        "p_three_lanes": rng.uniform(0.05, 0.15),
        "lane_width": (2.8, 3.9),
        "p_parking": rng.uniform(0.35, 0.7),
        "p_crossing": rng.uniform(0.5, 0.85),
        "p_midblock": rng.uniform(0.3, 0.6),
        "corner": rng.uniform(2.0, 8.0),
        "walk_width": rng.uniform(1.6, 5.0),
        "p_remove": rng.uniform(0.15, 0.35),
        "p_street_trees": rng.uniform(0.4, 0.8),
        "carparks_per_block": rng.uniform(0.35, 0.7),
    }


def build_location(name: str, params: SynthParams, rng: np.random.Generator) -> Location:
    """The town of location ``name`` (deterministic for the generator's state)."""
    from bevlab.data.synth.occluders import place_occluders  # it reads Location

    style = _style(rng, name)
    if params.layout == "varied":
        style.update(_varied_style(rng))
    left_hand = name.startswith("singapore")
    nodes, edges = _lattice(params, rng, style.get("p_remove", 0.22))
    margin = 60.0
    nodes = nodes - nodes.min(0) + ORIGIN_MARGIN + margin
    roads = _roads(nodes, edges, rng, style)
    junctions = _junctions(nodes, roads, style["corner"])
    lanes = _lanes(roads, left_hand)
    segments: list[tuple[Polygon, bool, int]] = []
    for road in roads:
        segments.append(
            (snap(pl.band(road.segment_line(), road.left_width, -road.right_width)), False, road.index)
        )
    for j in junctions:
        segments.append((j.polygon, True, j.node))
    roadway = unary_union([s[0] for s in segments])
    walk_width = style["walk_width"]
    walk_outer = roadway.buffer(walk_width, join_style="round")
    x0, y0 = nodes.min(0) - margin
    x1, y1 = nodes.max(0) + margin
    town = box(x0, y0, x1, y1)
    blocks = town.difference(walk_outer)
    n_blocks = len(_polygons(blocks))
    carparks, driveways = _carparks(
        roads, blocks, walk_width, rng, int(round(style["carparks_per_block"] * n_blocks))
    )
    drivable = shapely.set_precision(unary_union([roadway, *[c.polygon for c in carparks], *driveways]), GRID)
    walkway = _as_multi(shapely.set_precision(walk_outer.difference(drivable).simplify(0.01), GRID))
    crossings, crossing_roads = _crossings(roads, rng, style)
    loc = Location(
        name=name,
        index=LOCATIONS.index(name),
        left_hand=left_hand,
        extent=(x0, y0, x1, y1),
        roads=roads,
        junctions=junctions,
        lanes=lanes,
        segments=segments,
        crossings=crossings,
        crossing_roads=crossing_roads,
        walkways=list(walkway.geoms),
        carparks=carparks,
        driveways=driveways,
        markings=_markings(roads, style),
        drivable=_as_multi(drivable),
        walk_width=walk_width,
        style=style,
    )
    union = lambda parts: (
        _as_multi(shapely.set_precision(unary_union(parts), GRID)) if parts else MultiPolygon()
    )
    loc.static = {
        "drivable_area": loc.drivable,
        "ped_crossing": union([Polygon(q) for q in crossings]),
        "walkway": walkway,
        "carpark": union([c.polygon for c in carparks]),
        "road_segment": union([s[0] for s in segments]),
        "lane": union([lane.polygon for lane in lanes]),
    }
    building_blocks = (
        blocks.difference(unary_union([c.polygon.buffer(1.5) for c in carparks])) if carparks else blocks
    )
    loc.occluders = place_occluders(loc, _polygons(building_blocks), rng, roadside=params.roadside)
    return loc


def static_at(location: Location, points: np.ndarray) -> dict[str, np.ndarray]:
    """Class membership ``(n,)`` bool per static class of world points ``(n, 2)`` (exact, via shapely)."""
    x, y = points[:, 0], points[:, 1]
    return {
        k: shapely.contains_xy(g, x, y) if not g.is_empty else np.zeros(len(points), bool)
        for k, g in location.static.items()
    }

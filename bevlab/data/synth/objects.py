"""Object categories (class-typical sizes, colours, Argoverse 2 names) and the traffic of a scene.

Every nuScenes detection class appears (parked and moving), plus categories that nuscenes-devkit's
``category_to_detection_name`` does not map (police car, ambulance, stroller, wheelchair, personal mobility,
animal): the label pipeline must put them in the ignore bit. A ``Track`` is one object over the scene's 10 Hz
steps; tracks never overlap each other, the ego vehicle or an occluder at any step.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import shapely
from shapely.geometry import Polygon
from shapely.ops import unary_union

from bevlab.data.synth import polyline as pl
from bevlab.data.synth.boxes import Boxes, footprints_overlap
from bevlab.data.synth.layout import Location
from bevlab.data.synth.occluders import SOLID_KINDS
from bevlab.data.synth.trajectory import Route, drive, random_route


@dataclass(frozen=True)
class Category:
    """An object category: its nuScenes name, typical size, Argoverse 2 name and colour palette."""

    name: str
    """nuScenes category."""
    size: tuple[float, float, float]
    """Typical ``(width, length, height)`` in metres (close to the nuScenes class averages)."""
    av2: str
    """Argoverse 2 category of the same object."""
    palette: str


CATEGORIES: dict[str, Category] = {
    c.name: c
    for c in (
        Category("vehicle.car", (1.95, 4.62, 1.72), "REGULAR_VEHICLE", "car"),
        Category("vehicle.truck", (2.5, 6.9, 2.85), "BOX_TRUCK", "truck"),
        Category("vehicle.bus.rigid", (2.95, 11.2, 3.5), "BUS", "bus"),
        Category("vehicle.trailer", (2.9, 11.5, 3.8), "VEHICULAR_TRAILER", "truck"),
        Category("vehicle.construction", (2.8, 6.4, 3.2), "LARGE_VEHICLE", "construction"),
        Category("human.pedestrian.adult", (0.67, 0.73, 1.76), "PEDESTRIAN", "clothes"),
        Category("vehicle.motorcycle", (0.77, 2.11, 1.47), "MOTORCYCLE", "car"),
        Category("vehicle.bicycle", (0.6, 1.7, 1.28), "BICYCLE", "clothes"),
        Category("movable_object.trafficcone", (0.41, 0.41, 1.07), "CONSTRUCTION_CONE", "cone"),
        Category("movable_object.barrier", (2.5, 0.5, 0.98), "CONSTRUCTION_BARREL", "barrier"),
        # not mapped to a detection class: the ignore bit
        Category("vehicle.emergency.police", (2.0, 4.9, 1.6), "REGULAR_VEHICLE", "police"),
        Category("vehicle.emergency.ambulance", (2.3, 6.2, 2.6), "LARGE_VEHICLE", "police"),
        Category("human.pedestrian.stroller", (0.6, 0.95, 1.1), "STROLLER", "clothes"),
        Category("human.pedestrian.wheelchair", (0.7, 1.1, 1.3), "WHEELCHAIR", "clothes"),
        Category("human.pedestrian.personal_mobility", (0.6, 1.2, 1.7), "WHEELED_RIDER", "clothes"),
        Category("animal", (0.35, 0.85, 0.6), "DOG", "animal"),
    )
}

_PALETTES = {
    "car": [
        [0.92, 0.92, 0.92],
        [0.08, 0.08, 0.09],
        [0.62, 0.63, 0.66],
        [0.38, 0.39, 0.41],
        [0.66, 0.08, 0.07],
        [0.10, 0.20, 0.50],
        [0.05, 0.12, 0.30],
        [0.12, 0.32, 0.16],
        [0.93, 0.75, 0.10],
        [0.72, 0.64, 0.50],
    ],
    "truck": [
        [0.90, 0.90, 0.88],
        [0.80, 0.20, 0.12],
        [0.15, 0.30, 0.60],
        [0.55, 0.55, 0.55],
        [0.20, 0.45, 0.25],
    ],
    "bus": [
        [0.80, 0.12, 0.10],
        [0.10, 0.50, 0.25],
        [0.92, 0.92, 0.90],
        [0.15, 0.35, 0.70],
        [0.95, 0.70, 0.10],
    ],
    "construction": [[0.95, 0.70, 0.05], [0.95, 0.45, 0.05], [0.85, 0.80, 0.20]],
    "clothes": [
        [0.15, 0.15, 0.18],
        [0.70, 0.10, 0.10],
        [0.20, 0.30, 0.65],
        [0.85, 0.85, 0.85],
        [0.30, 0.50, 0.25],
        [0.60, 0.45, 0.30],
        [0.90, 0.60, 0.15],
        [0.55, 0.25, 0.55],
    ],
    "cone": [[1.0, 0.42, 0.05]],
    "barrier": [[0.95, 0.35, 0.05], [0.85, 0.85, 0.82], [0.60, 0.60, 0.58]],
    "police": [[0.95, 0.95, 0.97], [0.10, 0.15, 0.45]],
    "animal": [[0.45, 0.30, 0.15], [0.15, 0.12, 0.10], [0.85, 0.75, 0.55]],
}

ATTRIBUTES = (
    "vehicle.moving",
    "vehicle.stopped",
    "vehicle.parked",
    "cycle.with_rider",
    "cycle.without_rider",
    "pedestrian.sitting_lying_down",
    "pedestrian.standing",
    "pedestrian.moving",
)
"""nuScenes attribute names (the attribute table)."""


@dataclass(frozen=True)
class TrafficMix:
    """How much traffic of which kind a scene has (``default``: the tiny / small / benchmark worlds)."""

    strip_occupancy: float = 0.6
    """Chance that a slot of a parking strip holds a vehicle (times the density, at most 0.9)."""
    strip_weights: tuple[tuple[str, float], ...] = (
        ("vehicle.car", 88),
        ("vehicle.truck", 4),
        ("vehicle.emergency.police", 3),
        ("vehicle.motorcycle", 3),
        ("vehicle.emergency.ambulance", 1),
        ("vehicle.trailer", 1),
    )
    carpark_occupancy: tuple[float, float] = (0.35, 0.9)
    carpark_weights: tuple[tuple[str, float], ...] = (
        ("vehicle.car", 92),
        ("vehicle.emergency.police", 3),
        ("vehicle.truck", 5),
    )
    moving_spacing: float = 32.0
    """Metres of lane near the ego's path per moving vehicle tried."""
    moving_weights: tuple[tuple[str, float], ...] = (
        ("vehicle.car", 70),
        ("vehicle.bus.rigid", 6),
        ("vehicle.truck", 8),
        ("vehicle.motorcycle", 6),
        ("vehicle.bicycle", 5),
        ("vehicle.emergency.police", 3),
        ("vehicle.construction", 1),
        ("vehicle.emergency.ambulance", 1),
    )
    trailer_share: float = 0.4
    """Share of moving trucks that pull a trailer."""
    walk_spacing: float = 22.0
    """Metres of walkway near the ego's path per pedestrian tried."""
    crossing_rate: float = 0.45
    """Chance that someone walks across a given crossing."""
    construction_zones: float = 2.0
    """Mean construction zones per scene along the ego's roads."""
    barrier_rows: float = 0.0
    """Mean rows of barriers along road edges per scene (study)."""
    kerb_stops: tuple[tuple[str, float], ...] = ()
    """What stands at the kerb in the outer lane where there is no parking strip (with kerb-side parking)."""
    platoon: float = 0.0
    """Mean number of vehicles following each moving one at a constant gap (0: none, and the old trailer
    hitch by the typical trailer length)."""
    walk_clearance: float = 0.0
    """Least distance (m) of the walking line from the kerb (0: 45 % of the walkway width, as before)."""
    zone_width: float = 0.0
    """Least width (m) of a construction zone from the kerb (0: 90 % of a lane, as before)."""
    kerb_stop_rate: float = 0.0
    """Vehicles standing at the kerb per 100 m of road side without a parking strip (with kerb-side
    parking)."""
    ego_leaders: float = 0.0
    """Mean number of vehicles driving ahead of the ego in its lane (keeping their gap)."""
    companions: float = 0.0
    """Chance that a pedestrian walks with someone beside them."""


MIXES: dict[str, TrafficMix] = {
    "default": TrafficMix(),
    "study": TrafficMix(
        strip_occupancy=0.9,
        strip_weights=(
            ("vehicle.car", 80),
            ("vehicle.truck", 10),
            ("vehicle.emergency.police", 2),
            ("vehicle.motorcycle", 4),
            ("vehicle.emergency.ambulance", 0.5),
            ("vehicle.trailer", 3.5),
        ),
        carpark_occupancy=(0.55, 0.95),
        carpark_weights=(("vehicle.car", 90), ("vehicle.emergency.police", 2), ("vehicle.truck", 8)),
        moving_spacing=12.0,
        moving_weights=(
            ("vehicle.car", 70),
            ("vehicle.bus.rigid", 5),
            ("vehicle.truck", 14),
            ("vehicle.motorcycle", 5),
            ("vehicle.bicycle", 3),
            ("vehicle.emergency.police", 1),
            ("vehicle.construction", 0.5),
            ("vehicle.emergency.ambulance", 0.5),
        ),
        trailer_share=0.6,
        walk_spacing=4.0,
        crossing_rate=0.9,
        construction_zones=2.0,
        barrier_rows=2.5,
        platoon=2.0,
        walk_clearance=1.05,
        zone_width=3.8,
        kerb_stop_rate=1.5,
        ego_leaders=1.2,
        companions=0.3,
        kerb_stops=(
            ("vehicle.car", 62),
            ("vehicle.truck", 25),
            ("vehicle.bus.rigid", 5),
            ("vehicle.trailer", 8),
        ),
    ),
}
"""The traffic of ``SynthParams.traffic_mix``."""


@dataclass
class Track:
    """One object over the scene's steps."""

    category: str
    size: np.ndarray
    """``(3,)`` width, length, height."""
    color: np.ndarray
    xy: np.ndarray
    """``(T, 2)`` box centre on the ground."""
    yaw: np.ndarray
    """``(T,)``."""
    attribute: str | None
    """nuScenes attribute (``vehicle.parked``, ``pedestrian.moving``, ...); None for cones, barriers, dogs."""
    alternatives: list[Track] = field(default_factory=list)
    """What the object does instead if this track collides (``_keep_free``): slower, or waiting."""


def tracks_to_boxes(tracks: list[Track], step: int) -> Boxes:
    """The boxes of all tracks at one step (``Boxes.ident`` = track index)."""
    if not tracks:
        return Boxes.empty()
    size = np.array([t.size for t in tracks])
    xy = np.array([t.xy[step] for t in tracks])
    return Boxes(
        center=np.concatenate([xy, size[:, 2:3] / 2], 1),
        size=size,
        yaw=np.array([t.yaw[step] for t in tracks]),
        name=np.array([t.category for t in tracks]),
        color=np.array([t.color for t in tracks]),
        ident=np.arange(len(tracks)),
    )


class _Population:
    """Builds candidate tracks, then keeps those that collide with nothing kept before (in creation order)."""

    def __init__(
        self,
        location: Location,
        rng: np.random.Generator,
        times: np.ndarray,
        density: float,
        mix: TrafficMix | None = None,
        kerbside: float = 0.0,
    ):
        self.loc, self.rng, self.times, self.density = location, rng, times, density
        self.mix = mix or MIXES["default"]
        self.kerbside = kerbside
        self.tracks: list[Track] = []

    def new(
        self, category: str, xy: np.ndarray, yaw: np.ndarray, attribute: str | None, size_jitter: float = 0.06
    ) -> Track:
        cat = CATEGORIES[category]
        size = np.array(cat.size) * self.rng.normal(1.0, size_jitter, 3).clip(0.85, 1.15)
        palette = np.array(_PALETTES[cat.palette])
        color = palette[self.rng.integers(len(palette))] * self.rng.uniform(0.9, 1.05)
        xy = np.broadcast_to(np.asarray(xy, dtype=np.float64), (len(self.times), 2)).copy()
        yaw = np.broadcast_to(np.asarray(yaw, dtype=np.float64), (len(self.times),)).copy()
        track = Track(category, size, color.clip(0, 1), xy, yaw, attribute)
        self.tracks.append(track)
        return track

    def category(self, weights: dict[str, float]) -> str:
        names = list(weights)
        p = np.array([weights[n] for n in names])
        return names[int(self.rng.choice(len(names), p=p / p.sum()))]

    def count(self, mean: float) -> int:
        return int(self.rng.poisson(max(mean * self.density, 0.0)))


def _parked_on_strips(pop: _Population, roi, blocked) -> None:
    loc = pop.loc
    for road in loc.roads:
        s = pl.arc_length(road.centerline)
        for side, has in ((1.0, road.parking[0]), (-1.0, road.parking[1])):
            if not has:
                continue
            offset = side * (road.lanes * road.lane_width + road.parking_width / 2)
            heading_flip = (side > 0) != loc.left_hand  # cars face the travel direction of their side
            pos = road.s_start + pop.rng.uniform(1, 6)
            while pos < road.s_end - 3:
                cat = pop.category(dict(pop.mix.strip_weights))
                length = CATEGORIES[cat].size[1]
                centre_s = pos + length / 2
                p = pl.at(road.centerline, np.array([centre_s - 0.5, centre_s + 0.5]), s)
                t = (p[1] - p[0]) / np.linalg.norm(p[1] - p[0])
                shift = 0.0
                if pop.kerbside > 0 and pop.rng.random() < pop.kerbside:  # partly up on the walkway
                    shift = side * pop.rng.uniform(0.5, 1.1)
                xy = p.mean(0) + (offset + shift) * np.array([-t[1], t[0]])
                yaw = np.arctan2(t[1], t[0]) + (np.pi if heading_flip else 0.0)
                pt = shapely.points(xy)
                if (
                    pop.rng.random() < min(0.9, pop.mix.strip_occupancy * pop.density)
                    and roi.contains(pt)
                    and not blocked.contains(pt)
                ):
                    pop.new(
                        cat,
                        xy,
                        yaw,
                        "vehicle.parked" if cat != "vehicle.motorcycle" else "cycle.without_rider",
                    )
                pos += length + pop.rng.uniform(0.8, 4.0)


def _parked_in_carparks(pop: _Population, roi) -> None:
    for cp in pop.loc.carparks:
        if not roi.intersects(cp.polygon):
            continue
        occupancy = pop.rng.uniform(*pop.mix.carpark_occupancy)
        base_yaw = np.arctan2(cp.inward[1], cp.inward[0])
        for c in cp.bays:
            if pop.rng.random() < occupancy * min(1.0, pop.density):
                cat = pop.category(dict(pop.mix.carpark_weights))
                jitter = pop.rng.normal(0, 0.15, 2)
                pop.new(
                    cat,
                    c + jitter,
                    base_yaw + (np.pi if pop.rng.random() < 0.3 else 0) + pop.rng.normal(0, 0.03),
                    "vehicle.parked",
                )


def _moving_vehicles(pop: _Population, roi, duration: float) -> None:
    loc = pop.loc
    pieces = [i for i, lane in enumerate(loc.lanes) if roi.intersects(shapely.linestrings(lane.centerline))]
    if not pieces:
        return
    lengths = np.array([pl.arc_length(loc.lanes[i].centerline)[-1] for i in pieces])
    for _ in range(pop.count(lengths.sum() / pop.mix.moving_spacing)):
        cat = pop.category(dict(pop.mix.moving_weights))
        v = {
            "vehicle.bus.rigid": (5, 10),
            "vehicle.truck": (5, 11),
            "vehicle.bicycle": (3, 6),
            "vehicle.construction": (3, 7),
        }.get(cat, (6, 13))
        v_max = pop.rng.uniform(*v) if pop.rng.random() > 0.12 else 0.0  # some wait (stopped)
        piece = pieces[int(pop.rng.choice(len(pieces), p=lengths / lengths.sum()))]
        route, s0 = random_route(loc, pop.rng, v[1] * duration + 30, piece=piece, keep_lane=True)
        if not roi.contains(shapely.points(route.pose(np.array([s0]))[0][0])):
            continue
        s = drive(route, s0, v_max, pop.times)
        xy, yaw = route.pose(s)
        cycle = cat in ("vehicle.bicycle", "vehicle.motorcycle")
        attr = "cycle.with_rider" if cycle else ("vehicle.moving" if v_max > 0 else "vehicle.stopped")
        truck = pop.new(cat, xy, yaw, attr)
        if pop.mix.platoon > 0 and v_max > 0:  # if it collides: slower, or waiting where it is
            for v_alt in (0.5 * v_max, 0.0):
                axy, ayaw = route.pose(drive(route, s0, v_alt, pop.times))
                alt_attr = attr if v_alt > 0 or cycle else "vehicle.stopped"
                truck.alternatives.append(Track(cat, truck.size, truck.color, axy, ayaw, alt_attr))
        if cat == "vehicle.truck" and pop.rng.random() < pop.mix.trailer_share:  # with a trailer behind
            trailer_len = CATEGORIES["vehicle.trailer"].size[1]
            back = s - (truck.size[1] / 2 + 0.6 + trailer_len / 2)
            if back.min() > 0:
                txy, tyaw = route.pose(back)
                trailer = pop.new("vehicle.trailer", txy, tyaw, attr)
                if pop.mix.platoon > 0:  # hitched by its own (jittered) length, not the typical one
                    back = s - (truck.size[1] / 2 + 0.6 + trailer.size[1] / 2)
                    trailer.xy, trailer.yaw = route.pose(np.maximum(back, 0.0))
        if pop.mix.platoon > 0:  # followers on the same route at constant gaps: they never collide
            hitch = CATEGORIES["vehicle.trailer"].size[1] * 1.15 + 0.6 if cat == "vehicle.truck" else 0.0
            behind = s - truck.size[1] / 2 - hitch
            for _ in range(int(pop.rng.poisson(pop.mix.platoon))):
                follower = pop.category(dict(pop.mix.moving_weights))
                if follower in ("vehicle.bicycle", "vehicle.truck"):
                    follower = "vehicle.car"
                length = CATEGORIES[follower].size[1] * 1.15
                gap = pop.rng.uniform(1.5, 3.0) if v_max <= 0 else pop.rng.uniform(4.0, 14.0)
                centre = behind - gap - length / 2
                if centre.min() <= 0:
                    break
                fxy, fyaw = route.pose(centre)
                moving = "vehicle.moving" if v_max > 0 else "vehicle.stopped"
                pop.new(
                    follower, fxy, fyaw, "cycle.with_rider" if follower == "vehicle.motorcycle" else moving
                )
                behind = centre - length / 2


def _walk_lines(loc: Location, roi, clearance: float = 0.0) -> list[np.ndarray]:
    lines = []
    inset = loc.walk_width * 0.45
    if clearance:
        inset = max(inset, min(clearance, loc.walk_width - 0.5))
    for road in loc.roads:
        seg = road.segment_line()
        for side, width in ((1.0, road.left_width), (-1.0, road.right_width)):
            line = pl.offset(seg, side * (width + inset))
            if roi.intersects(shapely.linestrings(line)):
                lines.append(line)
    return lines


def _pedestrians(pop: _Population, roi) -> None:
    loc = pop.loc
    lines = _walk_lines(loc, roi, pop.mix.walk_clearance)
    if lines:
        lengths = np.array([pl.arc_length(line)[-1] for line in lines])
        for _ in range(pop.count(lengths.sum() / pop.mix.walk_spacing)):
            line = lines[int(pop.rng.choice(len(lines), p=lengths / lengths.sum()))]
            if pop.rng.random() < 0.5:
                line = line[::-1]
            cat = pop.category(
                {
                    "human.pedestrian.adult": 90,
                    "human.pedestrian.stroller": 3,
                    "human.pedestrian.wheelchair": 1.5,
                    "human.pedestrian.personal_mobility": 2.5,
                    "animal": 1.5,
                    "vehicle.bicycle": 1.5,
                }
            )
            route = Route(pl.resample(line, 0.5))
            s0 = pop.rng.uniform(0, route.length)
            walking = pop.rng.random() < 0.7
            speed = {"human.pedestrian.personal_mobility": 3.0, "vehicle.bicycle": 0.0}.get(cat, 1.3)
            v = speed * pop.rng.uniform(0.75, 1.2) if walking else 0.0
            s = np.clip(s0 + v * pop.times, 0, route.length)
            xy, yaw = route.pose(s)
            lateral = pop.rng.normal(0, 0.25)
            normal = np.stack([-np.sin(yaw), np.cos(yaw)], -1)
            attr = {"vehicle.bicycle": "cycle.without_rider", "animal": None}.get(
                cat, "pedestrian.moving" if v > 0 else "pedestrian.standing"
            )
            pop.new(cat, xy + lateral * normal, yaw, attr)
            if pop.mix.companions > 0 and pop.rng.random() < pop.mix.companions:  # walking side by side
                side = pop.rng.choice([-0.8, 0.8])
                pop.new("human.pedestrian.adult", xy + (lateral + side) * normal, yaw, attr)
    # people crossing the road
    for quad in loc.crossings:
        if (
            not roi.contains(shapely.points(quad.mean(0)))
            or pop.rng.random() > pop.mix.crossing_rate * pop.density
        ):
            continue
        a, b = (quad[0] + quad[1]) / 2, (quad[2] + quad[3]) / 2  # the two kerbs
        across = b - a
        extra = loc.walk_width * 0.5 / np.linalg.norm(across)
        start, end = a - across * extra, b + across * extra
        if pop.rng.random() < 0.5:
            start, end = end, start
        route = Route(pl.resample(np.stack([start, end]), 0.5))
        s = np.clip(pop.rng.uniform(-0.8, 0.4) * route.length + 1.3 * pop.times, 0, route.length)
        xy, yaw = route.pose(s)
        along = (quad[1] - quad[0]) / np.linalg.norm(quad[1] - quad[0])
        xy = xy + along * pop.rng.uniform(-0.3, 0.3) * np.linalg.norm(quad[1] - quad[0])
        pop.new("human.pedestrian.adult", xy, yaw, "pedestrian.moving")


def _construction_zones(pop: _Population, roi, ego_xy: np.ndarray) -> None:
    """Cones along a lane edge, barriers at both ends, maybe a construction vehicle (on the ego's roads)."""
    loc = pop.loc
    lines = [shapely.linestrings(r.segment_line()) for r in loc.roads]
    for _ in range(pop.count(pop.mix.construction_zones)):
        p = shapely.points(ego_xy[int(pop.rng.integers(len(ego_xy)))])
        i = int(np.argmin(shapely.distance(lines, p)))
        road = loc.roads[i]
        if road.s_end - road.s_start < 40:
            continue
        side = float(pop.rng.choice([1.0, -1.0]))
        s = pl.arc_length(road.centerline)
        at = road.s_start + float(shapely.line_locate_point(lines[i], p))
        start = float(np.clip(at + pop.rng.uniform(-5, 35), road.s_start + 8, road.s_end - 30))
        zone_len = pop.rng.uniform(12, 22)
        outer = road.lanes * road.lane_width + (
            road.parking_width if road.parking[0 if side > 0 else 1] else 0
        )
        inner = outer - max(road.lane_width * 0.9, pop.mix.zone_width)
        centre = pl.at(road.centerline, np.array([start]), s)[0]
        if not roi.contains(shapely.points(centre)):
            continue
        for q in np.arange(start, start + zone_len, pop.rng.uniform(2.5, 4.0)):
            p = pl.at(road.centerline, np.array([q - 0.3, q + 0.3]), s)
            t = (p[1] - p[0]) / np.linalg.norm(p[1] - p[0])
            n = side * np.array([-t[1], t[0]])
            pop.new("movable_object.trafficcone", p.mean(0) + inner * n, pop.rng.uniform(0, np.pi), None)
        for q in (start - 1.5, start + zone_len + 1.0):
            p = pl.at(road.centerline, np.array([q - 0.3, q + 0.3]), s)
            t = (p[1] - p[0]) / np.linalg.norm(p[1] - p[0])
            n = side * np.array([-t[1], t[0]])
            pop.new(
                "movable_object.barrier", p.mean(0) + (inner + outer) / 2 * n, np.arctan2(t[1], t[0]), None
            )
        if pop.rng.random() < 0.7:
            q = start + zone_len / 2
            p = pl.at(road.centerline, np.array([q - 0.5, q + 0.5]), s)
            t = (p[1] - p[0]) / np.linalg.norm(p[1] - p[0])
            n = side * np.array([-t[1], t[0]])
            cat = pop.category({"vehicle.construction": 70, "vehicle.truck": 30})
            pop.new(cat, p.mean(0) + (outer - 1.6) * n, np.arctan2(t[1], t[0]), "vehicle.parked")


def _ego_leaders(pop: _Population, route: Route, ego_s: np.ndarray) -> None:
    """Vehicles ahead of the ego on its route, keeping their gap (so they never meet it)."""
    front = ego_s + 1.35 + 4.7 / 2  # the ego's front bumper (rear axle + half the body, centred)
    for _ in range(int(pop.rng.poisson(pop.mix.ego_leaders))):
        cat = pop.category(dict(pop.mix.moving_weights))
        if cat in ("vehicle.bicycle", "vehicle.construction"):
            cat = "vehicle.car"
        length = CATEGORIES[cat].size[1] * 1.15
        centre = front + pop.rng.uniform(6.0, 30.0) + length / 2
        if centre.max() >= route.length - 1:
            break
        xy, yaw = route.pose(centre)
        moving = np.ptp(centre) > 1.0
        attr = (
            "cycle.with_rider"
            if cat == "vehicle.motorcycle"
            else ("vehicle.moving" if moving else "vehicle.stopped")
        )
        pop.new(cat, xy, yaw, attr)
        front = centre + length / 2


def _parked_at_kerb(pop: _Population, roi, blocked) -> None:
    """Vehicles standing at the kerb in the outer lane, where a road side has no parking strip.

    Parked cars, delivery trucks and buses at a stop, ``kerb_stop_rate`` per 100 m of road side near the ego's
    path.
    """
    loc = pop.loc
    for road in loc.roads:
        s = pl.arc_length(road.centerline)
        for side, has in ((1.0, road.parking[0]), (-1.0, road.parking[1])):
            if has:
                continue
            heading_flip = (side > 0) != loc.left_hand
            pos = road.s_start + pop.rng.exponential(100.0 / pop.mix.kerb_stop_rate)
            while pos < road.s_end - 14:
                cat = pop.category(dict(pop.mix.kerb_stops))
                size = CATEGORIES[cat].size
                centre_s = pos + size[1] / 2
                p = pl.at(road.centerline, np.array([centre_s - 0.5, centre_s + 0.5]), s)
                t = (p[1] - p[0]) / np.linalg.norm(p[1] - p[0])
                offset = side * (road.lanes * road.lane_width - size[0] / 2 - 0.25)
                xy = p.mean(0) + offset * np.array([-t[1], t[0]])
                pt = shapely.points(xy)
                if roi.contains(pt) and not blocked.contains(pt):
                    yaw = np.arctan2(t[1], t[0]) + (np.pi if heading_flip else 0.0)
                    pop.new(
                        cat, xy, yaw, "vehicle.stopped" if cat == "vehicle.bus.rigid" else "vehicle.parked"
                    )
                pos += size[1] + pop.rng.exponential(100.0 / pop.mix.kerb_stop_rate)


def _barrier_rows(pop: _Population, roi, ego_xy: np.ndarray) -> None:
    """Rows of barriers end to end along a road edge near the ego's path (road works, lane closures)."""
    loc = pop.loc
    lines = [shapely.linestrings(r.segment_line()) for r in loc.roads]
    width = CATEGORIES["movable_object.barrier"].size[0]
    for _ in range(pop.count(pop.mix.barrier_rows)):
        p = shapely.points(ego_xy[int(pop.rng.integers(len(ego_xy)))])
        i = int(np.argmin(shapely.distance(lines, p)))
        road = loc.roads[i]
        if road.s_end - road.s_start < 30:
            continue
        side = float(pop.rng.choice([1.0, -1.0]))
        s = pl.arc_length(road.centerline)
        at = road.s_start + float(shapely.line_locate_point(lines[i], p))
        n_barriers = int(pop.rng.integers(5, 21))
        start = float(
            np.clip(at + pop.rng.uniform(-10, 40), road.s_start + 2, road.s_end - 2 - n_barriers * width)
        )
        edge = road.left_width if side > 0 else road.right_width
        inset = (
            pop.rng.choice([0.35, road.lane_width * 0.9, road.lane_width * 1.5]) if road.lanes > 1 else 0.35
        )
        for j in range(n_barriers):
            q = start + (j + 0.5) * (width + 0.05)
            c = pl.at(road.centerline, np.array([q - 0.3, q + 0.3]), s)
            length = np.linalg.norm(c[1] - c[0])
            if length < 1e-9:  # both ends clamped to the end of the centre line: no direction, no barrier
                continue
            t = (c[1] - c[0]) / length
            xy = c.mean(0) + side * (edge - inset) * np.array([-t[1], t[0]])
            if roi.contains(shapely.points(xy)):
                pop.new("movable_object.barrier", xy, np.arctan2(t[1], t[0]) + np.pi / 2, None)


def _keep_free(tracks: list[Track], fixed: list[np.ndarray], margin: float = 0.15) -> list[Track]:
    """Greedily keep the tracks that never overlap an obstacle of ``fixed`` or a track kept before them.

    ``fixed`` holds footprints ``(T, 4, 2)`` over time, or ``(1, 4, 2)`` static. A track that overlaps is
    replaced by the first of its ``alternatives`` that does not (a vehicle that yields). Footprints are grown
    by ``margin`` metres on every side and checked at up to 60 steps of the scene.
    """
    if not tracks:
        return []
    group = [i for i, t in enumerate(tracks) for _ in range(1 + len(t.alternatives))]
    tracks = [u for t in tracks for u in (t, *t.alternatives)]
    T = len(tracks[0].yaw)
    steps = np.unique(np.linspace(0, T - 1, min(T, 60)).round().astype(int))
    boxes = [tracks_to_boxes(tracks, k) for k in steps]
    for b in boxes:
        b.size[:, :2] += 2 * margin
    feet = np.stack([b.footprints() for b in boxes])  # S N 4 2
    centres = feet.mean(2)  # S N 2
    radius = np.linalg.norm(boxes[0].size[:, :2], axis=1) / 2
    obstacles = np.stack(
        [f[steps] if len(f) > 1 else np.repeat(f, len(steps), 0) for f in fixed], 1
    )  # S F 4 2
    obst_c = obstacles.mean(2)
    obst_r = np.linalg.norm(obstacles - obst_c[:, :, None], axis=-1).max(-1)

    def collides(i: int, others: np.ndarray, others_c: np.ndarray, others_r: np.ndarray) -> bool:
        near = np.linalg.norm(others_c - centres[:, i : i + 1], axis=-1) < others_r + radius[i]  # S M
        if not near.any():
            return False
        s_idx, j_idx = np.nonzero(near)
        return bool(footprints_overlap(feet[s_idx, i], others[s_idx, j_idx]).any())

    kept: list[int] = []
    done: set[int] = set()
    for i in range(len(tracks)):
        if group[i] in done:
            continue
        if collides(i, obstacles, obst_c, obst_r):
            continue
        if kept and collides(
            i, feet[:, kept], centres[:, kept], np.broadcast_to(radius[kept], (len(steps), len(kept)))
        ):
            continue
        kept.append(i)
        done.add(group[i])
    return [tracks[i] for i in kept]


def populate(
    location: Location,
    rng: np.random.Generator,
    times: np.ndarray,
    ego_xy: np.ndarray,
    ego_footprints: np.ndarray,
    density: float = 1.0,
    reach: float = 90.0,
    mix: str = "default",
    kerbside: float = 0.0,
    ego_route: tuple[Route, np.ndarray] | None = None,
) -> list[Track]:
    """Traffic of one scene near the ego's path.

    Args:
        location: the town.
        rng: the scene's traffic stream; every random choice is drawn from it.
        times: ``(T,)`` seconds of the scene's steps.
        ego_xy: ``(T, 2)`` the ego path, world metres.
        ego_footprints: ``(T, 4, 2)`` the ego's footprint at each step (nothing may overlap it).
        density: multiplier of every kind of traffic.
        reach: objects are placed within this many metres of the ego path.
        mix: a ``MIXES`` name.
        kerbside: kerb-side parking (``SynthParams.kerbside_parking``).
        ego_route: the ego's route and arc lengths ``(T,)`` on it (for vehicles ahead of it).

    Returns:
        The tracks; none overlaps another, the ego or a solid occluder (checked at up to 60 steps).
    """
    roi = (
        shapely.linestrings(ego_xy).buffer(reach)
        if len(ego_xy) > 1
        else shapely.points(ego_xy[0]).buffer(reach)
    )
    pop = _Population(location, rng, times, density, MIXES[mix], kerbside)
    duration = float(times[-1] - times[0]) if len(times) > 1 else 0.0
    blocked = unary_union(
        [Polygon(q).buffer(1.5) for q in location.crossings] + [d.buffer(1.0) for d in location.driveways]
    )
    _construction_zones(pop, roi, ego_xy)
    if pop.mix.barrier_rows > 0:
        _barrier_rows(pop, roi, ego_xy)
    _parked_on_strips(pop, roi, blocked)
    if kerbside > 0 and pop.mix.kerb_stop_rate > 0:
        _parked_at_kerb(pop, roi, blocked)
    _parked_in_carparks(pop, roi)
    _pedestrians(pop, roi)
    if ego_route is not None and pop.mix.ego_leaders > 0:
        _ego_leaders(pop, *ego_route)
    _moving_vehicles(pop, roi, duration)
    occ = location.occluders
    solid = np.isin(occ.name, SOLID_KINDS)
    ego_sparse = ego_xy[None, :: max(1, len(ego_xy) // 20)]  # 1 m 2: about 20 points of the ego's route
    near = np.linalg.norm(occ.center[:, None, :2] - ego_sparse, axis=-1).min(1)
    fixed = [f[None] for f in occ.subset(solid & (near < reach + 40)).footprints()]
    fixed.append(ego_footprints)
    return _keep_free(pop.tracks, fixed)

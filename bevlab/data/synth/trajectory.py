"""Routes along the lane graph and realistic motion on them (speed limited by curvature and acceleration)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bevlab.data.synth import polyline as pl
from bevlab.data.synth.layout import Location


@dataclass
class Route:
    """A smooth polyline (0.5 m spacing) through lanes and junction connectors."""

    points: np.ndarray
    """``(n, 2)`` world metres."""

    def __post_init__(self) -> None:
        """Precompute the arc lengths ``s`` ``(n,)`` (metres) and the unit tangents of ``points``."""
        self.s = pl.arc_length(self.points)
        self._tangents = pl.tangents(self.points)

    @property
    def length(self) -> float:
        """Arc length of the whole route, metres."""
        return float(self.s[-1])

    def pose(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Positions ``(..., 2)`` and headings ``(...)`` at arc lengths ``s`` (clamped to the route)."""
        s = np.asarray(s, dtype=np.float64)
        xy = pl.at(self.points, s.ravel(), self.s).reshape(*s.shape, 2)
        tx = np.interp(s.ravel(), self.s, self._tangents[:, 0])
        ty = np.interp(s.ravel(), self.s, self._tangents[:, 1])
        return xy, np.arctan2(ty, tx).reshape(s.shape)


def _connector(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Bezier points ``(m, 2)`` through a junction from the end of lane ``a`` to the start of lane ``b``.

    The end points ``a[-1]`` and ``b[0]`` are left out.
    """
    p0, p3 = a[-1], b[0]
    t0 = (a[-1] - a[-2]) / np.linalg.norm(a[-1] - a[-2])
    t1 = (b[1] - b[0]) / np.linalg.norm(b[1] - b[0])
    reach = 0.4 * np.linalg.norm(p3 - p0)
    curve = pl.bezier(p0, p0 + reach * t0, p3 - reach * t1, p3, n=max(8, int(np.linalg.norm(p3 - p0) / 0.5)))
    return curve[1:-1]


def random_route(
    location: Location,
    rng: np.random.Generator,
    length: float,
    piece: int | None = None,
    start_s: float | None = None,
    keep_lane: bool = False,
) -> tuple[Route, float]:
    """A random drive of at least ``length`` metres along the lane graph, never making a U-turn.

    Args:
        location: the town.
        rng: the stream every random choice is drawn from.
        length: minimum length of the drive from its start, metres.
        piece: the first lane piece (None: random, weighted by length).
        start_s: arc length on the first piece where the drive starts (None: random).
        keep_lane: at junctions take the lane of the chosen road nearest in index ``k``, not a random one.

    Returns:
        The route (starting at the beginning of the first lane piece) and the arc length of the start on it.
    """
    if piece is None:
        lengths = np.array([pl.arc_length(lane.centerline)[-1] for lane in location.lanes])
        piece = int(rng.choice(len(lengths), p=lengths / lengths.sum()))
    first = location.lanes[piece].centerline
    first_len = pl.arc_length(first)[-1]
    if start_s is None:
        start_s = float(rng.uniform(0.0, first_len))
    parts = [first]
    total = first_len - start_s
    current = piece
    while total < length:
        node = location.lane_end_node(current)
        lane = location.lanes[current]
        options = [p for p in location.lane_pieces_from(node) if location.lanes[p].road != lane.road]
        roads = sorted({location.lanes[p].road for p in options})
        road = roads[int(rng.integers(len(roads)))]
        same_road = [p for p in options if location.lanes[p].road == road]
        if keep_lane:
            nxt = min(same_road, key=lambda p: abs(location.lanes[p].k - lane.k))
        else:
            nxt = same_road[int(rng.integers(len(same_road)))]
        nxt_line = location.lanes[nxt].centerline
        connector = _connector(parts[-1], nxt_line)
        total += pl.arc_length(np.concatenate([parts[-1][-1:], connector, nxt_line]))[-1]
        parts += [connector, nxt_line]
        current = nxt
    points = pl.resample(np.concatenate(parts), 0.5)
    return Route(points), float(start_s)


def speed_profile(
    route: Route, v_max: float, lateral_acc: float = 2.0, acc: float = 1.5, dec: float = 2.5
) -> np.ndarray:
    """Speed ``(n,)`` m/s at every route point: ``v_max``, slower in curves, smooth accelerations."""
    kappa = pl.curvature(route.points)
    kappa = np.convolve(kappa, np.ones(9) / 9, mode="same")
    v = np.minimum(v_max, np.sqrt(lateral_acc / np.maximum(kappa, 1e-6)))
    ds = np.diff(route.s)
    for i in range(1, len(v)):
        v[i] = min(v[i], np.sqrt(v[i - 1] ** 2 + 2 * acc * ds[i - 1]))
    for i in range(len(v) - 2, -1, -1):
        v[i] = min(v[i], np.sqrt(v[i + 1] ** 2 + 2 * dec * ds[i]))
    return np.maximum(v, 0.5)


def drive(route: Route, start_s: float, v_max: float, times: np.ndarray) -> np.ndarray:
    """Arc lengths ``(T,)`` along ``route`` at ``times`` (seconds from 0) starting at ``start_s``."""
    if v_max <= 0:
        return np.full(len(times), start_s)
    v = speed_profile(route, v_max)
    t_at = np.concatenate([[0.0], np.cumsum(np.diff(route.s) / ((v[1:] + v[:-1]) / 2))])
    t0 = np.interp(start_s, route.s, t_at)
    return np.interp(t0 + times, t_at, route.s)

"""2D polylines parameterised by arc length (world metres): resampling, offsets, bands and curves."""

from __future__ import annotations

import numpy as np
from shapely.geometry import Polygon


def arc_length(points: np.ndarray) -> np.ndarray:
    """Cumulative arc length ``(n,)`` of a polyline ``(n, 2)``."""
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(seg)])


def resample(points: np.ndarray, step: float) -> np.ndarray:
    """Points every ``step`` metres along the polyline (both ends kept)."""
    s = arc_length(points)
    n = max(2, int(np.ceil(s[-1] / step)) + 1)
    return at(points, np.linspace(0.0, s[-1], n), s)


def at(points: np.ndarray, s_query: np.ndarray, s: np.ndarray | None = None) -> np.ndarray:
    """Points at arc lengths ``s_query`` (clamped to the ends)."""
    s = arc_length(points) if s is None else s
    q = np.clip(np.asarray(s_query, dtype=np.float64), 0.0, s[-1])
    return np.stack([np.interp(q, s, points[:, 0]), np.interp(q, s, points[:, 1])], axis=-1)


def tangents(points: np.ndarray) -> np.ndarray:
    """Unit tangents ``(n, 2)`` (central differences)."""
    d = np.gradient(points, axis=0)
    return d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)


def left_normals(points: np.ndarray) -> np.ndarray:
    """Unit normals ``(n, 2)`` pointing to the left of the direction of travel."""
    t = tangents(points)
    return np.stack([-t[:, 1], t[:, 0]], axis=1)


def offset(points: np.ndarray, distance: float) -> np.ndarray:
    """The parallel curve ``distance`` metres to the left (negative: right)."""
    return points + distance * left_normals(points)


def substring(points: np.ndarray, s0: float, s1: float, step: float = 0.5) -> np.ndarray:
    """The piece between arc lengths ``s0 < s1``, sampled at most ``step`` apart (ends exact)."""
    s = arc_length(points)
    inner = s[(s > s0) & (s < s1)]
    q = np.concatenate([[s0], inner, [s1]])
    if len(q) == 2:
        q = np.linspace(s0, s1, max(2, int(np.ceil((s1 - s0) / step)) + 1))
    return at(points, q, s)


def band(points: np.ndarray, left: float, right: float) -> Polygon:
    """The polygon between the offsets ``left`` and ``right`` (left > right, metres to the left)."""
    a = offset(points, left)
    b = offset(points, right)
    return Polygon(np.concatenate([a, b[::-1]])).buffer(0)


def bezier(
    p0: np.ndarray, p1: np.ndarray, p2: np.ndarray, p3: np.ndarray | None = None, n: int = 64
) -> np.ndarray:
    """Quadratic (3 points) or cubic (4 points) Bezier curve sampled at ``n`` parameter values."""
    u = np.linspace(0.0, 1.0, n)[:, None]
    if p3 is None:
        return (1 - u) ** 2 * p0 + 2 * (1 - u) * u * p1 + u**2 * p2
    return (1 - u) ** 3 * p0 + 3 * (1 - u) ** 2 * u * p1 + 3 * (1 - u) * u**2 * p2 + u**3 * p3


def curvature(points: np.ndarray) -> np.ndarray:
    """Unsigned curvature ``(n,)`` in 1/m of a polyline sampled at roughly even spacing."""
    t = tangents(points)
    s = arc_length(points)
    ds = np.maximum(np.gradient(s), 1e-9)
    dt = np.gradient(t, axis=0)
    return np.linalg.norm(dt, axis=1) / ds

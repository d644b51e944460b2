"""Vectorised ray casting against the ground plane ``z = 0`` and upright boxes (slab test, nearest hit).

Every sensor shares the same caster: rays from one origin (world metres, float64), directions of any length
(the hit parameter ``t`` is in units of the direction: camera rays with ``z_cam = 1`` give depth, unit rays
give range). Boxes are tested only against their candidate rays (chosen by the sensor: pixels inside the box's
projected rectangle, LiDAR firings inside its azimuth window), so the cost is pixels x boxes only where
boxes are.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bevlab.data.synth.boxes import Boxes

GROUND = -1
"""``Hits.index`` of rays that end on the ground."""
NOTHING = -2
"""``Hits.index`` of rays that hit nothing within range (sky)."""


@dataclass
class Hits:
    t: np.ndarray
    """``(n,)`` ray parameter of the nearest hit (inf for none)."""
    index: np.ndarray
    """``(n,)`` int: box index, ``GROUND`` or ``NOTHING``."""
    axis: np.ndarray
    """``(n,)`` int8: box face hit, as the local axis 0 (length), 1 (width) or 2 (height)."""
    sign: np.ndarray
    """``(n,)`` int8: +1 or -1, the side of that axis (the face's outward normal in box coordinates)."""

    def points(self, origin: np.ndarray, dirs: np.ndarray) -> np.ndarray:
        """``(n, 3)`` world hit points (inf or nan where nothing was hit)."""
        with np.errstate(invalid="ignore"):
            return origin[None] + self.t[:, None] * dirs


def cast(
    origin: np.ndarray,
    dirs: np.ndarray,
    boxes: Boxes,
    candidates: list[np.ndarray | slice],
    max_t: float = np.inf,
    t_min: np.ndarray | None = None,
) -> Hits:
    """Nearest hit of every ray ``origin + t * dirs[i]`` (``t > 0``) among the ground and ``boxes``.

    Args:
        origin: ``(3,)`` ray origin, world; must lie outside every box.
        dirs: ``(n, 3)`` ray directions, world.
        boxes: the boxes to test.
        candidates: per box, the ray indices (or a slice) that may hit it.
        max_t: hits beyond this parameter are ignored.
        t_min: optional per-box lower bounds of ``t`` on the box; boxes are then tested nearest first and
            rays already ending before a box's bound skip it (a speed-up; the result is the same).
    """
    n = len(dirs)
    t = np.full(n, np.inf)
    index = np.full(n, NOTHING, dtype=np.int64)
    axis = np.zeros(n, dtype=np.int8)
    sign = np.zeros(n, dtype=np.int8)

    with np.errstate(divide="ignore", invalid="ignore"):
        tg = -origin[2] / dirs[:, 2]
    ground = (dirs[:, 2] < -1e-12) & (tg > 0) & (tg <= max_t)
    t[ground] = tg[ground]
    index[ground] = GROUND

    half = boxes.half_extents()
    cos, sin = np.cos(boxes.yaw), np.sin(boxes.yaw)
    order = range(len(candidates)) if t_min is None else np.argsort(t_min, kind="stable")
    for b in order:
        idx = candidates[b]
        if t_min is not None:
            flat = np.arange(n)[idx] if isinstance(idx, slice) else idx
            idx = flat[t[flat] > t_min[b]]
        d = dirs[idx]
        if len(d) == 0:
            continue
        rel = origin - boxes.center[b]
        c, s = cos[b], sin[b]
        o_local = (c * rel[0] + s * rel[1], -s * rel[0] + c * rel[1], rel[2])
        d_local = (c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], d[:, 2])
        near, far = [], []
        with np.errstate(divide="ignore", invalid="ignore"):
            for k in range(3):
                inv = 1.0 / d_local[k]
                t1 = (-half[b, k] - o_local[k]) * inv
                t2 = (half[b, k] - o_local[k]) * inv
                near.append(np.fmin(t1, t2))  # fmin ignores the NaN of 0 * inf
                far.append(np.fmax(t1, t2))
        t_enter = np.maximum(np.maximum(near[0], near[1]), near[2])
        t_exit = np.minimum(np.minimum(far[0], far[1]), far[2])
        flat_idx = np.arange(n)[idx] if isinstance(idx, slice) else idx
        better = (t_enter <= t_exit) & (t_enter > 1e-9) & (t_enter < t[flat_idx]) & (t_enter <= max_t)
        if not better.any():
            continue
        rows = flat_idx[better]
        te = t_enter[better]
        ax = np.where(te == near[0][better], 0, np.where(te == near[1][better], 1, 2)).astype(np.int8)
        d_ax = np.choose(ax, [d_local[0][better], d_local[1][better], d_local[2][better]])
        t[rows] = te
        index[rows] = b
        axis[rows] = ax
        sign[rows] = -np.sign(d_ax).astype(np.int8)
    return Hits(t=t, index=index, axis=axis, sign=sign)


def face_normals(boxes: Boxes, hits: Hits) -> np.ndarray:
    """``(n, 3)`` world outward normals of the box faces hit (``(0, 0, 1)`` on the ground, 0 for nothing)."""
    n = len(hits.t)
    out = np.zeros((n, 3))
    out[hits.index == GROUND, 2] = 1.0
    on_box = hits.index >= 0
    if on_box.any():
        b = hits.index[on_box]
        local = np.zeros((on_box.sum(), 3))
        local[np.arange(len(b)), hits.axis[on_box]] = hits.sign[on_box]
        c, s = np.cos(boxes.yaw[b]), np.sin(boxes.yaw[b])
        out[on_box, 0] = c * local[:, 0] - s * local[:, 1]
        out[on_box, 1] = s * local[:, 0] + c * local[:, 1]
        out[on_box, 2] = local[:, 2]
    return out


def local_points(boxes: Boxes, hits: Hits, points: np.ndarray) -> np.ndarray:
    """``(n, 3)`` hit points in the coordinates of the box hit (length, width, up; origin at the box's base
    centre), undefined where no box was hit."""
    out = np.zeros_like(points)
    on_box = hits.index >= 0
    if on_box.any():
        b = hits.index[on_box]
        rel = points[on_box] - boxes.center[b]
        c, s = np.cos(boxes.yaw[b]), np.sin(boxes.yaw[b])
        out[on_box, 0] = c * rel[:, 0] + s * rel[:, 1]
        out[on_box, 1] = -s * rel[:, 0] + c * rel[:, 1]
        out[on_box, 2] = rel[:, 2] + boxes.size[b, 2] / 2
    return out

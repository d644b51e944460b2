"""Vectorised ray casting against the ground and upright boxes (slab test, nearest hit).

Every sensor shares the same caster: rays from one origin (world metres, float64), directions of any length
(the hit parameter ``t`` is in units of the direction: camera rays with ``z_cam = 1`` give depth, unit rays
give range). Boxes are tested only against their candidate rays (chosen by the sensor: pixels inside the box's
projected rectangle, LiDAR firings inside its azimuth window), so the cost is pixels x boxes only where
boxes are.

The ground is the plane ``z = 0``, or with a :class:`Terrain` two levels: the road at ``z = 0`` and raised
cells (walkways, verges, blocks) at ``z = height``, joined by vertical kerb faces. A ray is marched along its
ground track between the two planes at the raster's resolution; the first raised cell it reaches is its hit
(the top surface if the ray is already over it at ``z = height``, else the kerb face).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bevlab.data.synth.boxes import Boxes

GROUND = -1
"""``Hits.index`` of rays that end on the ground."""
NOTHING = -2
"""``Hits.index`` of rays that hit nothing within range (sky)."""
ROAD, RAISED, KERB = 0, 1, 2
"""``Hits.surface`` of ground hits: the road plane, the top of a raised cell, a kerb face."""
BATCH_RAYS = 4096
"""Boxes with at most this many candidate rays are slab-tested together (fewer numpy calls per box)."""
BATCH_PAIRS = 400_000
"""Ray-box pairs per batch at most (memory)."""
MARCH_RANGE = 150.0
"""Ground distance (m) beyond which kerb faces are not searched (a raised cell's top is still hit)."""
MARCH_SAMPLES_PER_M = 40.0
"""Far from the sensor the marching step is ``distance / MARCH_SAMPLES_PER_M`` (0.5 m at 20 m: finer than
a pixel's footprint on the ground at 225 x 400)."""


@dataclass
class Terrain:
    """A two-level ground on a raster: cells whose value is ``raised`` stand ``height`` m above the road.

    ``raster[i, j]`` covers ``[x0 + j r, x0 + (j + 1) r) x [y0 + i r, y0 + (i + 1) r)`` (as
    ``MaterialMap``); points outside the raster are raised.
    """

    raster: np.ndarray
    """``(rows, cols)`` uint8 cell values (material ids)."""
    origin: tuple[float, float]
    resolution: float
    """Metres per cell (also the finest marching step)."""
    raised: np.ndarray
    """``(256,)`` bool: which cell values are raised."""
    height: float

    def is_raised(self, xy: np.ndarray) -> np.ndarray:
        """``(n,)`` bool for world points ``(n, 2)``."""
        col = np.floor((xy[:, 0] - self.origin[0]) / self.resolution).astype(np.int64)
        row = np.floor((xy[:, 1] - self.origin[1]) / self.resolution).astype(np.int64)
        h, w = self.raster.shape
        inside = (col >= 0) & (col < w) & (row >= 0) & (row < h)
        out = np.ones(len(xy), dtype=bool)
        out[inside] = self.raised[self.raster[row[inside], col[inside]]]
        return out

    def z(self, xy: np.ndarray) -> np.ndarray:
        """``(n,)`` ground height of world points ``(n, 2)``."""
        return np.where(self.is_raised(xy), self.height, 0.0)


@dataclass
class Hits:
    """The nearest hit of each of ``n`` rays, as ``cast`` returns it."""

    t: np.ndarray
    """``(n,)`` ray parameter of the nearest hit (inf for none)."""
    index: np.ndarray
    """``(n,)`` int: box index, ``GROUND`` or ``NOTHING``."""
    axis: np.ndarray
    """``(n,)`` int8: box face hit, as the local axis 0 (length), 1 (width) or 2 (height)."""
    sign: np.ndarray
    """``(n,)`` int8: +1 or -1, the side of that axis (the face's outward normal in box coordinates)."""
    surface: np.ndarray | None = None
    """``(n,)`` int8 ``ROAD``, ``RAISED`` or ``KERB`` where the ray ends on the ground (``ROAD`` elsewhere);
    None for a flat ground."""
    point: np.ndarray | None = None
    """``(n, 3)`` world hit points, where the caller keeps them (the renderer does)."""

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
    terrain: Terrain | None = None,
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
        terrain: a two-level ground (None: the plane ``z = 0``); ``origin`` must lie above its height.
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
    surface = None
    if terrain is not None:
        surface = np.zeros(n, dtype=np.int8)
        _terrain_hits(origin, dirs, terrain, t, index, surface, max_t)

    half = boxes.half_extents()
    cos, sin = np.cos(boxes.yaw), np.sin(boxes.yaw)
    order = range(len(candidates)) if t_min is None else np.argsort(t_min, kind="stable")
    hit = (t, index, axis, sign)
    batch: list[tuple[int, np.ndarray]] = []
    pairs = 0
    for b in order:
        idx = candidates[b]
        if t_min is not None:
            flat = np.arange(n)[idx] if isinstance(idx, slice) else idx
            idx = flat[t[flat] > t_min[b]]
        flat_idx = np.arange(n)[idx] if isinstance(idx, slice) else idx
        if len(flat_idx) == 0:
            continue
        if len(flat_idx) <= BATCH_RAYS:  # few rays: tested together with the next small boxes
            batch.append((b, flat_idx))
            pairs += len(flat_idx)
            if pairs >= BATCH_PAIRS:
                _cast_batch(origin, dirs, boxes, half, cos, sin, batch, hit, max_t)
                batch, pairs = [], 0
            continue
        if batch:  # keep the order: the boxes before this one first
            _cast_batch(origin, dirs, boxes, half, cos, sin, batch, hit, max_t)
            batch, pairs = [], 0
        _cast_batch(origin, dirs, boxes, half, cos, sin, [(b, flat_idx)], hit, max_t)
    if batch:
        _cast_batch(origin, dirs, boxes, half, cos, sin, batch, hit, max_t)
    if surface is not None:
        surface[index != GROUND] = ROAD
    return Hits(t=t, index=index, axis=axis, sign=sign, surface=surface)


def _cast_batch(
    origin: np.ndarray,
    dirs: np.ndarray,
    boxes: Boxes,
    half: np.ndarray,
    cos: np.ndarray,
    sin: np.ndarray,
    batch: list[tuple[int, np.ndarray]],
    hit: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    max_t: float,
) -> None:
    """Slab-test the boxes of ``batch`` against their rays all at once, updating ``hit`` in place.

    ``batch`` holds ``(box, ray indices)`` in testing order. ``hit = (t, index, axis, sign)`` ends up exactly
    as testing the boxes one after the other would leave it (the nearest entry wins, ties go to the box
    tested first).
    """
    t, index, axis, sign = hit
    if len(batch) == 1:
        b, rows = batch[0]
        bb = np.full(len(rows), b)
        rank = np.zeros(len(rows), dtype=np.int64)
    else:
        rows = np.concatenate([r for _, r in batch])
        sizes = [len(r) for _, r in batch]
        bb = np.repeat(np.array([b for b, _ in batch]), sizes)
        rank = np.repeat(np.arange(len(batch)), sizes)
    d = dirs[rows]
    rel = origin[None] - boxes.center[bb]
    c, s = cos[bb], sin[bb]
    o_local = (c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1], rel[:, 2])
    d_local = (c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], d[:, 2])
    near, far = [], []
    with np.errstate(divide="ignore", invalid="ignore"):
        for k in range(3):
            inv = 1.0 / d_local[k]
            hk = half[bb, k]
            t1 = (-hk - o_local[k]) * inv
            t2 = (hk - o_local[k]) * inv
            near.append(np.fmin(t1, t2))  # fmin ignores the NaN of 0 * inf
            far.append(np.fmax(t1, t2))
    t_enter = np.maximum(np.maximum(near[0], near[1]), near[2])
    t_exit = np.minimum(np.minimum(far[0], far[1]), far[2])
    better = np.nonzero((t_enter <= t_exit) & (t_enter > 1e-9) & (t_enter < t[rows]) & (t_enter <= max_t))[0]
    if not len(better):
        return
    if len(batch) > 1:  # per ray the nearest entry, the first-tested box on a tie
        order = np.lexsort((rank[better], t_enter[better], rows[better]))
        ray_sorted = rows[better][order]
        first = np.ones(len(order), dtype=bool)
        first[1:] = ray_sorted[1:] != ray_sorted[:-1]
        better = better[order[first]]
    r = rows[better]
    te = t_enter[better]
    ax = np.where(te == near[0][better], 0, np.where(te == near[1][better], 1, 2)).astype(np.int8)
    d_ax = np.choose(ax, [d_local[0][better], d_local[1][better], d_local[2][better]])
    t[r] = te
    index[r] = bb[better]
    axis[r] = ax
    sign[r] = -np.sign(d_ax).astype(np.int8)


def _terrain_hits(
    origin: np.ndarray,
    dirs: np.ndarray,
    terrain: Terrain,
    t: np.ndarray,
    index: np.ndarray,
    surface: np.ndarray,
    max_t: float,
) -> None:
    """Move the ground hits of downward rays onto the two-level ground (in place).

    A ray over a raised cell at ``t1`` (where it crosses ``z = height``) hits its top. Otherwise its ground
    track from ``t1`` to ``t0`` (``z = 0``) is sampled every ``max(resolution, distance /
    MARCH_SAMPLES_PER_M)`` metres; the first raised sample is a kerb face hit, and without one the ray ends on
    the road at ``t0``.
    """
    h = terrain.height
    if origin[2] <= h:
        raise ValueError(f"terrain: the ray origin (z = {origin[2]:.3f} m) must lie above the raised ground")
    rays = np.nonzero(dirs[:, 2] < -1e-12)[0]
    if not len(rays):
        return
    d = dirs[rays]
    t0 = -origin[2] / d[:, 2]
    t1 = (h - origin[2]) / d[:, 2]
    top = terrain.is_raised(origin[None, :2] + t1[:, None] * d[:, :2]) & (t1 <= max_t)
    t[rays[top]] = t1[top]
    index[rays[top]] = GROUND
    surface[rays[top]] = RAISED
    speed = np.linalg.norm(d[:, :2], axis=1)  # ground metres per unit of t
    march = np.nonzero(~top & (t1 * speed <= MARCH_RANGE) & (t1 <= max_t))[0]
    if not len(march):
        return
    rays, d, t0, t1, speed = rays[march], d[march], t0[march], t1[march], speed[march]
    step = np.maximum(terrain.resolution, t1 * speed / MARCH_SAMPLES_PER_M)
    steps = np.maximum(np.ceil((t0 - t1) * speed / step), 1).astype(np.int64)
    # samples k = 1 .. steps of every ray (k = 0, at t1, is not raised), flattened in ray order
    owner = np.repeat(np.arange(len(rays)), steps)
    start = np.cumsum(steps) - steps
    k = np.arange(owner.size) - start[owner] + 1
    ts = t1[owner] + (t0 - t1)[owner] * (k / steps[owner])
    raised = terrain.is_raised(origin[None, :2] + ts[:, None] * d[owner, :2])
    hit_rays, first = np.unique(owner[raised], return_index=True)
    t_hit = ts[np.nonzero(raised)[0][first]]
    ok = t_hit <= max_t  # boxes are cast afterwards; until then a ray ends at most on the road plane
    rows = rays[hit_rays[ok]]
    t[rows] = t_hit[ok]
    index[rows] = GROUND
    surface[rows] = KERB


def face_normals(boxes: Boxes, hits: Hits, dirs: np.ndarray | None = None) -> np.ndarray:
    """``(n, 3)`` world outward normals of the box faces hit (``(0, 0, 1)`` on the ground, 0 for nothing).

    Kerb faces (``Hits.surface == KERB``) face the ray (horizontal, against ``dirs``, which they need).
    """
    n = len(hits.t)
    out = np.zeros((n, 3))
    out[hits.index == GROUND, 2] = 1.0
    if hits.surface is not None and dirs is not None:
        kerb = hits.surface == KERB
        if kerb.any():
            back = -dirs[kerb, :2]
            out[kerb, :2] = back / np.maximum(np.linalg.norm(back, axis=1, keepdims=True), 1e-12)
            out[kerb, 2] = 0.0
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
    """``(n, 3)`` hit points in the frame of the box hit: length, width and up axes, metres.

    The origin is the centre of the box's base; rows of rays that hit no box are undefined.
    """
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

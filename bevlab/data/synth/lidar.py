"""The roof LiDAR: 32 beams x ``azimuths`` firings per revolution, the same ray caster as the camera.

Each beam has its own azimuth phase (like a spinning multi-laser sensor, so angular bins of any width get
returns from several beams). Returns get 1 cm range noise, a 1 % dropout and an intensity by material.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bevlab.data.synth.boxes import Boxes
from bevlab.data.synth.materials import KERB, PAINT_WHITE, PAINT_YELLOW, TERRAIN, WALKWAY, ZEBRA, MaterialMap
from bevlab.data.synth.raycast import GROUND, Terrain, cast
from bevlab.data.synth.raycast import KERB as KERB_FACE
from bevlab.data.synth.sensors import Rig

RANGE_NOISE = 0.01
"""Std (m) of the range noise."""


@dataclass
class Sweep:
    """The ``n`` returns of one sweep (metres); rays that hit nothing within ``max_range`` are left out."""

    points_world: np.ndarray
    """``(n, 3)`` world coordinates of the returns."""
    points_sensor: np.ndarray
    """``(n, 3)`` the same in the LiDAR frame."""
    intensity: np.ndarray
    """``(n,)`` float in [0, 255]."""
    ring: np.ndarray
    """``(n,)`` int beam index 0..31 (0 = lowest)."""
    box: np.ndarray
    """``(n,)`` index of the box hit (into the boxes passed to ``simulate``), ``GROUND`` for the ground."""


def _ray_grid(rig: Rig) -> tuple[np.ndarray, np.ndarray]:
    step = 2 * np.pi / rig.azimuths
    az = (np.arange(rig.azimuths)[None, :] + rig.ring_phase[:, None]) * step - np.pi  # 32 A
    el = np.broadcast_to(rig.elevations[:, None], az.shape)
    dirs = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], -1)
    ring = np.broadcast_to(np.arange(len(rig.elevations))[:, None], az.shape)
    return dirs.reshape(-1, 3), ring.reshape(-1)


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def simulate(
    world_from_lidar: np.ndarray,
    rig: Rig,
    boxes: Boxes,
    materials: MaterialMap,
    rng: np.random.Generator,
    terrain: Terrain | None = None,
) -> Sweep:
    """One sweep from the pose ``world_from_lidar`` (4x4), over a flat ground or ``terrain``."""
    dirs_s, ring = _ray_grid(rig)
    rot = world_from_lidar[:3, :3]
    origin = world_from_lidar[:3, 3]
    dirs = dirs_s @ rot.T
    order = np.argsort(np.arctan2(dirs[:, 1], dirs[:, 0]), kind="stable")  # rays sorted by world azimuth
    dirs, ring = dirs[order], ring[order]
    az_sorted = np.arctan2(dirs[:, 1], dirs[:, 0])
    near = np.linalg.norm(boxes.center[:, :2] - origin[:2], axis=1) < rig.max_range + 30
    index = np.nonzero(near)[0]
    cand_boxes = boxes.subset(index)
    feet = cand_boxes.footprints()  # n 4 2
    rel = feet - origin[:2]
    half_diag = np.linalg.norm(feet[:, 0] - feet[:, 2], axis=1) / 2
    around = np.linalg.norm(cand_boxes.center[:, :2] - origin[:2], axis=1) <= half_diag + 0.5
    ac = np.arctan2(cand_boxes.center[:, 1] - origin[1], cand_boxes.center[:, 0] - origin[0])
    rel_az = _wrap(np.arctan2(rel[..., 1], rel[..., 0]) - ac[:, None])
    lo, hi = ac + rel_az.min(1) - 1e-3, ac + rel_az.max(1) + 1e-3
    # azimuth windows [a, b) of every box, split in two where they wrap around +-pi
    a0 = np.where(lo < -np.pi, -np.pi, lo)
    b0 = np.where(hi > np.pi, np.pi, hi)
    a1 = np.where(lo < -np.pi, lo + 2 * np.pi, -np.pi)
    b1 = np.where(lo < -np.pi, np.pi, np.where(hi > np.pi, hi - 2 * np.pi, -np.pi))
    i0, j0 = np.searchsorted(az_sorted, a0), np.searchsorted(az_sorted, b0)
    i1, j1 = np.searchsorted(az_sorted, a1), np.searchsorted(az_sorted, b1)
    wraps = (lo < -np.pi) | (hi > np.pi)
    candidates: list[np.ndarray | slice] = []
    for k in range(len(cand_boxes)):
        if around[k]:  # the sensor is (nearly) inside the footprint: every ray
            candidates.append(slice(None))
        elif wraps[k]:  # the pieces (-pi, hi), (lo + 2 pi, pi) or (lo, pi), (-pi, hi - 2 pi)
            candidates.append(np.concatenate([np.arange(i0[k], j0[k]), np.arange(i1[k], j1[k])]))
        else:
            candidates.append(np.arange(i0[k], j0[k]))
    feet = cand_boxes.footprints()
    reach = np.linalg.norm(feet[:, 0] - feet[:, 2], axis=1) / 2 + cand_boxes.size[:, 2] / 2
    t_min = np.maximum(np.linalg.norm(cand_boxes.center - origin, axis=1) - reach, 0.0)
    hits = cast(origin, dirs, cand_boxes, candidates, max_t=rig.max_range, t_min=t_min, terrain=terrain)
    keep = np.isfinite(hits.t) & (rng.random(len(dirs)) > 0.01)
    t = hits.t[keep] + rng.normal(0.0, RANGE_NOISE, keep.sum())
    pts = origin + t[:, None] * dirs[keep]
    box = hits.index[keep]
    intensity = np.empty(len(t))
    ground = box == GROUND
    mat = materials.lookup(pts[ground, :2])
    if hits.surface is not None:
        mat[hits.surface[keep][ground] == KERB_FACE] = KERB
    base = np.full(len(mat), 8.0)
    base[(mat == WALKWAY) | (mat == KERB)] = 22.0
    base[mat == TERRAIN] = 14.0
    base[np.isin(mat, (PAINT_WHITE, PAINT_YELLOW, ZEBRA))] = 75.0
    intensity[ground] = base
    intensity[~ground] = 10.0 + 40.0 * cand_boxes.color[box[~ground]].mean(1)
    intensity = np.clip(intensity * rng.uniform(0.8, 1.2, len(t)), 0, 255)
    sensor = (pts - origin) @ rot  # = rot.T @ (p - o)
    box_out = np.where(box >= 0, index[np.maximum(box, 0)], box)
    return Sweep(pts, sensor, intensity, ring[keep], box_out)

"""Camera rendering: float64 rays against the ground and the boxes, shaded, with noise.

Ground colour comes from the material raster (asphalt with noise, markings, zebra stripes, paving tiles,
grass/soil, kerb stones), boxes are shaded per face (sun + ambient) with their instance colour and simple
details (windows, wheels, facade windows, foliage noise, lamp heads, sign plates), the sky is a gradient, far
points fade into haze. Lighting varies per scene; Gaussian sensor noise is added before 8-bit quantisation.

One ray per pixel by default. Optionally (the ``study`` preset): ``supersample x supersample`` rays per pixel
averaged (anti-aliasing, like a high-resolution camera resized), a two-level ground with kerbs
(``raycast.Terrain``), sun shadows on the ground (``shadows.ShadowMap``) and a Gaussian lens blur.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import torch

from bevlab.data.synth.boxes import Boxes
from bevlab.data.synth.materials import (
    ASPHALT,
    CARPARK,
    KERB,
    PAINT_WHITE,
    PAINT_YELLOW,
    TERRAIN,
    WALKWAY,
    ZEBRA,
    MaterialMap,
)
from bevlab.data.synth.raycast import (
    GROUND,
    NOTHING,
    Hits,
    Terrain,
    cast,
    face_normals,
    local_points,
)
from bevlab.data.synth.raycast import KERB as KERB_FACE
from bevlab.data.synth.shadows import ShadowMap

VEHICLES = (
    "vehicle.car",
    "vehicle.truck",
    "vehicle.bus.rigid",
    "vehicle.construction",
    "vehicle.emergency.police",
    "vehicle.emergency.ambulance",
    "vehicle.trailer",
)


@dataclass
class Lighting:
    """The lighting of one scene: sun, ambient light, sky colours, haze, exposure and sensor noise."""

    sun: np.ndarray
    """Unit vector towards the sun, world."""
    sun_strength: float
    ambient: float
    tint: np.ndarray
    """RGB multiplier of direct light."""
    zenith: np.ndarray
    horizon: np.ndarray
    haze: float
    """Distance (m) at which the scene fades by 1/e into the horizon colour."""
    exposure: float
    noise: float
    """Std of the Gaussian sensor noise (0-1 scale)."""


def scene_lighting(
    rng: np.random.Generator,
    haze: tuple[float, float] = (150.0, 400.0),
    noise: tuple[float, float] = (0.008, 0.025),
) -> Lighting:
    """Draw the lighting of one scene, overcast or sunny.

    Args:
        rng: the stream every random choice is drawn from.
        haze: range (metres) that ``Lighting.haze`` is drawn from.
        noise: range (0-1 scale) that ``Lighting.noise`` is drawn from.
    """
    overcast = rng.random() < 0.3
    elevation = np.deg2rad(rng.uniform(15, 70))
    azimuth = rng.uniform(-np.pi, np.pi)
    sun = np.array(
        [np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), np.sin(elevation)]
    )
    warm = rng.uniform(0.0, 0.12)
    return Lighting(
        sun=sun,
        sun_strength=rng.uniform(0.15, 0.3) if overcast else rng.uniform(0.45, 0.7),
        ambient=rng.uniform(0.6, 0.75) if overcast else rng.uniform(0.4, 0.55),
        tint=np.array([1.0 + warm, 1.0, 1.0 - warm]),
        zenith=np.array([0.62, 0.64, 0.68])
        if overcast
        else np.array([0.25, 0.45, 0.80]) * rng.uniform(0.9, 1.1),
        horizon=np.array([0.78, 0.79, 0.80]) if overcast else np.array([0.75, 0.82, 0.90]),
        haze=rng.uniform(*haze),
        exposure=rng.uniform(0.85, 1.15),
        noise=rng.uniform(*noise),
    )


def _hash(i: np.ndarray, j: np.ndarray, seed: int) -> np.ndarray:
    h = (i * 374761393 + j * 668265263 + seed * 144665) & 0xFFFFFFFF
    h = ((h ^ (h >> 13)) * 1274126177) & 0xFFFFFFFF
    return ((h ^ (h >> 16)) & 0xFFFF) / 65535.0


def value_noise(x: np.ndarray, y: np.ndarray, scale: float, seed: int = 0) -> np.ndarray:
    """Smooth deterministic noise in [0, 1] with features about ``scale`` metres wide."""
    u, v = x / scale, y / scale
    i, j = np.floor(u).astype(np.int64), np.floor(v).astype(np.int64)
    fu, fv = u - i, v - j
    fu, fv = fu * fu * (3 - 2 * fu), fv * fv * (3 - 2 * fv)
    a, b = _hash(i, j, seed), _hash(i + 1, j, seed)
    c, d = _hash(i, j + 1, seed), _hash(i + 1, j + 1, seed)
    return (a * (1 - fu) + b * fu) * (1 - fv) + (c * (1 - fu) + d * fu) * fv


def ground_palette(style: dict) -> dict[int, np.ndarray]:
    """``(3,)`` base RGB in [0, 1] of every ground material id, from a location's ``style``."""
    a = style["asphalt"]
    w = 0.60 + style["walkway_tint"]
    g = style["terrain_green"]
    return {
        TERRAIN: np.array([0.30 + 0.12 * (1 - g), 0.38 + 0.04 * g, 0.20]),
        WALKWAY: np.array([w, w * 0.96, w * 0.90]),
        ASPHALT: np.array([a, a, a * 1.05]),
        CARPARK: np.array([a * 1.25, a * 1.22, a * 1.18]),
        PAINT_WHITE: np.array([0.86, 0.86, 0.84]),
        PAINT_YELLOW: np.array([0.86, 0.68, 0.12]),
        ZEBRA: np.array([0.90, 0.90, 0.88]),
        KERB: np.array([0.68, 0.67, 0.64]),
    }


def ground_colors(xy: np.ndarray, material: np.ndarray, palette: dict[int, np.ndarray]) -> np.ndarray:
    """``(n, 3)`` albedo of ground points: material colour with texture."""
    x, y = xy[:, 0], xy[:, 1]
    table = np.stack([palette[k] for k in range(len(palette))])
    col = table[material].copy()
    fine = value_noise(x, y, 0.35, 1)
    coarse = value_noise(x, y, 5.0, 2)
    col *= (0.88 + 0.16 * fine + 0.10 * (coarse - 0.5))[:, None]
    paving = material == WALKWAY
    if paving.any():
        gu = np.abs(((x[paving] / 0.6) % 1.0) - 0.5) > 0.44
        gv = np.abs(((y[paving] / 0.6) % 1.0) - 0.5) > 0.44
        col[paving] *= np.where(gu | gv, 0.8, 1.0)[:, None]
    grass = material == TERRAIN
    if grass.any():
        soil = value_noise(x[grass], y[grass], 3.0, 3)[:, None]
        col[grass] = col[grass] * (1 - 0.4 * soil) + np.array([0.45, 0.38, 0.28]) * 0.4 * soil
    return col


_PERSONS = ("human.pedestrian.adult", "human.pedestrian.wheelchair", "human.pedestrian.personal_mobility")


def box_albedo(boxes: Boxes, hits: Hits, local: np.ndarray, on_box: np.ndarray) -> np.ndarray:
    """``(m, 3)`` albedo of the box hits ``on_box`` (a mask over rays), with per-style details."""
    b = hits.index[on_box]
    col = boxes.color[b].astype(np.float64)
    names, kind = np.unique(boxes.name, return_inverse=True)  # per-box flags, looked up per ray
    kind = kind.reshape(-1)[b]
    flag = lambda *which: np.isin(names, which)[kind]
    z = local[on_box, 2]
    h = boxes.size[b, 2]
    along = local[on_box, 0]
    side = hits.axis[on_box] != 2
    vehicle = flag(*VEHICLES)
    window = vehicle & side & (z > 0.58 * h) & (z < 0.88 * h) & ~flag("vehicle.trailer")
    col[window] = np.array([0.12, 0.14, 0.18])
    wheels = vehicle & side & (z < 0.32)
    col[wheels] = np.array([0.06, 0.06, 0.06])
    person = flag(*_PERSONS)
    legs = person & (z < 0.48 * h)
    col[legs] *= 0.45
    head = person & (z > 0.88 * h)
    col[head] = np.array([0.55, 0.40, 0.30])
    cone = flag("movable_object.trafficcone")
    col[cone & (z > 0.5 * h) & (z < 0.7 * h)] = np.array([0.95, 0.95, 0.95])
    building = flag("building")
    if building.any():
        lateral = np.where(hits.axis[on_box] == 0, local[on_box, 1], along)[building]
        zb = z[building]
        win = side[building] & ((zb % 3.2) > 1.0) & ((zb % 3.2) < 2.3) & ((lateral % 3.5) > 1.0) & (zb > 1.2)
        cb = col[building]
        cb[win] = cb[win] * 0.35 + np.array([0.10, 0.14, 0.20])
        col[building] = cb
    bollard = flag("bollard")
    col[bollard & (z > 0.72 * h) & (z < 0.84 * h)] = np.array([0.9, 0.9, 0.88])
    crown = flag("tree_crown", "hedge")
    if crown.any():
        n = value_noise(along[crown] * 3 + z[crown], local[on_box, 1][crown] * 3 + z[crown], 0.4, 7)
        col[crown] *= (0.7 + 0.6 * n)[:, None]
    return col


_EDGES = np.array([(a, b) for a in range(8) for b in range(a + 1, 8) if bin(a ^ b).count("1") == 1])
"""The 12 edges of ``Boxes.corners()`` (corner indices differing in one sign bit)."""


def box_rectangles(
    boxes: Boxes, cam_from_world: np.ndarray, k: np.ndarray, near: float = 0.05
) -> tuple[np.ndarray, np.ndarray]:
    """Per box, the pixel rectangle around its projection and a lower bound of its depth.

    Args:
        boxes: the ``n`` boxes.
        cam_from_world: 4x4 world-to-camera transform (OpenCV axes).
        k: 3x3 intrinsics.
        near: the boxes are clipped to camera depth > ``near`` (metres) before projecting.

    Returns:
        ``(n, 4)`` int64 rectangles ``(u0, v0, u1, v1)`` in pixels, with a pixel of margin, not clipped to any
        image (empty when ``u1 <= u0``), and ``(n,)`` lower bounds of the boxes' camera depth (metres, >= 0).
    """
    corners = boxes.corners()  # n 8 3
    cam = corners @ cam_from_world[:3, :3].T + cam_from_world[:3, 3]
    rect = np.zeros((len(boxes), 4), dtype=np.int64)
    depth = cam[..., 2]
    front = (depth > near).all(1)
    for i in np.nonzero(~front)[0]:
        c = cam[i]
        if (c[:, 2] <= near).all():
            continue  # wholly behind: an empty rectangle
        pts = c[c[:, 2] > near]  # straddles the image plane: add where the edges cross depth = near
        a, b = c[_EDGES[:, 0]], c[_EDGES[:, 1]]
        cross = (a[:, 2] - near) * (b[:, 2] - near) < 0
        f = (near - a[cross, 2]) / (b[cross, 2] - a[cross, 2])
        pts = np.concatenate([pts, a[cross] + f[:, None] * (b[cross] - a[cross])])
        uv = pts @ k.T
        uv = uv[:, :2] / uv[:, 2:]
        lo, hi = np.clip(uv.min(0), -1e6, 1e6), np.clip(uv.max(0), -1e6, 1e6)
        rect[i] = (np.floor(lo[0]) - 1, np.floor(lo[1]) - 1, np.ceil(hi[0]) + 2, np.ceil(hi[1]) + 2)
    if front.any():
        uv = cam[front] @ k.T  # boxes wholly in front: all at once
        uv = uv[..., :2] / uv[..., 2:]
        lo, hi = np.clip(uv.min(1), -1e6, 1e6), np.clip(uv.max(1), -1e6, 1e6)
        rect[front] = np.concatenate([np.floor(lo) - 1, np.ceil(hi) + 2], 1).astype(np.int64)
    return rect, np.maximum(depth.min(1), 0.0)  # a convex box's nearest depth is at a corner


def _candidates(
    boxes: Boxes, cam_from_world: np.ndarray, k: np.ndarray, hw: tuple[int, int], near: float = 0.05
):
    """Per box, the flat indices of the pixels of its ``box_rectangles`` rectangle, and its depth bound.

    The rectangles are clipped to the ``hw`` image; pixel ``(v, u)`` has the index ``v * W + u``.
    """
    h, w = hw
    rect, nearest = box_rectangles(boxes, cam_from_world, k, near)
    out = []
    for u0, v0, u1, v1 in rect:
        u0, v0, u1, v1 = max(u0, 0), max(v0, 0), min(u1, w), min(v1, h)
        if u1 <= u0 or v1 <= v0:
            out.append(np.zeros(0, dtype=np.int64))
            continue
        rows, cols = np.mgrid[v0:v1, u0:u1]
        out.append((rows * w + cols).ravel())
    return out, nearest


SUPERSAMPLE_DEPTH = 15.0
"""Supersampling covers the image rows of the ground beyond this distance (m)..."""
SUPERSAMPLE_ABOVE = np.deg2rad(2.0)
"""... up to this elevation above the horizon (distant vehicles, kerbs, poles, building bases)."""


def far_band(world_from_cam: np.ndarray, k: np.ndarray, hw: tuple[int, int]) -> tuple[int, int]:
    """The image rows ``[r0, r1)`` of the far field; ``(0, 0)`` when there are none.

    They are the rows where a ray of the left, centre or right column meets level ground beyond
    ``SUPERSAMPLE_DEPTH`` or rises less than ``SUPERSAMPLE_ABOVE`` above the horizon.
    """
    h, w = hw
    v, u = np.mgrid[0:h, 0 : w : max(1, (w - 1) // 2)].astype(np.float64)
    pix = np.stack([u.ravel(), v.ravel(), np.ones(u.size)], 1)
    dirs = pix @ np.linalg.inv(k).T @ world_from_cam[:3, :3].T
    elevation = np.arctan2(dirs[:, 2], np.linalg.norm(dirs[:, :2], axis=1))
    lowest = -np.arctan2(world_from_cam[2, 3], SUPERSAMPLE_DEPTH)
    rows = np.nonzero(((elevation >= lowest) & (elevation <= SUPERSAMPLE_ABOVE)).reshape(u.shape).any(1))[0]
    return (int(rows.min()), int(rows.max()) + 1) if len(rows) else (0, 0)


_RAYS: dict[bytes, np.ndarray] = {}


def pixel_rays(k: np.ndarray, world_from_cam: np.ndarray, hw: tuple[int, int]) -> np.ndarray:
    """``(H * W, 3)`` world directions of pixel centres, scaled so that the ray parameter is camera depth."""
    key = np.asarray(k, np.float64).tobytes() + np.asarray(hw, np.int64).tobytes()
    if key not in _RAYS:
        h, w = hw
        v, u = np.mgrid[0:h, 0:w].astype(np.float64)
        pix = np.stack([u.ravel(), v.ravel(), np.ones(h * w)], 1)
        if len(_RAYS) >= 2:  # two cameras at a time (an image and its supersampled band)
            _RAYS.pop(next(iter(_RAYS)))
        _RAYS[key] = pix @ np.linalg.inv(k).T
    return _RAYS[key] @ world_from_cam[:3, :3].T


def render(
    world_from_cam: np.ndarray,
    k: np.ndarray,
    hw: tuple[int, int],
    boxes: Boxes,
    materials: MaterialMap,
    palette: dict[int, np.ndarray],
    light: Lighting,
    rng: np.random.Generator,
    max_distance: float = 400.0,
    *,
    terrain: Terrain | None = None,
    shadows: ShadowMap | None = None,
    supersample: int = 1,
    blur: float = 0.0,
) -> tuple[np.ndarray, Hits]:
    """Render one image.

    Args:
        world_from_cam: 4x4 camera pose (OpenCV axes).
        k: 3x3 intrinsics.
        hw: image size ``(H, W)``, pixels.
        boxes: every box that may be visible (objects and occluders).
        materials: the town's ground-material raster.
        palette: base colours of the ground materials (``ground_palette``).
        light: the scene's lighting.
        rng: the stream the sensor noise is drawn from.
        max_distance: rays end at this camera depth (metres); boxes centred beyond half of it are skipped.
        terrain: a two-level ground with kerbs (None: flat).
        shadows: shadowed ground (None: no shadows).
        supersample: rays per pixel side in the far field (``far_band``; their colours are averaged).
        blur: std (pixels of this image) of a Gaussian lens blur (0: none).

    Returns:
        ``(H, W, 3)`` uint8 RGB and the hits of the rays through the pixel centres (``Hits.index`` indexes
        ``boxes``, ``Hits.point`` is set).
    """
    color, hits = _shade(
        world_from_cam, k, hw, boxes, materials, palette, light, max_distance, terrain, shadows
    )
    if supersample > 1:
        from bevlab.geometry import scale_intrinsics

        r0, r1 = far_band(world_from_cam, k, hw)
        if r1 > r0:
            s = int(supersample)
            k_band = scale_intrinsics(torch.tensor(k, dtype=torch.float64), tuple(hw), (hw[0] * s, hw[1] * s))
            k_band = k_band.numpy()
            k_band[1, 2] -= r0 * s  # the rows r0 * s .. r1 * s of the s times larger image
            band, _ = _shade(
                world_from_cam,
                k_band,
                ((r1 - r0) * s, hw[1] * s),
                boxes,
                materials,
                palette,
                light,
                max_distance,
                terrain,
                shadows,
            )
            band = band.reshape(r1 - r0, s, hw[1], s, 3).mean((1, 3))
            color.reshape(hw[0], hw[1], 3)[r0:r1] = band
    if blur > 0:
        img = cv2.GaussianBlur(
            color.reshape(hw[0], hw[1], 3), (0, 0), sigmaX=blur, borderType=cv2.BORDER_REFLECT
        )
        color = img.reshape(-1, 3)
    color = color * light.exposure + rng.normal(0.0, light.noise, color.shape)
    image = (np.clip(color, 0.0, 1.0) * 255 + 0.5).astype(np.uint8).reshape(hw[0], hw[1], 3)
    return image, hits


def _shade(
    world_from_cam: np.ndarray,
    k: np.ndarray,
    hw: tuple[int, int],
    boxes: Boxes,
    materials: MaterialMap,
    palette: dict[int, np.ndarray],
    light: Lighting,
    max_distance: float,
    terrain: Terrain | None,
    shadows: ShadowMap | None,
) -> tuple[np.ndarray, Hits]:
    """``(H * W, 3)`` linear colour (before exposure and noise) and the hits of one ray per pixel."""
    origin = world_from_cam[:3, 3]
    dirs = pixel_rays(k, world_from_cam, hw)
    cam_from_world = np.linalg.inv(world_from_cam)
    rel = boxes.center - origin
    near = np.linalg.norm(rel[:, :2], axis=1) < max_distance * 0.5
    cand_boxes = boxes.subset(np.nonzero(near)[0])
    cands, nearest = _candidates(cand_boxes, cam_from_world, k, hw)
    hits = cast(origin, dirs, cand_boxes, cands, max_t=max_distance, t_min=nearest, terrain=terrain)
    # map candidate indices back to the caller's box indices
    idx = np.nonzero(near)[0]
    on_box = hits.index >= 0
    points = hits.points(origin, dirs)
    normals = face_normals(cand_boxes, hits, dirs)
    color = np.zeros((len(dirs), 3))

    ground = hits.index == GROUND
    material = materials.lookup(points[ground, :2])
    if hits.surface is not None:
        material[hits.surface[ground] == KERB_FACE] = KERB
    color[ground] = ground_colors(points[ground, :2], material, palette)
    if on_box.any():
        local = local_points(cand_boxes, hits, points)
        color[on_box] = box_albedo(cand_boxes, hits, local, on_box)
    direct = np.clip(normals @ light.sun, 0.0, None)
    if shadows is not None:
        shade = np.zeros(len(dirs), dtype=bool)
        shade[ground] = shadows.lookup(points[ground, :2])
        direct[shade] = 0.0
    lit = light.ambient + light.sun_strength * direct
    color = color * lit[:, None] * light.tint

    sky = hits.index == NOTHING
    elev = dirs[:, 2] / np.linalg.norm(dirs, axis=1)
    mix = np.clip(elev, 0.0, 1.0) ** 0.6
    color[sky] = light.horizon * (1 - mix[sky, None]) + light.zenith * mix[sky, None]
    dist = np.where(sky, np.inf, np.linalg.norm(points - origin, axis=1))
    fade = np.exp(-np.where(sky, 0.0, dist) / light.haze)[:, None]
    color = np.where(sky[:, None], color, color * fade + light.horizon * (1 - fade))
    hits.index = np.where(on_box, idx[np.maximum(hits.index, 0)], hits.index)
    hits.point = points
    return color, hits

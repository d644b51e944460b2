"""The world: towns per location, scenes (ego drive + traffic + lighting) and what the sensors see.

Everything is a pure function of ``(params, seed)``: a town from ``(seed, location)``, a scene from
``(seed, scene index)``, a sensor rig from ``(seed, format, scene index)``, so any process can rebuild exactly
the part it needs and both output formats show the same world.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from bevlab.data.synth.boxes import Boxes
from bevlab.data.synth.layout import LOCATIONS, Location, build_location
from bevlab.data.synth.lidar import Sweep, simulate
from bevlab.data.synth.materials import MaterialMap, build_material_map
from bevlab.data.synth.objects import Track, populate, tracks_to_boxes
from bevlab.data.synth.presets import STEPS_PER_KEYFRAME, SWEEP_HZ, SynthParams, resolve_params
from bevlab.data.synth.raycast import Terrain, cast
from bevlab.data.synth.render import Lighting, box_rectangles, ground_palette, render, scene_lighting
from bevlab.data.synth.seeding import rng
from bevlab.data.synth.sensors import AV2_CAMERA, NUSCENES_CAMERA, Rig, make_rig, world_from_ego
from bevlab.data.synth.shadows import build_shadow_map, shadow_polygons
from bevlab.data.synth.trajectory import drive, random_route

FIRST_SCENE_NUMBER = 5000
"""Scene names start at ``scene-5000`` (real nuScenes scene numbers end at 1110)."""
EGO_SIZE = (1.9, 4.7, 1.6)
"""Ego vehicle (width, length, height); its origin is the rear axle on the ground, 1.35 m behind the
centre."""
ANNOTATION_RADIUS = 80.0
"""Objects are annotated when their centre is within this distance (m) of the ego."""
VISIBILITY_BINS = (0.4, 0.6, 0.8)
"""nuScenes visibility tokens "1".."4": visible fraction below 40 %, 60 %, 80 %, above."""
FURNITURE_RANGE = 100.0
"""Street furniture (``SMALL_KINDS``) farther than this (m) from the ego is not rendered."""
SMALL_KINDS = ("lamp_head", "sign_post", "sign", "bollard", "bin")
KERB_WIDTH = 0.25
"""Width (m) of the kerb stone band at the edge of the walkways, in a world with kerbs."""


@dataclass(frozen=True)
class ScenePlan:
    """Scene ``index`` before it is built: its name (``scene-5000``, ...), location and split."""

    index: int
    name: str
    location: str
    split: str
    """``train``, ``val`` or ``test`` (scene-disjoint, see :func:`scene_splits`)."""


def scene_splits(n: int) -> list[str]:
    """The split (``train``, ``val`` or ``test``) of each of ``n`` scenes, about 20 % held out.

    The held-out scenes are spread evenly (so over all locations) and alternate between ``val`` (checkpoint
    selection) and ``test`` (reported figures). At least one val and one test scene from 4 scenes on; 2-3
    scenes hold out one val scene only (its data modules then report on val, and say so); 1 scene is
    ``train``.
    """
    if n < 2:
        return ["train"] * n
    held = max(1, int(round(n / 5)))
    if n >= 4:
        held = max(2, held)
    splits = ["train"] * n
    for k in range(held):
        splits[int((k + 0.5) * n / held)] = "val" if k % 2 == 0 else "test"
    return splits


@dataclass
class Scene:
    """One drive: ego poses and object tracks at 10 Hz steps (a keyframe every ``STEPS_PER_KEYFRAME``)."""

    plan: ScenePlan
    times: np.ndarray
    """``(T,)`` seconds from the scene start."""
    ego_xy: np.ndarray
    ego_yaw: np.ndarray
    tracks: list[Track]
    lighting: Lighting
    terrain: Terrain | None = None
    """The two-level ground (objects standing on raised cells are lifted onto them); None when flat."""

    @property
    def keyframe_steps(self) -> list[int]:
        """Steps of the nuScenes keyframes: every ``STEPS_PER_KEYFRAME``-th from step 0."""
        return list(range(0, len(self.times), STEPS_PER_KEYFRAME))

    def world_from_ego(self, step: int) -> np.ndarray:
        """4x4 ego pose at ``step`` (ego frame: rear axle on the ground, x forward, y left, z up)."""
        return world_from_ego(self.ego_xy[step], self.ego_yaw[step])

    def boxes(self, step: int) -> Boxes:
        """Every object at ``step`` (``Boxes.ident`` = track index)."""
        boxes = tracks_to_boxes(self.tracks, step)
        if self.terrain is not None and len(boxes):
            boxes.center[:, 2] += self.terrain.z(boxes.center[:, :2])
        return boxes

    def annotated(self, step: int) -> np.ndarray:
        """Track indices annotated at ``step`` (centre within ``ANNOTATION_RADIUS`` of the ego)."""
        if not self.tracks:
            return np.zeros(0, dtype=np.int64)
        xy = np.array([t.xy[step] for t in self.tracks])
        return np.nonzero(np.linalg.norm(xy - self.ego_xy[step], axis=1) <= ANNOTATION_RADIUS)[0]


@dataclass
class Observation:
    """What the sensors of one frame recorded, and the ground truth to relate it to the world."""

    image: np.ndarray
    """``(H, W, 3)`` uint8 RGB."""
    sweep: Sweep
    world_from_cam: np.ndarray
    world_from_lidar: np.ndarray
    objects: Boxes
    """Every object at this step (``ident`` = track index)."""
    pixel_box: np.ndarray
    """``(H, W)`` int: index into ``objects`` (>= 0), ``-1`` ground, ``-2`` sky, ``<= -3`` an occluder."""
    pixel_point: np.ndarray
    """``(H, W, 3)`` float32 world point each pixel sees (inf / nan for the sky)."""
    lidar_points_per_track: dict[int, int]
    visibility: dict[int, float]
    """Visible fraction per track index (in this camera)."""


def _ego_footprints(xy: np.ndarray, yaw: np.ndarray, margin: float = 1.0) -> np.ndarray:
    w, length, _ = EGO_SIZE
    c, s = np.cos(yaw), np.sin(yaw)
    fwd = np.stack([c, s], -1)
    left = np.stack([-s, c], -1)
    centre = xy + 1.35 * fwd
    hl, hw = length / 2 + margin, w / 2 + margin
    return np.stack(
        [
            centre - hl * fwd - hw * left,
            centre + hl * fwd - hw * left,
            centre + hl * fwd + hw * left,
            centre - hl * fwd + hw * left,
        ],
        1,
    )


class World:
    """The synthetic world of ``(params, seed)``; towns, materials and scenes are built on first use."""

    def __init__(self, params: SynthParams, seed: int = 0):
        """Plan the scenes; nothing is built yet.

        Args:
            params: resolved parameters (``resolve_params``).
            seed: the world's seed.
        """
        self.params = params
        self.seed = int(seed)
        self.scenes = [
            ScenePlan(i, f"scene-{FIRST_SCENE_NUMBER + i:04d}", LOCATIONS[i % len(LOCATIONS)], split)
            for i, split in enumerate(scene_splits(params.scenes))
        ]
        self._locations: dict[str, Location] = {}
        self._materials: tuple[str, MaterialMap] | None = None
        self._shadow_cache: tuple[tuple[int, str], dict[int, np.ndarray]] | None = None

    @cached_property
    def locations_used(self) -> list[str]:
        """The locations with at least one scene, in ``LOCATIONS`` order."""
        return [loc for loc in LOCATIONS if any(s.location == loc for s in self.scenes)]

    def location(self, name: str) -> Location:
        """The town of location ``name``, built on first use and kept.

        Raises:
            ValueError: ``name`` is not one of ``LOCATIONS``.
        """
        if name not in LOCATIONS:
            raise ValueError(f"unknown location {name!r}; locations are {', '.join(LOCATIONS)}")
        if name not in self._locations:
            self._locations[name] = build_location(name, self.params, rng(self.seed, "location", name))
        return self._locations[name]

    def materials(self, name: str) -> MaterialMap:
        """The ground-material raster of a location (one kept in memory at a time)."""
        if self._materials is None or self._materials[0] != name:
            kerb = KERB_WIDTH if self.params.kerb_height > 0 else 0.0
            self._materials = (
                name,
                build_material_map(self.location(name), self.params.material_resolution, kerb_width=kerb),
            )
        return self._materials[1]

    def terrain(self, name: str) -> Terrain | None:
        """The two-level ground of a location (None in a flat world)."""
        if self.params.kerb_height <= 0:
            return None
        return self.materials(name).terrain(self.params.kerb_height)

    def scene(self, index: int) -> Scene:
        """Scene ``index``: ego drive, traffic and lighting (built anew on every call, not kept)."""
        plan = self.scenes[index]
        loc = self.location(plan.location)
        r = rng(self.seed, "scene", index)
        times = np.arange(self.params.steps_per_scene) / SWEEP_HZ
        v_max = r.uniform(6.0, 12.5)
        duration = float(times[-1])
        route, s0 = random_route(loc, r, v_max * duration + 40.0)
        s = drive(route, s0, v_max, times)
        ego_xy, ego_yaw = route.pose(s)
        tracks = populate(
            loc,
            r,
            times,
            ego_xy,
            _ego_footprints(ego_xy, ego_yaw),
            density=self.params.traffic_density,
            mix=self.params.traffic_mix,
            kerbside=self.params.kerbside_parking,
            ego_route=(route, s),
        )
        lighting = scene_lighting(r, haze=self.params.haze, noise=self.params.sensor_noise)
        return Scene(plan, times, ego_xy, ego_yaw, tracks, lighting, self.terrain(plan.location))

    def _shadows(self, scene: Scene, objects: Boxes, occluders: Boxes, centre: np.ndarray):
        """The shadows around ``centre`` (the static occluders' polygons are kept per scene)."""
        key = (scene.plan.index, scene.plan.location)
        if self._shadow_cache is None or self._shadow_cache[0] != key:
            occ = self.location(scene.plan.location).occluders
            self._shadow_cache = (
                key,
                dict(zip(occ.ident.tolist(), shadow_polygons(occ, scene.lighting.sun), strict=True)),
            )
        cached = self._shadow_cache[1]
        every = Boxes.concat([objects, occluders])
        polys = shadow_polygons(objects, scene.lighting.sun) + [cached[int(i)] for i in occluders.ident]
        return build_shadow_map(every, scene.lighting.sun, centre, polygons=polys)

    def rig(self, fmt: str, index: int) -> Rig:
        """The sensor rig of scene ``index`` for ``fmt`` (``"nuscenes"`` or ``"av2"``), at its image size."""
        size = self.params.image_size if fmt == "nuscenes" else self.params.av2_image_size
        return make_rig(fmt, size, self.params.lidar_azimuths, rng(self.seed, "rig", fmt, index))

    def occluders_near(self, location: str, xy: np.ndarray, radius: float = 160.0) -> Boxes:
        """The occluders of ``location`` centred within ``radius`` metres (on the ground) of world ``xy``."""
        occ = self.location(location).occluders
        return occ.subset(np.nonzero(np.linalg.norm(occ.center[:, :2] - xy, axis=1) < radius)[0])

    def observe(self, scene: Scene, step: int, rig: Rig, fmt: str) -> Observation:
        """Render the camera and simulate the LiDAR of ``scene`` at ``step``."""
        loc = self.location(scene.plan.location)
        materials = self.materials(scene.plan.location)
        world_from_ego_ = scene.world_from_ego(step)
        world_from_cam = world_from_ego_ @ rig.ego_from_cam
        world_from_lidar = world_from_ego_ @ rig.ego_from_lidar
        objects = scene.boxes(step)
        occluders = self.occluders_near(scene.plan.location, scene.ego_xy[step])
        small = np.isin(occluders.name, SMALL_KINDS)
        if small.any():  # street furniture beyond FURNITURE_RANGE is below a pixel: left out
            far = np.linalg.norm(occluders.center[:, :2] - scene.ego_xy[step], axis=1) > FURNITURE_RANGE
            occluders = occluders.subset(np.nonzero(~(small & far))[0])
        every = Boxes.concat([objects, occluders])
        noise = rng(self.seed, "noise", fmt, scene.plan.index, step)
        terrain = self.terrain(scene.plan.location)
        p = self.params
        real_width = (NUSCENES_CAMERA if fmt == "nuscenes" else AV2_CAMERA)["size"][1]
        image, hits = render(
            world_from_cam,
            rig.intrinsics,
            rig.image_size,
            every,
            materials,
            ground_palette(loc.style),
            scene.lighting,
            noise,
            terrain=terrain,
            shadows=self._shadows(scene, objects, occluders, world_from_cam[:2, 3]) if p.shadows else None,
            supersample=p.supersample,
            blur=p.optics_blur * rig.image_size[1] / real_width,
        )
        sweep = simulate(world_from_lidar, rig, every, materials, noise, terrain=terrain)
        n = len(objects)
        pixel_box = np.where(hits.index >= n, -3 - (hits.index - n), hits.index).reshape(rig.image_size)
        on_obj = sweep.box[(sweep.box >= 0) & (sweep.box < n)]
        counts = np.bincount(objects.ident[on_obj], minlength=len(scene.tracks)) if n else np.zeros(0, int)
        return Observation(
            image=image,
            sweep=sweep,
            world_from_cam=world_from_cam,
            world_from_lidar=world_from_lidar,
            objects=objects,
            pixel_box=pixel_box,
            pixel_point=hits.point.astype(np.float32).reshape(*rig.image_size, 3),
            lidar_points_per_track=dict(enumerate(counts.tolist())),
            visibility=_visibility(world_from_cam, rig, objects, every, terrain),
        )


def _visibility(
    world_from_cam: np.ndarray, rig: Rig, objects: Boxes, every: Boxes, terrain: Terrain | None = None
) -> dict[int, float]:
    """The visible fraction (0 to 1) of each object in the camera, by track index.

    It is the fraction of 27 points spread through the object that project into the image and whose line of
    sight from the camera meets that object first.
    """
    if not len(objects):
        return {}
    g = np.array([-0.42, 0.0, 0.42])
    local = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)  # 27 3 in units of l, w, h
    pts = (
        np.einsum("nij,nkj->nki", objects.rotation(), local[None] * objects.size[:, None][..., [1, 0, 2]])
        + objects.center[:, None]
    )  # n 27 3
    origin = world_from_cam[:3, 3]
    cam_from_world = np.linalg.inv(world_from_cam)
    cam = pts @ cam_from_world[:3, :3].T + cam_from_world[:3, 3]
    uv = cam @ rig.intrinsics.T
    with np.errstate(divide="ignore", invalid="ignore"):
        u, v = uv[..., 0] / uv[..., 2], uv[..., 1] / uv[..., 2]
    h, w = rig.image_size
    in_image = (cam[..., 2] > 0.1) & (u >= -0.5) & (u < w - 0.5) & (v >= -0.5) & (v < h - 0.5)
    seen = np.zeros(in_image.shape, dtype=bool)
    look = np.nonzero(in_image)  # (object, point) pairs in the image
    if len(look[0]):
        targets = pts[look]
        dirs = targets - origin
        # only boxes that can meet a sight line: within its length (plus the box's half diagonal) of the
        # camera, and not wholly behind it (the others never give a hit, so leaving them out changes nothing)
        reach = np.linalg.norm(dirs, axis=1).max() + np.linalg.norm(every.size, axis=1) / 2 + 1.0
        dist = np.linalg.norm(every.center - origin, axis=1)
        near = np.nonzero((dist < ANNOTATION_RADIUS + 60) & (dist < reach))[0]
        # a box can block a sight line only where it covers the target's pixel
        rect, _ = box_rectangles(every.subset(near), cam_from_world, rig.intrinsics)
        pu, pv = u[look], v[look]
        candidates = [
            np.nonzero((pu >= u0) & (pu < u1) & (pv >= v0) & (pv < v1))[0] for u0, v0, u1, v1 in rect
        ]
        hits = cast(origin, dirs, every.subset(near), candidates, max_t=1.0 + 1e-6, terrain=terrain)
        first = near[np.maximum(hits.index, 0)]
        seen[look] = (hits.index >= 0) & (first == look[0])
    return {int(objects.ident[i]): float(seen[i].mean()) for i in range(len(objects))}


def build_world(preset: str | SynthParams = "small", seed: int = 0, **overrides) -> World:
    """The world of a preset (its name or a ``SynthParams``) and seed.

    ``overrides`` go to ``resolve_params`` (``scenes``, ``samples_per_scene``, ``image_size``).

    Raises:
        ValueError: an unknown preset, or an override out of range.
    """
    return World(resolve_params(preset, **overrides), seed)

"""Size presets of the synthetic world and the resolved parameter set every other module reads.

``tiny`` is for unit tests (seconds), ``small`` for the quickstart (a light model learns in a few CPU
minutes),
``benchmark`` for the ablation reproduction (enough scenes and variety for stable validation numbers),
``study`` for the CPU ablation study: a world as hard as real roads where it matters for BEV processing
(raised kerbs, street furniture, kerb-side parking, varied layouts, denser traffic, a camera whose far field
is soft like a real 1600 x 900 camera's, downsampled). The fields after ``traffic_density`` switch those
properties on; their defaults keep ``tiny`` / ``small`` / ``benchmark`` exactly as they were (and out of the
folder's identity, ``to_dict``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

KEYFRAME_HZ = 2.0
"""nuScenes keyframe rate."""
SWEEP_HZ = 10.0
"""Simulation and Argoverse 2 LiDAR/camera rate; nuScenes keyframes are every fifth step."""
STEPS_PER_KEYFRAME = int(round(SWEEP_HZ / KEYFRAME_HZ))


def _realism(default: Any) -> Any:
    return field(default=default, metadata={"realism": True})


@dataclass(frozen=True)
class SynthParams:
    """Everything that decides what the generator writes (the output folder's identity, with the seed)."""

    scenes: int
    """Number of scenes (nuScenes scenes = Argoverse 2 logs), spread over the four locations."""
    samples_per_scene: int
    """Keyframes per scene at 2 Hz; an Argoverse 2 log has ``5 * (samples - 1) + 1`` sweeps at 10 Hz."""
    image_size: tuple[int, int]
    """nuScenes CAM_FRONT (H, W); intrinsics are the real camera's, scaled."""
    av2_image_size: tuple[int, int]
    """Argoverse 2 ring_front_center (H, W), portrait like the real 2048 x 1550 camera."""
    blocks: tuple[int, int]
    """Town size as road-lattice nodes per side (min, max), drawn per location."""
    block_size: tuple[float, float] = (70.0, 120.0)
    """Distance between lattice nodes in metres (min, max)."""
    lidar_azimuths: int = 1080
    """LiDAR firings per revolution per beam (32 beams)."""
    material_resolution: float = 0.1
    """Metres per cell of the ground-texture raster."""
    traffic_density: float = 1.0
    """Multiplier of parked and moving objects."""
    # realism (defaults: off; left out of ``to_dict`` at their defaults)
    kerb_height: float = _realism(0.0)
    """Height (m) of everything outside the drivable area (walkways, verges, blocks) above the road, with a
    kerb stone at the walkway's edge; 0: a flat world."""
    roadside: float = _realism(0.0)
    """Density of unannotated street furniture (lamp posts, sign posts, bollards, bins at the kerb; hedges at
    the back of walkways); 0: none, 1: about a lamp post per 25 m of road side."""
    layout: str = _realism("regular")
    """Town style ranges: ``regular``, or ``varied`` (curvier and more curved roads, 1-3 lanes per direction,
    2.8-3.9 m lanes, more parking strips, 1.6-5 m walkways, smaller and larger blocks)."""
    kerbside_parking: float = _realism(0.0)
    """Parking on kerbs and lanes: the share of cars on parking strips standing partly on the walkway, and the
    rate (per 100 m of road side without a strip) of vehicles parked at the kerb in the outer lane."""
    traffic_mix: str = _realism("default")
    """Traffic ``default``, or ``study``: more parked and moving cars, buses and trucks, pedestrians and
    construction zones, towards nuScenes' class shares in the grid (docs/synthetic.md)."""
    supersample: int = _realism(1)
    """Camera rays per pixel side in the far field (the rows of the ground beyond 15 m up to 2 degrees above
    the horizon, ``render.far_band``), averaged: an anti-aliased far field, like a real high-resolution camera
    resized."""
    optics_blur: float = _realism(0.0)
    """Std (pixels of the real 1600 x 900 / 2048 x 1550 camera) of the Gaussian lens blur; scaled to the
    image size."""
    sensor_noise: tuple[float, float] = _realism((0.008, 0.025))
    """Range of the per-scene std of the Gaussian sensor noise (0-1 scale) at the written image size."""
    haze: tuple[float, float] = _realism((150.0, 400.0))
    """Range of the per-scene distance (m) at which the scene fades by 1/e into the horizon colour."""
    shadows: bool = _realism(False)
    """Buildings, trees, street furniture and objects cast sun shadows on the ground."""

    def __post_init__(self) -> None:
        """Check the ranges of the fields.

        Raises:
            ValueError: a field is out of range (``scenes`` < 1, an unknown ``layout``, ...).
        """
        checks = {
            "scenes": self.scenes >= 1,
            "samples_per_scene": self.samples_per_scene >= 1,
            "image_size": len(self.image_size) == 2 and min(self.image_size) >= 8,
            "av2_image_size": len(self.av2_image_size) == 2 and min(self.av2_image_size) >= 8,
            "blocks": 2 <= self.blocks[0] <= self.blocks[1],
            "lidar_azimuths": self.lidar_azimuths >= 16,
            "material_resolution": 0.02 <= self.material_resolution <= 0.5,
            "traffic_density": self.traffic_density >= 0,
            "kerb_height": 0.0 <= self.kerb_height <= 0.3,
            "roadside": self.roadside >= 0,
            "layout": self.layout in ("regular", "varied"),
            "kerbside_parking": 0.0 <= self.kerbside_parking <= 1.0,
            "traffic_mix": self.traffic_mix in ("default", "study"),
            "supersample": 1 <= self.supersample <= 4,
            "optics_blur": 0.0 <= self.optics_blur <= 8.0,
            "sensor_noise": len(self.sensor_noise) == 2 and 0 <= self.sensor_noise[0] <= self.sensor_noise[1],
            "haze": len(self.haze) == 2 and 0 < self.haze[0] <= self.haze[1],
        }
        for name, ok in checks.items():
            if not ok:
                raise ValueError(f"synthetic world: invalid {name} = {getattr(self, name)!r}")

    @property
    def steps_per_scene(self) -> int:
        """Simulation steps at 10 Hz (one per Argoverse 2 sweep)."""
        return STEPS_PER_KEYFRAME * (self.samples_per_scene - 1) + 1

    def to_dict(self) -> dict[str, Any]:
        """The fields as JSON values, tuples as lists; realism fields at their defaults are left out.

        Leaving them out keeps the identity of a folder written before they existed unchanged.
        """
        out = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.metadata.get("realism") and value == f.default:
                continue
            out[f.name] = list(value) if isinstance(value, tuple) else value
        return out


PRESETS: dict[str, SynthParams] = {
    "tiny": SynthParams(
        scenes=4,
        samples_per_scene=4,
        image_size=(96, 176),
        av2_image_size=(128, 96),
        blocks=(3, 3),
        block_size=(70.0, 90.0),
        lidar_azimuths=540,
        material_resolution=0.1,
    ),
    "small": SynthParams(
        scenes=32,
        samples_per_scene=16,
        image_size=(225, 400),
        av2_image_size=(256, 194),
        blocks=(4, 5),
    ),
    "benchmark": SynthParams(
        scenes=160,
        samples_per_scene=40,
        image_size=(450, 800),
        av2_image_size=(512, 388),
        blocks=(5, 7),
    ),
    "study": SynthParams(
        scenes=96,
        samples_per_scene=40,
        image_size=(225, 400),
        av2_image_size=(256, 194),
        blocks=(5, 7),
        block_size=(55.0, 120.0),
        kerb_height=0.15,
        roadside=1.0,
        layout="varied",
        kerbside_parking=0.3,
        traffic_mix="study",
        supersample=2,
        optics_blur=1.5,
        sensor_noise=(0.003, 0.008),
        haze=(90.0, 250.0),
        shadows=True,
    ),
}


def resolve_params(
    preset: str | SynthParams = "small",
    *,
    scenes: int | None = None,
    samples_per_scene: int | None = None,
    image_size: tuple[int, int] | None = None,
) -> SynthParams:
    """A preset (by name, or a ``SynthParams``) with the given fields overridden.

    ``image_size`` overrides the camera of whichever format is written (both fields).
    """
    if isinstance(preset, SynthParams):
        base = preset
    elif preset in PRESETS:
        base = PRESETS[preset]
    else:
        raise ValueError(f"synthetic world: unknown preset {preset!r}; choose one of {', '.join(PRESETS)}")
    changes: dict[str, Any] = {}
    if scenes is not None:
        changes["scenes"] = int(scenes)
    if samples_per_scene is not None:
        changes["samples_per_scene"] = int(samples_per_scene)
    if image_size is not None:
        size = tuple(int(v) for v in image_size)
        changes["image_size"] = size
        changes["av2_image_size"] = size
    return dataclasses.replace(base, **changes) if changes else base

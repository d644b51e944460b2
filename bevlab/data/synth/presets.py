"""Size presets of the synthetic world and the resolved parameter set every other module reads.

``tiny`` is for unit tests (seconds), ``small`` for the quickstart (a light model learns in a few CPU
minutes),
``benchmark`` for the ablation reproduction (enough scenes and variety for stable validation numbers).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

KEYFRAME_HZ = 2.0
"""nuScenes keyframe rate."""
SWEEP_HZ = 10.0
"""Simulation and Argoverse 2 LiDAR/camera rate; nuScenes keyframes are every fifth step."""
STEPS_PER_KEYFRAME = int(round(SWEEP_HZ / KEYFRAME_HZ))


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

    def __post_init__(self) -> None:
        checks = {
            "scenes": self.scenes >= 1,
            "samples_per_scene": self.samples_per_scene >= 1,
            "image_size": len(self.image_size) == 2 and min(self.image_size) >= 8,
            "av2_image_size": len(self.av2_image_size) == 2 and min(self.av2_image_size) >= 8,
            "blocks": 2 <= self.blocks[0] <= self.blocks[1],
            "lidar_azimuths": self.lidar_azimuths >= 16,
            "material_resolution": 0.02 <= self.material_resolution <= 0.5,
            "traffic_density": self.traffic_density >= 0,
        }
        for name, ok in checks.items():
            if not ok:
                raise ValueError(f"synthetic world: invalid {name} = {getattr(self, name)!r}")

    @property
    def steps_per_scene(self) -> int:
        """Simulation steps at 10 Hz (one per Argoverse 2 sweep)."""
        return STEPS_PER_KEYFRAME * (self.samples_per_scene - 1) + 1

    def to_dict(self) -> dict[str, Any]:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(self).items()}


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

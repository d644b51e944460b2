"""Test data for bevlab and for plugin authors: contract-exact batches and a tiny learnable data module.

- :func:`random_clip`: a batch that follows :mod:`bevlab.data.batch` exactly (keys, dtypes, shapes), with
  plausible forward cameras on a moving ego car, random BEV labels and masks from the geometry core; for
  shape, gradient and loss tests.
- :class:`WarpedWorldDataModule`: clips of a random flat world (road, walkways, crossings, car parks, objects)
  whose images are the world's class-coloured ground warped into each camera with
  :func:`bevlab.geometry.warp_bev_to_image`; labels are the same world on the reference BEV grid. Exact,
  instant and learnable: for overfit tests and fast task tests. It has no occluders (nothing is occluded).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
import torch.nn.functional as F
from torch.utils.data import DataLoader, Dataset

from bevlab.data.base import BEVDataModule
from bevlab.data.distributed import eval_sampler
from bevlab.data.protocol import OCCLUSION, STATIC_CLASSES
from bevlab.geometry import (
    BEVGrid,
    bev_from_bev,
    clip_img_from_bev,
    fov_mask,
    img_from_bev,
    invert_rigid,
    rigid,
    warp_bev_to_bev,
    warp_bev_to_image,
)

# camera axes (x right, y down, z forward) in the ego frame (x forward, y left, z up)
_EGO_FROM_CAM_AXES = torch.tensor([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]], dtype=torch.float64)
# a virtual camera whose BEV frame is the world frame itself: BEV (x, z) = world (X, Y)
_WORLD_FROM_WORLD_BEV = rigid(
    torch.tensor([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]), torch.zeros(3)
)


def _rot_z(a: torch.Tensor) -> torch.Tensor:
    c, s, o, z = torch.cos(a), torch.sin(a), torch.ones_like(a), torch.zeros_like(a)
    return torch.stack([c, -s, z, s, c, z, z, z, o], -1).reshape(*a.shape, 3, 3)


def _rot_y(a: torch.Tensor) -> torch.Tensor:
    c, s, o, z = torch.cos(a), torch.sin(a), torch.ones_like(a), torch.zeros_like(a)
    return torch.stack([c, z, s, z, o, z, -s, z, c], -1).reshape(*a.shape, 3, 3)


def forward_camera(
    ego_xy: torch.Tensor, ego_yaw: torch.Tensor, height: float = 1.5, pitch: float = 0.05
) -> torch.Tensor:
    """``world_from_cam`` ``(..., 4, 4)`` of a front camera on ego cars at ``ego_xy`` heading ``ego_yaw``.

    The camera sits ``height`` m above the ground and 1.5 m ahead of the ego origin, tilted down by ``pitch``
    rad. ``ego_xy`` is ``(..., 2)`` world metres, ``ego_yaw`` ``(...)`` rad from +X.
    """
    ego_yaw = torch.as_tensor(ego_yaw, dtype=torch.float64)
    ego_xy = torch.as_tensor(ego_xy, dtype=torch.float64)
    world_from_ego = rigid(_rot_z(ego_yaw), torch.cat([ego_xy, torch.zeros_like(ego_xy[..., :1])], -1))
    ego_from_cam = rigid(
        _rot_y(torch.tensor(pitch, dtype=torch.float64)) @ _EGO_FROM_CAM_AXES,
        torch.tensor([1.5, 0.0, height], dtype=torch.float64),
    )
    return world_from_ego @ ego_from_cam


def front_intrinsics(image_hw: tuple[int, int]) -> torch.Tensor:
    """A nuScenes-like ``K`` (horizontal FOV about 64 degrees) for an image of size ``(H, W)``."""
    h, w = image_hw
    f = 0.8 * w
    return torch.tensor([[f, 0.0, w / 2 - 0.5], [0.0, f, h / 2 - 0.5], [0.0, 0.0, 1.0]], dtype=torch.float64)


def label_hw(image_hw: tuple[int, int], stride: int) -> tuple[int, int]:
    """Size of the image-level label maps at ``stride`` (``ceil``)."""
    return math.ceil(image_hw[0] / stride), math.ceil(image_hw[1] / stride)


def _blobs(
    shape: tuple[int, ...], size: tuple[int, int], fraction: float, g: torch.Generator
) -> torch.Tensor:
    """Smooth random bool maps ``(*shape, *size)`` with about ``fraction`` True."""
    low = torch.rand(*shape, max(2, size[0] // 8), max(2, size[1] // 8), generator=g)
    smooth = F.interpolate(low.flatten(0, -3)[:, None], size=size, mode="bilinear", align_corners=False)
    smooth = smooth[:, 0].reshape(*shape, *size)
    return smooth < torch.quantile(smooth.flatten()[:: max(1, smooth.numel() // 100_000)], fraction)


def _own_image_labels(
    labels: torch.Tensor,
    valid: torch.Tensor,
    k: torch.Tensor,
    world_from_cam: torch.Tensor,
    grid: BEVGrid,
    image_hw: tuple[int, int],
    stride: int,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Each frame's own BEV labels (``t K gh gw``) warped into its image at ``stride``.

    Returns the labels ``t K ih iw`` and their validity mask ``t 1 ih iw``.
    """
    own_h = img_from_bev(k, invert_rigid(world_from_cam), world_from_cam)  # t 3 3
    out_hw = label_hw(image_hw, stride)
    img_labels, mask = warp_bev_to_image(labels, own_h, grid, image_hw, out_hw)
    img_valid, _ = warp_bev_to_image(valid[:, None], own_h, grid, image_hw, out_hw)
    return img_labels.bool(), mask & img_valid.bool()


def random_clip(
    batch: int = 2,
    frames: int = 3,
    image_hw: tuple[int, int] = (48, 80),
    grid: BEVGrid | None = None,
    class_names: Sequence[str] = (*STATIC_CLASSES, OCCLUSION),
    *,
    ref_index: int | Sequence[int] | None = None,
    image_label_stride: int = 4,
    seed: int = 0,
) -> dict:
    """A random batch that follows :mod:`bevlab.data.batch` exactly.

    Cameras: a front camera on an ego car driving 2-6 m between frames with a slight random yaw; the reference
    frame is ``ref_index`` (default: a random frame per clip). Labels, occlusion and ignore masks are smooth
    random blobs; ``fov`` comes from the geometry (``fov_mask``), ``visible = fov & ~occluded``, and the
    occlusion channel (when ``"occlusion"`` is in ``class_names``) is ``fov & occluded``. ``image_labels`` are
    each frame's own labels warped into its image (the reference's are ``labels``).
    """
    grid = grid or BEVGrid()
    g = torch.Generator().manual_seed(seed)
    names = tuple(class_names)
    kk = len(names)
    gh, gw = grid.shape
    if ref_index is None:
        ref = torch.randint(0, frames, (batch,), generator=g)
    else:
        ref = torch.as_tensor(ref_index, dtype=torch.long).expand(batch).clone()
    step = 2.0 + 4.0 * torch.rand(batch, 1, generator=g, dtype=torch.float64)
    yaw0 = (torch.rand(batch, 1, generator=g, dtype=torch.float64) - 0.5) * 2 * math.pi
    yaw_rate = (torch.rand(batch, 1, generator=g, dtype=torch.float64) - 0.5) * 0.1
    idx = torch.arange(frames, dtype=torch.float64)[None] - ref[:, None]  # b t
    yaw = yaw0 + yaw_rate * idx
    dist = step * idx
    xy = torch.stack([dist * torch.cos(yaw), dist * torch.sin(yaw)], -1) + 100 * torch.rand(
        batch, 1, 2, generator=g
    )
    world_from_cam = forward_camera(xy, yaw)  # b t 4 4
    k = front_intrinsics(image_hw).expand(batch, frames, 3, 3).clone()
    h = clip_img_from_bev(k, world_from_cam, ref)

    all_labels = _blobs((batch, frames, kk), (gh, gw), 0.3, g)  # b t K gh gw: every frame's own labels
    occluded = _blobs((batch, frames), (gh, gw), 0.2, g)
    valid_all = ~_blobs((batch, frames), (gh, gw), 0.03, g)
    own_fov = fov_mask(
        img_from_bev(k, invert_rigid(world_from_cam), world_from_cam), grid, image_hw
    )  # b t gh gw
    if OCCLUSION in names:
        all_labels[:, :, names.index(OCCLUSION)] = own_fov & occluded
    bi = torch.arange(batch)
    fov = fov_mask(h[bi, ref], grid, image_hw)
    labels = all_labels[bi, ref]
    own = [
        _own_image_labels(labels_i.float(), valid_i.float(), k_i, pose_i, grid, image_hw, image_label_stride)
        for labels_i, valid_i, k_i, pose_i in zip(all_labels, valid_all, k, world_from_cam, strict=True)
    ]
    return {
        "images": torch.rand(batch, frames, 3, *image_hw, generator=g),
        "intrinsics": k,
        "world_from_cam": world_from_cam,
        "ref_index": ref,
        "labels": labels,
        "fov": fov,
        "visible": fov & ~occluded[bi, ref],
        "valid": valid_all[bi, ref],
        "image_labels": torch.stack([o[0] for o in own]),
        "image_mask": torch.stack([o[1] for o in own]),
        "token": [f"random-{seed}-{i}" for i in range(batch)],
        "scene": [f"random-scene-{seed}" for _ in range(batch)],
    }


# ------------------------------------------------------------------------------------------- the warped world
_COLOURS = {
    "ground": (0.28, 0.45, 0.22),
    "carpark": (0.52, 0.50, 0.56),
    "walkway": (0.72, 0.66, 0.55),
    "drivable_area": (0.30, 0.30, 0.33),
    "marking": (0.92, 0.92, 0.85),
    "sky": (0.60, 0.75, 0.95),
}
_OBJECTS = {  # class: (width m, length m, rgb, where)
    "car": (1.9, 4.5, (0.75, 0.12, 0.10), "road"),
    "truck": (2.5, 8.0, (0.15, 0.30, 0.75), "road"),
    "bus": (2.9, 11.0, (0.95, 0.75, 0.10), "road"),
    "trailer": (2.5, 10.0, (0.55, 0.35, 0.20), "road"),
    "construction_vehicle": (2.8, 6.0, (0.95, 0.55, 0.05), "road"),
    "pedestrian": (0.7, 0.7, (0.85, 0.20, 0.75), "walkway"),
    "motorcycle": (0.8, 2.1, (0.10, 0.70, 0.70), "road"),
    "bicycle": (0.6, 1.8, (0.45, 0.85, 0.25), "walkway"),
    "traffic_cone": (0.5, 0.5, (1.00, 0.40, 0.00), "edge"),
    "barrier": (2.0, 0.6, (0.90, 0.90, 0.10), "edge"),
}


def _world(g: torch.Generator, grid: BEVGrid, static: Sequence[str], objects: Sequence[str]):
    """Random world on ``grid`` (BEV = world X, Y): class maps, an RGB texture and the road centre line.

    The class maps are ``C gh gw`` (static then objects), the texture ``3 gh gw``; the centre line is a
    function ``X(Y)``.
    """
    u = lambda lo, hi: lo + (hi - lo) * torch.rand((), generator=g, dtype=torch.float64).item()  # noqa: E731
    a, b, c = u(-2.0, 2.0), u(-0.08, 0.08), u(-0.002, 0.002)
    half = u(3.5, 7.0)
    z, x = torch.meshgrid(grid.z_coords(), grid.x_coords(), indexing="ij")  # world Y, X of every cell
    centre = a + b * z + c * z * z
    d = x - centre
    side_y, side_half = u(grid.z_min + 30, grid.z_max - 30), u(3.5, 6.0)
    with_side = u(0, 1) < 0.6
    side = ((z - side_y).abs() < side_half) & with_side
    road = (d.abs() < half) | side
    walk = ~road & ((d.abs() < half + 2.5) | (((z - side_y).abs() < side_half + 2.5) & with_side))
    cross_y = u(grid.z_min + 25, grid.z_max - 25)
    crossing = road & ~side & ((z - cross_y).abs() < 2.0)
    park_side = 1 if u(0, 1) < 0.5 else -1
    park_y = u(grid.z_min + 20, grid.z_max - 40)
    park = (
        ~road
        & ~walk
        & (park_side * d > half + 4)
        & (park_side * d < half + 18)
        & (z > park_y)
        & (z < park_y + 22)
    )
    divider = road & ~side & (d.abs() < 0.15)
    maps = {
        "drivable_area": road,
        "road_segment": road,
        "lane": road & ~divider,
        "ped_crossing": crossing,
        "walkway": walk,
        "carpark": park,
    }
    unknown = [n for n in static if n not in maps]
    if unknown:
        raise ValueError(f"WarpedWorld: unknown static classes {unknown}; known: {sorted(maps)}")
    tex = torch.empty(3, *grid.shape, dtype=torch.float32)
    for i in range(3):
        v = torch.full(grid.shape, _COLOURS["ground"][i])
        v[park] = _COLOURS["carpark"][i]
        v[walk] = _COLOURS["walkway"][i]
        v[road] = _COLOURS["drivable_area"][i]
        v[divider | (crossing & (torch.floor(x / 0.75) % 2 == 0))] = _COLOURS["marking"][i]
        tex[i] = v
    obj_maps = []
    for name in objects:
        if name not in _OBJECTS:
            raise ValueError(f"WarpedWorld: unknown object class {name!r}; known: {sorted(_OBJECTS)}")
        width, length, rgb, where = _OBJECTS[name]
        m = torch.zeros(grid.shape, dtype=torch.bool)
        for _ in range(int(u(2, 6))):
            oy = u(grid.z_min + 15, grid.z_max - 15)
            oc = a + b * oy + c * oy * oy
            offset = {
                "road": u(-half + 1, half - 1),
                "walkway": park_side * u(half + 0.5, half + 2.0),
                "edge": park_side * (half - 0.3),
            }[where]
            box = ((x - (oc + offset)).abs() < width / 2) & ((z - oy).abs() < length / 2)
            m |= box
            for i in range(3):
                tex[i][box] = rgb[i] * u(0.8, 1.1)
        obj_maps.append(m)
    tex += 0.03 * torch.randn(tex.shape, generator=g)
    labels = (
        torch.stack([maps[n] for n in static] + obj_maps)
        if (static or objects)
        else torch.zeros(0, *grid.shape)
    )
    return labels, tex.clamp(0, 1), (lambda y: a + b * y + c * y * y)


def warped_world_clip(
    index: int,
    frames: int = 3,
    ref_index: int = 1,
    image_hw: tuple[int, int] = (48, 80),
    grid: BEVGrid | None = None,
    static_classes: Sequence[str] = ("drivable_area", "ped_crossing", "walkway", "carpark"),
    object_classes: Sequence[str] = (),
    predict_occlusion: bool = False,
    frame_gap_m: float = 4.0,
    image_label_stride: int = 4,
    seed: int = 0,
) -> dict:
    """One clip (unbatched, ``t`` leading) of a random flat world, deterministic in ``(seed, index)``."""
    grid = grid or BEVGrid()
    g = torch.Generator().manual_seed(seed * 100_003 + index)
    travel = frame_gap_m * frames
    reach = max(abs(grid.x_min), abs(grid.x_max)) + 2.0
    world_grid = BEVGrid(-reach - 8, reach + 8, -travel - 8, grid.z_max + travel + 8, grid.resolution)
    world_labels, texture, centre = _world(g, world_grid, static_classes, object_classes)
    # the ego drives along the road centre line, in the right lane
    ys = torch.arange(frames, dtype=torch.float64) * frame_gap_m - ref_index * frame_gap_m
    lane_offset = 1.5  # metres to the right of the centre line (+X when heading along +Y)
    slope = centre(ys + 0.5) - centre(ys - 0.5)
    yaw = math.pi / 2 - torch.atan(slope)  # heading along +Y, bent with the road
    xy = torch.stack([centre(ys) + lane_offset, ys], -1)
    world_from_cam = forward_camera(xy, yaw)  # t 4 4
    k = front_intrinsics(image_hw).expand(frames, 3, 3).clone()
    world_from_bev = _WORLD_FROM_WORLD_BEV.expand(frames, 4, 4)
    img_from_world = img_from_bev(k, invert_rigid(world_from_cam), world_from_bev)  # t 3 3
    images, ground = warp_bev_to_image(
        texture[None].expand(frames, -1, -1, -1),
        img_from_world,
        world_grid,
        image_hw,
        image_hw,
        mode="bilinear",
    )
    sky = torch.tensor(_COLOURS["sky"])[None, :, None, None]
    images = torch.where(ground, images, sky.expand_as(images)).float()
    images = (images + 0.02 * torch.randn(images.shape, generator=g)).clamp(0, 1)
    # every frame's own labels, then the reference's
    own_from_world = bev_from_bev(world_from_cam, world_from_bev)  # t 3 3
    own, _ = warp_bev_to_bev(
        world_labels[None].float().expand(frames, -1, -1, -1).contiguous(),
        own_from_world,
        world_grid,
        grid,
        mode="nearest",
    )
    own = own.bool()
    if predict_occlusion:
        own = torch.cat([own, torch.zeros_like(own[:, :1])], dim=1)  # nothing is occluded in a flat world
    valid = torch.ones(frames, *grid.shape, dtype=torch.bool)
    h = clip_img_from_bev(k[None], world_from_cam[None], ref_index)[0]
    fov = fov_mask(h[ref_index], grid, image_hw)
    img_labels, img_mask = _own_image_labels(
        own.float(), valid.float(), k, world_from_cam, grid, image_hw, image_label_stride
    )
    return {
        "images": images,
        "intrinsics": k,
        "world_from_cam": world_from_cam,
        "ref_index": torch.tensor(ref_index, dtype=torch.long),
        "labels": own[ref_index],
        "fov": fov,
        "visible": fov.clone(),
        "valid": valid[ref_index],
        "image_labels": img_labels,
        "image_mask": img_mask,
        "token": f"warped-world-{seed}-{index}",
        "scene": f"warped-world-{seed}-{index}",
    }


class WarpedWorldDataset(Dataset):
    """``num_clips`` clips of :func:`warped_world_clip` (``index`` offset by ``first``), kept in memory.

    Each clip is generated on first access.
    """

    def __init__(self, num_clips: int, first: int = 0, **clip_kwargs) -> None:
        """Keep the options (``clip_kwargs``: those of :func:`warped_world_clip`); nothing is made yet."""
        self.num_clips = num_clips
        self.first = first
        self.clip_kwargs = clip_kwargs
        self._cache: dict[int, dict] = {}

    def __len__(self) -> int:
        """``num_clips``."""
        return self.num_clips

    def __getitem__(self, index: int) -> dict:
        """The clip ``index`` (generated on first access).

        Raises:
            IndexError: ``index`` is outside ``[0, num_clips)``.
        """
        if not 0 <= index < self.num_clips:
            raise IndexError(index)
        if index not in self._cache:
            self._cache[index] = warped_world_clip(self.first + index, **self.clip_kwargs)
        return self._cache[index]


class WarpedWorldDataModule(BEVDataModule):
    """A tiny learnable :class:`~bevlab.data.BEVDataModule` (see the module docstring).

    Each clip is its own world ("scene"), and the stages' worlds are disjoint unless ``val_on_train``.

    Args:
        train_clips: number of training clips.
        val_clips: number of validation clips.
        test_clips: number of test clips (None: as many as ``val_clips``).
        frames: clip length.
        ref_index: the reference frame among the ``frames``.
        frame_gap_m: ego travel between frames (metres).
        image_size: ``(H, W)`` of the rendered images.
        grid: the target BEV grid (None: the default grid).
        static_classes: the static classes of the layout.
        object_classes: the object classes of the layout.
        predict_occlusion: add the occlusion map (it is empty: the world has no occluders).
        image_label_stride: stride of the image-level labels.
        batch_size: clips per batch.
        val_on_train: evaluate (val and test) on the training clips: for overfit tests.
        seed: seed of the worlds.
    """

    def __init__(
        self,
        train_clips: int = 16,
        val_clips: int = 4,
        test_clips: int | None = None,
        frames: int = 3,
        ref_index: int = 1,
        frame_gap_m: float = 4.0,
        image_size: tuple[int, int] = (48, 80),
        grid: BEVGrid | None = None,
        static_classes: Sequence[str] = ("drivable_area", "ped_crossing", "walkway", "carpark"),
        object_classes: Sequence[str] = (),
        predict_occlusion: bool = False,
        image_label_stride: int = 4,
        batch_size: int = 2,
        val_on_train: bool = False,
        seed: int = 0,
    ) -> None:
        """Check ``ref_index`` and keep the clip options; clips are generated on first access.

        Raises:
            ValueError: ``ref_index`` is not among the ``frames``.
        """
        super().__init__()
        if not 0 <= ref_index < frames:
            raise ValueError(f"WarpedWorldDataModule: ref_index {ref_index} is not among {frames} frames")
        self.grid = grid or BEVGrid()
        self.static_classes = tuple(static_classes)
        self.object_classes = tuple(object_classes)
        self.predict_occlusion = predict_occlusion
        self.image_label_stride = image_label_stride
        self.train_clips, self.val_clips, self.batch_size = train_clips, val_clips, batch_size
        self.test_clips = val_clips if test_clips is None else test_clips
        self.val_on_train = val_on_train
        self._datasets: dict[str, WarpedWorldDataset] = {}
        self.clip_kwargs = dict(
            frames=frames,
            ref_index=ref_index,
            image_hw=tuple(image_size),
            grid=self.grid,
            static_classes=self.static_classes,
            object_classes=self.object_classes,
            predict_occlusion=predict_occlusion,
            frame_gap_m=frame_gap_m,
            image_label_stride=image_label_stride,
            seed=seed,
        )

    _FIRST = {"train": (0, "train_clips"), "val": (1_000_000, "val_clips"), "test": (2_000_000, "test_clips")}
    """First world index and size option of each stage."""

    def _dataset(self, split: str) -> WarpedWorldDataset:
        split = "train" if self.val_on_train else split
        if split not in self._datasets:
            first, count = self._FIRST[split]
            self._datasets[split] = WarpedWorldDataset(getattr(self, count), first, **self.clip_kwargs)
        return self._datasets[split]

    def stage_scenes(self, stage: str) -> list[str]:
        """One "scene" per clip: ``world<k>``, the world index of the clip."""
        ds = self._dataset(stage)
        return [f"world{ds.first + i}" for i in range(len(ds))]

    def train_dataloader(self) -> DataLoader:
        """The training clips, shuffled repeatably (a generator seeded with 0)."""
        return DataLoader(
            self._dataset("train"),
            batch_size=self.batch_size,
            shuffle=True,
            generator=torch.Generator().manual_seed(0),
        )

    def val_dataloader(self) -> DataLoader:
        """The validation clips (the training ones with ``val_on_train``), each once."""
        return self._eval_loader("val")

    def test_dataloader(self) -> DataLoader:
        """The test clips (the training ones with ``val_on_train``), each once."""
        return self._eval_loader("test")

    def _eval_loader(self, stage: str) -> DataLoader:
        """Every clip once over all processes (:func:`bevlab.data.distributed.eval_sampler`)."""
        dataset = self._dataset(stage)
        sampler = eval_sampler(getattr(self, "trainer", None), dataset, stage)
        return DataLoader(dataset, batch_size=self.batch_size, sampler=sampler)

    def predict_dataloader(self) -> DataLoader:
        """The test clips, as :meth:`test_dataloader`."""
        return self.test_dataloader()

    def class_frequencies(self) -> dict[str, float]:
        """Positive fraction of every class on the visible cells of (up to 8) training clips."""
        ds = self._dataset("train")
        pos = torch.zeros(len(self.class_names), dtype=torch.float64)
        cells = 0
        for i in range(min(8, len(ds))):
            clip = ds[i]
            pos += (clip["labels"] & clip["visible"]).flatten(1).sum(1).double()
            cells += int(clip["visible"].sum())
        freq = pos / max(cells, 1)
        return {n: float(f) for n, f in zip(self.class_names, freq, strict=True)}


__all__ = [
    "WarpedWorldDataModule",
    "WarpedWorldDataset",
    "forward_camera",
    "front_intrinsics",
    "label_hw",
    "random_clip",
    "warped_world_clip",
]

"""Pictures of BEV maps: class colours, TP/FN/FP overlays (the paper's green/blue/red), per-class panels.

Inputs are BEV arrays in bevlab's convention (row 0 nearest); every picture is flipped so that far is up.
Outputs are ``h w 3`` uint8 RGB numpy arrays.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np
import torch

CLASS_COLOURS: dict[str, tuple[int, int, int]] = {
    "drivable_area": (128, 128, 128),
    "road_segment": (90, 90, 160),
    "lane": (170, 170, 230),
    "ped_crossing": (255, 255, 255),
    "walkway": (220, 180, 120),
    "carpark": (150, 110, 170),
    "car": (230, 40, 40),
    "truck": (40, 90, 230),
    "bus": (250, 200, 20),
    "trailer": (150, 90, 40),
    "construction_vehicle": (250, 140, 20),
    "pedestrian": (230, 40, 200),
    "motorcycle": (20, 200, 200),
    "bicycle": (110, 230, 60),
    "traffic_cone": (250, 100, 0),
    "barrier": (230, 230, 40),
    "occlusion": (40, 40, 40),
    "vehicle": (230, 40, 40),
    "large_vehicle": (40, 90, 230),
}
TP_COLOUR = (0, 200, 0)
FN_COLOUR = (0, 80, 255)
FP_COLOUR = (230, 0, 0)
TN_COLOUR = (30, 30, 30)
IGNORED_COLOUR = (0, 0, 0)
OCCLUSION = "occlusion"
OCCLUDED_DARKENING = 0.45
"""Occluded cells are drawn at this fraction of the brightness of what lies under them."""


def _np(x: np.ndarray | torch.Tensor) -> np.ndarray:
    return x.detach().cpu().numpy() if isinstance(x, torch.Tensor) else np.asarray(x)


def class_colour(name: str, index: int = 0) -> tuple[int, int, int]:
    """The colour of a class (a stable fallback for names bevlab does not know)."""
    if name in CLASS_COLOURS:
        return CLASS_COLOURS[name]
    rng = np.random.default_rng(sum(map(ord, name)) + index)
    return tuple(int(v) for v in rng.integers(40, 255, 3))


def colour_labels(
    masks: np.ndarray | torch.Tensor,
    class_names: Sequence[str],
    region: np.ndarray | torch.Tensor | None = None,
    background: tuple[int, int, int] = (15, 15, 15),
) -> np.ndarray:
    """``K h w`` bool masks -> ``h w 3`` uint8 picture in class colours, far at the top.

    Later classes are painted over earlier ones; the occlusion map darkens what is under it (so that occluded
    classes stay visible); cells outside ``region`` (``h w`` bool) are black.
    """
    m = _np(masks).astype(bool)
    out = np.empty((*m.shape[1:], 3), dtype=np.uint8)
    out[:] = background
    for i, name in enumerate(class_names):
        if name == OCCLUSION:
            out[m[i]] = (out[m[i]] * OCCLUDED_DARKENING).astype(np.uint8)
        else:
            out[m[i]] = class_colour(name, i)
    if region is not None:
        out[~_np(region).astype(bool)] = IGNORED_COLOUR
    return out[::-1].copy()


def confusion_map(
    pred: np.ndarray | torch.Tensor,
    truth: np.ndarray | torch.Tensor,
    region: np.ndarray | torch.Tensor | None = None,
) -> np.ndarray:
    """One class's ``h w`` prediction against its truth as an ``h w 3`` uint8 picture, far at the top.

    As in the paper's figures: true positives green, false negatives blue, false positives red, true
    negatives dark grey and cells outside ``region`` black.
    """
    p, t = _np(pred).astype(bool), _np(truth).astype(bool)
    out = np.empty((*p.shape, 3), dtype=np.uint8)
    out[:] = TN_COLOUR
    out[p & t] = TP_COLOUR
    out[~p & t] = FN_COLOUR
    out[p & ~t] = FP_COLOUR
    if region is not None:
        out[~_np(region).astype(bool)] = IGNORED_COLOUR
    return out[::-1].copy()


def _caption(tile: np.ndarray, text: str) -> np.ndarray:
    scale = max(0.35, min(0.6, tile.shape[1] / 400))
    (w, h), base = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)
    cv2.rectangle(tile, (0, 0), (w + 6, h + base + 6), (0, 0, 0), -1)
    cv2.putText(tile, text, (3, h + 3), cv2.FONT_HERSHEY_SIMPLEX, scale, (255, 255, 255), 1, cv2.LINE_AA)
    return tile


def prediction_panel(
    logits: np.ndarray | torch.Tensor,
    labels: np.ndarray | torch.Tensor,
    region: np.ndarray | torch.Tensor,
    class_names: Sequence[str],
    thresholds: float | Sequence[float] = 0.5,
    columns: int = 4,
    min_tile: int = 160,
) -> np.ndarray:
    """A grid of tiles: ground truth and prediction in class colours, then one TP/FN/FP tile per class.

    Args:
        logits: ``K h w`` BEV logits.
        labels: ``K h w`` bool ground truth.
        region: ``h w`` bool, the evaluated cells.
        class_names: the channel order of ``logits`` and ``labels``.
        thresholds: probability threshold(s) for the prediction.
        columns: tiles per row.
        min_tile: small grids are enlarged (nearest, by an integer factor) to at least this many pixels.

    Returns:
        The ``H W 3`` uint8 picture.
    """
    return tile_sheet(panel_tiles(logits, labels, region, class_names, thresholds, min_tile), columns)


def panel_tiles(
    logits: np.ndarray | torch.Tensor,
    labels: np.ndarray | torch.Tensor,
    region: np.ndarray | torch.Tensor,
    class_names: Sequence[str],
    thresholds: float | Sequence[float] = 0.5,
    min_tile: int = 160,
) -> list[np.ndarray]:
    """The tiles of :func:`prediction_panel` (truth, prediction, one TP/FN/FP tile per class), captioned."""
    lg, lb = _np(logits).astype(np.float64), _np(labels).astype(bool)
    thr = np.broadcast_to(np.asarray(thresholds, dtype=np.float64), (lg.shape[0],))
    pred = 1.0 / (1.0 + np.exp(-lg)) > thr[:, None, None]
    factor = max(1, -(-min_tile // max(lb.shape[-2:])))

    def tile(rgb: np.ndarray, text: str) -> np.ndarray:
        return _caption(np.ascontiguousarray(rgb.repeat(factor, 0).repeat(factor, 1)), text)

    tiles = [
        tile(colour_labels(lb, class_names, region), "truth"),
        tile(colour_labels(pred, class_names, region), "prediction"),
    ]
    return tiles + [tile(confusion_map(pred[i], lb[i], region), n) for i, n in enumerate(class_names)]


def tile_sheet(tiles: Sequence[np.ndarray], columns: int = 4, gap: int = 2) -> np.ndarray:
    """Equal-sized ``h w 3`` tiles in rows of ``columns``, ``gap`` black pixels after each tile."""
    h, w = tiles[0].shape[:2]
    rows = -(-len(tiles) // columns)
    sheet = np.zeros((rows * (h + gap), columns * (w + gap), 3), dtype=np.uint8)
    for i, tile in enumerate(tiles):
        r, c = divmod(i, columns)
        sheet[r * (h + gap) : r * (h + gap) + h, c * (w + gap) : c * (w + gap) + w] = tile
    return sheet


def save_png(path: str | Path, rgb: np.ndarray) -> Path:
    """Write an ``h w 3`` uint8 RGB picture (parent folders are created)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)):
        raise OSError(f"could not write {path}")
    return path

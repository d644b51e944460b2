"""Sigmoid focal loss with per-class alpha and per-cell weights, and alpha from class frequencies."""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence

import torch
from torchvision.ops import sigmoid_focal_loss

log = logging.getLogger("bevlab.losses")


def focal_loss(
    logits: torch.Tensor,
    targets: torch.Tensor,
    weight: torch.Tensor,
    alpha: torch.Tensor | None = None,
    gamma: float = 2.0,
) -> torch.Tensor:
    """Weighted mean of the per-element sigmoid focal loss (Lin et al.) over a multi-label map.

    ``loss = sum(w * a_t * (1 - p_t)^gamma * bce) / sum(w)`` with ``a_t = alpha_c`` on positives and
    ``1 - alpha_c`` on negatives (``alpha`` None: ``a_t = 1``).

    Args:
        logits: ``n K ...`` logits; targets: the same shape, bool or {0, 1}.
        weight: per-element weights broadcastable to ``logits`` (0 = ignored), e.g. ``n 1 h w``.
        alpha: ``K`` per-class weights of the positives in [0, 1], or None.
    Returns:
        a scalar; 0 (with a gradient path) when every weight is 0.
    """
    t = targets.to(logits.dtype)
    loss = sigmoid_focal_loss(logits, t, alpha=-1, gamma=gamma, reduction="none")
    if alpha is not None:
        a = alpha.to(logits).view(1, -1, *([1] * (logits.ndim - 2)))
        loss = loss * (a * t + (1 - a) * (1 - t))
    w = weight.to(logits.dtype).expand_as(loss)
    return (loss * w).sum() / w.sum().clamp_min(1e-12)


def alpha_from_frequencies(
    class_names: Sequence[str],
    frequencies: Mapping[str, float] | Sequence[float] | None,
    power: float = 0.5,
    limits: tuple[float, float] = (0.05, 0.95),
) -> torch.Tensor:
    """Per-class focal alpha from the positive fraction ``f`` of every class (the paper scales alpha with the
    class frequency; its code does not say how).

    ``alpha / (1 - alpha) = ((1 - f) / f) ** power``: ``power = 1`` balances positives and negatives fully
    (``alpha = 1 - f``), ``power = 0`` gives 0.5 for every class; the default 0.5 is the usual
    inverse-square-root balancing. Clamped to ``limits``. Without frequencies (None) or for a class missing
    from them, alpha is 0.5 (with a warning).
    """
    names = tuple(class_names)
    if frequencies is None:
        log.warning("no class frequencies given: focal-loss alpha is 0.5 for every class")
        return torch.full((len(names),), 0.5)
    if isinstance(frequencies, Mapping):
        missing = [n for n in names if n not in frequencies]
        if missing:
            log.warning("no class frequency for %s: alpha 0.5 for them", ", ".join(missing))
        freq = [frequencies.get(n) for n in names]
    else:
        if len(frequencies) != len(names):
            raise ValueError(
                f"class_frequencies: {len(frequencies)} values for {len(names)} classes {list(names)}"
            )
        freq = list(frequencies)
    alpha = []
    for name, f in zip(names, freq, strict=True):
        if f is None:
            alpha.append(0.5)
            continue
        f = float(f)
        if not 0.0 <= f <= 1.0 or math.isnan(f):
            raise ValueError(f"class_frequencies[{name!r}] must be a fraction in [0, 1], got {f}")
        f = min(max(f, 1e-6), 1 - 1e-6)
        odds = ((1 - f) / f) ** power
        alpha.append(min(max(odds / (1 + odds), limits[0]), limits[1]))
    return torch.tensor(alpha, dtype=torch.float32)

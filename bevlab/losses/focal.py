"""Sigmoid focal loss with per-class weights of positives and negatives, and the class-weighting schemes.

The schemes derive those weights from class frequencies.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence
from typing import Literal, NamedTuple

import torch
from torchvision.ops import sigmoid_focal_loss

log = logging.getLogger("bevlab.losses")

ClassWeighting = Literal["frequency", "balance", "none"]
CLASS_WEIGHTINGS: tuple[str, ...] = ("frequency", "balance", "none")


class ClassWeights(NamedTuple):
    """Per-class focal-loss weights of positive and negative elements (both ``K`` float tensors).

    ``positive[c]`` multiplies the loss of positive elements of class ``c``, ``negative[c]`` that of negative
    ones.
    """

    positive: torch.Tensor
    negative: torch.Tensor

    def select(self, sl: slice) -> ClassWeights:
        """The weights of the classes ``sl`` (a channel range of the logits)."""
        return ClassWeights(self.positive[sl], self.negative[sl])


def focal_loss(
    logits: torch.Tensor,
    targets: torch.Tensor,
    weight: torch.Tensor,
    class_weights: ClassWeights | None = None,
    gamma: float = 2.0,
) -> torch.Tensor:
    """Weighted mean of the per-element sigmoid focal loss (Lin et al.) over a multi-label map.

    ``loss = sum(w * a_t * (1 - p_t)^gamma * bce) / sum(w)`` with ``a_t = positive_c`` on positives and
    ``negative_c`` on negatives (``class_weights`` None: ``a_t = 1``). With ``positive = alpha`` and
    ``negative = 1 - alpha`` this is the alpha-balanced focal loss of Lin et al.

    Args:
        logits: ``n K ...`` logits.
        targets: the same shape, bool or {0, 1}.
        weight: per-element weights broadcastable to ``logits`` (0 = ignored), e.g. ``n 1 h w``.
        class_weights: ``K`` weights of positives and negatives per class, or None.
        gamma: the focusing exponent (0: weighted binary cross-entropy).

    Returns:
        a scalar; 0 (with a gradient path) when every weight is 0.
    """
    t = targets.to(logits.dtype)
    loss = sigmoid_focal_loss(logits, t, alpha=-1, gamma=gamma, reduction="none")
    if class_weights is not None:
        shape = (1, -1, *([1] * (logits.ndim - 2)))
        pos = class_weights.positive.to(logits).view(shape)
        neg = class_weights.negative.to(logits).view(shape)
        loss = loss * (pos * t + neg * (1 - t))
    w = weight.to(logits.dtype).expand_as(loss)
    return (loss * w).sum() / w.sum().clamp_min(1e-12)


def _frequencies(
    class_names: Sequence[str], frequencies: Mapping[str, float] | Sequence[float]
) -> list[float | None]:
    """The frequency of every class in order (None where missing, with a warning), checked to be fractions."""
    names = tuple(class_names)
    if isinstance(frequencies, Mapping):
        missing = [n for n in names if n not in frequencies]
        if missing:
            log.warning("no class frequency for %s: they get the neutral weight", ", ".join(missing))
        freq = [frequencies.get(n) for n in names]
    else:
        if len(frequencies) != len(names):
            raise ValueError(
                f"class_frequencies: {len(frequencies)} values for {len(names)} classes {list(names)}"
            )
        freq = list(frequencies)
    out: list[float | None] = []
    for name, f in zip(names, freq, strict=True):
        if f is None:
            out.append(None)
            continue
        f = float(f)
        if not 0.0 <= f <= 1.0 or math.isnan(f):
            raise ValueError(f"class_frequencies[{name!r}] must be a fraction in [0, 1], got {f}")
        out.append(min(max(f, 1e-6), 1 - 1e-6))
    return out


def alpha_from_frequencies(
    class_names: Sequence[str],
    frequencies: Mapping[str, float] | Sequence[float] | None,
    power: float = 0.5,
    limits: tuple[float, float] = (0.05, 0.95),
) -> torch.Tensor:
    """Per-class focal alpha that balances each class's positives against its negatives.

    This is the ``balance`` scheme, bevlab 0.1's default.

    ``alpha / (1 - alpha) = ((1 - f) / f) ** power`` for the positive fraction ``f`` of the class:
    ``power = 1`` balances positives and negatives fully (``alpha = 1 - f``), ``power = 0`` gives 0.5 for
    every class. Clamped to ``limits``. Without frequencies (None) or for a class missing from them, alpha is
    0.5 (with a warning). Classes are not weighted against each other: every class's loss keeps a total
    weight near 1.
    """
    names = tuple(class_names)
    if frequencies is None:
        log.warning("no class frequencies given: focal-loss alpha is 0.5 for every class")
        return torch.full((len(names),), 0.5)
    alpha = []
    for f in _frequencies(names, frequencies):
        if f is None:
            alpha.append(0.5)
            continue
        odds = ((1 - f) / f) ** power
        alpha.append(min(max(odds / (1 + odds), limits[0]), limits[1]))
    return torch.tensor(alpha, dtype=torch.float32)


def positive_weights_from_frequencies(
    class_names: Sequence[str],
    frequencies: Mapping[str, float] | Sequence[float] | None,
    power: float = 0.6,
    max_weight: float = 40.0,
) -> torch.Tensor:
    """Per-class weight of the positives that grows as the class gets rarer.

    This is the ``frequency`` scheme: the paper's "alpha scaled according to the class frequency".

    ``w_c = min((f_max / f_c) ** power, max_weight)`` with ``f_max`` the largest frequency among the classes,
    so the most frequent class weighs 1 and rarer ones more; negatives weigh 1. The authors' release sets such
    weights by hand (BEV positives: drivable 1, other static classes 2, car 6, truck 12, pedestrian 40);
    ``power = 0.6`` and ``max_weight = 40`` give weights of that order for nuScenes-like frequencies.
    A class without a frequency weighs 1 (with a warning).
    """
    names = tuple(class_names)
    if frequencies is None:
        log.warning("no class frequencies given: every class weighs 1 in the focal loss")
        return torch.ones(len(names))
    if not power >= 0 or not max_weight >= 1:
        raise ValueError(f"class weights need power >= 0 and max_weight >= 1, got {power} and {max_weight}")
    freq = _frequencies(names, frequencies)
    known = [f for f in freq if f is not None]
    f_max = max(known) if known else 1.0
    weights = [1.0 if f is None else min((f_max / f) ** power, max_weight) for f in freq]
    return torch.tensor(weights, dtype=torch.float32)


def class_weights_from_frequencies(
    scheme: ClassWeighting,
    class_names: Sequence[str],
    frequencies: Mapping[str, float] | Sequence[float] | None,
    *,
    power: float | None = None,
    max_weight: float = 40.0,
) -> ClassWeights | None:
    """The focal-loss weights of a class-weighting ``scheme`` (docs/model.md, "Class weighting").

    Schemes:

    - ``frequency``: positives weigh :func:`positive_weights_from_frequencies` (``power`` default 0.6, capped
      at ``max_weight``), negatives 1 — rare classes weigh more than frequent ones (the paper);
    - ``balance``: alpha-balanced per class, :func:`alpha_from_frequencies` (``power`` default 0.5): positives
      ``alpha``, negatives ``1 - alpha``; classes are not weighted against each other (bevlab 0.1);
    - ``none``: no class weights (None).
    """
    if scheme == "none":
        return None
    n = len(tuple(class_names))
    if scheme == "frequency":
        pos = positive_weights_from_frequencies(
            class_names, frequencies, 0.6 if power is None else power, max_weight
        )
        return ClassWeights(pos, torch.ones(n))
    if scheme == "balance":
        alpha = alpha_from_frequencies(class_names, frequencies, 0.5 if power is None else power)
        return ClassWeights(alpha, 1 - alpha)
    raise ValueError(f"class weighting must be one of {CLASS_WEIGHTINGS}, got {scheme!r}")

"""Contract checkers of the model components: test one against its extension point as bevlab tests its own.

Every ``check_*`` builds the component (from the factory the network would call, or takes a built module and
works on a copy), feeds it small random inputs with the contract's shapes and raises :class:`AssertionError`
naming the component and the broken rule; it returns ``None`` when the contract holds. They are plain
functions (no pytest needed)::

    from bevlab.testing import check_aggregator

    def test_my_aggregator_meets_the_contract():
        check_aggregator(MyAggregator, channels=8)

The rules are those of :mod:`bevlab.models.base`; bevlab's own components pass them
(``tests/unit/models/test_contracts.py``). The data's checkers are in :mod:`bevlab.testing.data_contracts`.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Iterable, Sequence
from typing import Any, NoReturn

import torch
from torch import nn

from bevlab.geometry import BEVGrid
from bevlab.models.base import Backbone, BEVDecoder, ImageBranch, TemporalAggregator
from bevlab.models.checks import check_tensor, factory_mismatch

SMALL_GRID = BEVGrid(-8.0, 8.0, 1.0, 17.0, 0.5)
"""The default target grid of :func:`check_bev_decoder` (32 x 32 cells)."""


# helpers
def _fail(who: str, rule: str, detail: str = "") -> NoReturn:
    raise AssertionError(f"{who}: {rule}" + (f" ({detail})" if detail else ""))


def _name(obj: Any) -> str:
    return getattr(obj, "__name__", None) or type(obj).__name__


def _build(component: Any, base: type, args: tuple, point: str) -> nn.Module:
    """A module from a factory called with ``args``, or a copy of an already built module."""
    if isinstance(component, nn.Module):
        module = copy.deepcopy(component)
    elif callable(component):
        problem = factory_mismatch(component, args, base)  # the network's own check (bevlab.models.checks)
        if problem is not None:
            _fail(_name(component), f"cannot be built as the network builds {point}", problem)
        module = component(*args)
    else:
        _fail(_name(component), f"is neither a {base.__name__} nor a factory of one")
    if not isinstance(module, base):
        _fail(_name(component), f"built a {type(module).__name__}, which is not a {base.__name__} ({point})")
    return module


def _close(who: str, rule: str, got: torch.Tensor, expected: torch.Tensor, atol: float, rtol: float) -> None:
    if got.shape != expected.shape:
        _fail(who, rule, f"shape {tuple(got.shape)} instead of {tuple(expected.shape)}")
    if not torch.allclose(got, expected, rtol=rtol, atol=atol):
        diff = float((got - expected).abs().max())
        _fail(who, rule, f"largest difference {diff:.3g}, tolerance atol={atol:g} rtol={rtol:g}")


def _check_gradients(who: str, module: nn.Module, inputs: Iterable[torch.Tensor]) -> None:
    """Every trainable parameter (and every input given) received a finite gradient."""
    unused = [n for n, p in module.named_parameters() if p.requires_grad and p.grad is None]
    if unused:
        _fail(
            who,
            "every trainable parameter must take part in the output (unused ones break DDP)",
            f"no gradient for {unused[:5]}" + (f" and {len(unused) - 5} more" if len(unused) > 5 else ""),
        )
    bad = [n for n, p in module.named_parameters() if p.grad is not None and not torch.isfinite(p.grad).all()]
    if bad:
        _fail(who, "gradients must be finite", f"NaN or inf in the gradient of {bad[:5]}")
    for x in inputs:
        if x.grad is None or not torch.isfinite(x.grad).all():
            _fail(who, "the gradient with respect to the input must exist and be finite")


def _random_weights(like: torch.Tensor, g: torch.Generator) -> torch.Tensor:
    return torch.randn(like.shape, generator=g, dtype=like.dtype)


# aggregators
def _aggregator_inputs(
    g: torch.Generator, b: int, t: int, c: int, hw: tuple[int, int]
) -> tuple[torch.Tensor, torch.Tensor]:
    """float64 ``b t c h w`` signed features (mostly negative) and a ``b t 1 h w`` mask with two test cells.

    Cell (0, 0) is seen by no frame, cell (0, 1) by the first frame only.
    """
    x = torch.randn(b, t, c, *hw, generator=g, dtype=torch.float64) * 3 - 2
    mask = torch.rand(b, t, 1, *hw, generator=g) < 0.6
    mask[:, :, :, 0, 0] = False
    if hw[1] > 1:
        mask[:, :, :, 0, 1] = False
        mask[:, 0, :, 0, 1] = True
    return x, mask


def check_aggregator(
    aggregator: Callable[[int], TemporalAggregator] | TemporalAggregator,
    channels: int = 4,
    *,
    frames: Sequence[int] = (1, 2, 3, 5),
    size: tuple[int, int] = (6, 7),
    batch: int = 2,
    seed: int = 0,
    atol: float = 1e-6,
    rtol: float = 1e-6,
) -> None:
    """Check a :class:`~bevlab.models.TemporalAggregator` against its contract.

    The contract: ``x`` ``b t c h w`` and ``mask`` ``b t 1 h w`` -> ``b c h w``.

    ``aggregator`` is the factory the network calls as ``aggregator(channels)`` (usually the class, or a
    ``functools.partial`` of it) or a built module for ``channels``. Run in float64 (a copy, eval mode) for
    every clip length in ``frames`` (only 1 for ``reference_only`` aggregators), the rules are:

    - the output is ``b c h w``, finite, of the input dtype (float32 and float64);
    - a cell that no frame sees gets exactly 0;
    - symmetric: any order of the frames (a different one per clip) gives the same output;
    - masked-out cells are absent: whatever values they hold, the output is the same;
    - a frame that sees nothing changes nothing (masked cells are not zeros: features are signed);
    - clips of a batch are independent;
    - in train mode every trainable parameter gets a finite gradient, the features too, and features of
      masked-out cells get exactly zero gradient.
    """
    agg = _build(aggregator, TemporalAggregator, (channels,), "aggregators")
    who = type(agg).__name__
    g = torch.Generator().manual_seed(seed)
    exact = copy.deepcopy(agg).double().eval()
    counts = (1,) if agg.reference_only else tuple(frames)
    with torch.no_grad():
        for t in counts:
            x, mask = _aggregator_inputs(g, batch, t, channels, size)
            out = check_tensor(
                who, f"the output for t = {t}", exact(x, mask), (batch, channels, *size), x.dtype
            )
            unseen = ~mask.any(1).expand_as(out)
            if out[unseen].abs().max() != 0:
                _fail(who, "a cell that no frame sees must get exactly 0", f"t = {t}")
            _close(
                who,
                f"clips of a batch must be independent (t = {t})",
                exact(x[1:], mask[1:]),
                out[1:],
                atol,
                rtol,
            )
            garbage = torch.where(mask, x, 1e4 * torch.randn(x.shape, generator=g, dtype=x.dtype))
            _close(
                who,
                f"masked-out cells must not change the output (t = {t})",
                exact(garbage, mask),
                out,
                atol,
                rtol,
            )
            if t > 1:
                perm = torch.stack([torch.randperm(t, generator=g) for _ in range(batch)])  # b t
                bi = torch.arange(batch)[:, None]
                _close(
                    who,
                    f"the output must not depend on the order of the frames (t = {t})",
                    exact(x[bi, perm], mask[bi, perm]),
                    out,
                    atol,
                    rtol,
                )
            if not agg.reference_only:
                at = int(torch.randint(0, t + 1, (1,), generator=g))
                blind_x = torch.cat([x[:, :at], -5 + x[:, :1], x[:, at:]], 1)
                blind_mask = torch.cat([mask[:, :at], torch.zeros_like(mask[:, :1]), mask[:, at:]], 1)
                _close(
                    who,
                    f"a frame that sees nothing must change nothing (t = {t} + 1)",
                    exact(blind_x, blind_mask),
                    out,
                    atol,
                    rtol,
                )
        x, mask = _aggregator_inputs(g, batch, counts[-1], channels, size)
        check_tensor(
            who,
            "the output for float32 features",
            agg.eval()(x.float(), mask),
            (batch, channels, *size),
            torch.float32,
        )
    agg.train()
    xg = x.float().requires_grad_(True)
    out = agg(xg, mask)
    (out * _random_weights(out, g)).sum().backward()
    _check_gradients(who, agg, [xg])
    leaked = xg.grad[~mask.expand_as(xg)]
    if leaked.numel() and leaked.abs().max() != 0:
        _fail(who, "features of masked-out cells must get zero gradient (they are absent)")


# backbones
def check_backbone(
    backbone: Callable[[], Backbone] | Backbone,
    *,
    image_sizes: Sequence[tuple[int, int]] = ((64, 96), (40, 56)),
    batch: int = 2,
    seed: int = 0,
    atol: float = 1e-4,
    rtol: float = 1e-4,
) -> None:
    """Check a :class:`~bevlab.models.Backbone`: ``n 3 h w`` images in [0, 1] -> stride-8 and stride-4 maps.

    ``backbone`` is a built module (checked on a copy) or a callable without arguments (e.g. the class). The
    image sizes must be multiples of 8 (the network resizes to that). Rules:

    - ``out_channels`` and ``skip_channels`` are positive ints;
    - the output is a :class:`~bevlab.models.BackboneOutput` (or a pair): ``n out_channels h/8 w/8`` and
      ``n skip_channels h/4 w/4``, float32, finite; the images are not modified;
    - in eval mode images of a batch are independent;
    - in train mode it runs on a single image, and every trainable parameter gets a finite gradient.
    """
    net = _build(backbone, Backbone, (), "backbones")
    who = type(net).__name__
    for attr in ("out_channels", "skip_channels"):
        value = getattr(net, attr, None)
        if not isinstance(value, int) or isinstance(value, bool) or value < 1:
            _fail(who, f"{attr} must be set in __init__ to a positive int", f"got {value!r}")
    g = torch.Generator().manual_seed(seed)
    c, cs = net.out_channels, net.skip_channels
    net.eval()
    for h, w in image_sizes:
        if h % 8 or w % 8:
            raise ValueError(f"check_backbone: image sizes must be multiples of 8, got {(h, w)}")
        images = torch.rand(batch, 3, h, w, generator=g)
        before = images.clone()
        with torch.no_grad():
            out = net(images)
            if not isinstance(out, tuple) or len(out) != 2:
                _fail(who, "forward must return BackboneOutput(features, skip)", f"got {type(out).__name__}")
            feats = check_tensor(
                who, f"features of a {h}x{w} image", out[0], (batch, c, h // 8, w // 8), torch.float32
            )
            skip = check_tensor(
                who, f"skip of a {h}x{w} image", out[1], (batch, cs, h // 4, w // 4), torch.float32
            )
            if not torch.equal(images, before):
                _fail(who, "forward must not modify the images in place")
            one = net(images[1:])
            _close(
                who,
                "in eval mode the images of a batch must be independent (features)",
                one[0],
                feats[1:],
                atol,
                rtol,
            )
            _close(
                who,
                "in eval mode the images of a batch must be independent (skip)",
                one[1],
                skip[1:],
                atol,
                rtol,
            )
    net.train()
    h, w = image_sizes[0]
    try:
        net(torch.rand(1, 3, h, w, generator=g))
    except Exception as err:  # noqa: BLE001 - reported as a contract failure
        _fail(who, "must train on a single image (a batch of one reference-only clip)", repr(err))
    feats, skip = net(torch.rand(batch, 3, h, w, generator=g))
    ((feats * _random_weights(feats, g)).sum() + (skip * _random_weights(skip, g)).sum()).backward()
    _check_gradients(who, net, [])


# image branch
def check_image_branch(
    image_branch: Callable[[int, int, int, int], ImageBranch],
    *,
    in_channels: int = 16,
    skip_channels: int = 8,
    num_static: int = 3,
    num_objects: int = 2,
    feature_size: tuple[int, int] = (5, 7),
    batch: int = 2,
    frames: int = 3,
    seed: int = 0,
    atol: float = 1e-5,
    rtol: float = 1e-5,
) -> None:
    """Check an :class:`~bevlab.models.ImageBranch` factory, with ``num_objects`` and with 0 objects.

    The network calls it as ``factory(in_channels, skip_channels, num_static, num_objects)``.

    Rules: ``num_static`` / ``num_objects`` attributes as built; ``decode_static`` of ``n c h/8 w/8`` features
    and an ``n cs h/4 w/4`` skip gives ``n num_static h/4 w/4`` finite float32 logits, images independent in
    eval mode; ``decode_objects`` gives ``b num_objects h/4 w/4`` logits, or None exactly when there are no
    object classes; in train mode every trainable parameter gets a finite gradient.
    """
    g = torch.Generator().manual_seed(seed)
    h8, w8 = feature_size
    n = batch * frames
    for objects in dict.fromkeys((num_objects, 0)):
        branch = _build(
            image_branch, ImageBranch, (in_channels, skip_channels, num_static, objects), "image branches"
        )
        who = f"{type(branch).__name__}(num_objects={objects})"
        if (getattr(branch, "num_static", None), getattr(branch, "num_objects", None)) != (
            num_static,
            objects,
        ):
            _fail(
                who,
                "num_static and num_objects must be the values it was built with",
                f"got {getattr(branch, 'num_static', None)!r}, {getattr(branch, 'num_objects', None)!r}",
            )
        features = torch.randn(n, in_channels, h8, w8, generator=g)
        skip = torch.randn(n, skip_channels, 2 * h8, 2 * w8, generator=g)
        branch.eval()
        with torch.no_grad():
            static = check_tensor(
                who,
                "decode_static",
                branch.decode_static(features, skip),
                (n, num_static, 2 * h8, 2 * w8),
                torch.float32,
            )
            _close(
                who,
                "in eval mode the images must be independent (decode_static)",
                branch.decode_static(features[1:2], skip[1:2]),
                static[1:2],
                atol,
                rtol,
            )
            obj = branch.decode_objects(features[:batch], skip[:batch])
            if objects == 0 and obj is not None:
                _fail(who, "decode_objects must return None without object classes")
            if objects:
                check_tensor(who, "decode_objects", obj, (batch, objects, 2 * h8, 2 * w8), torch.float32)
        branch.train()
        static = branch.decode_static(features, skip)
        loss = (static * _random_weights(static, g)).sum()
        obj = branch.decode_objects(features[:batch], skip[:batch])
        if obj is not None:
            loss = loss + (obj * _random_weights(obj, g)).sum()
        loss.backward()
        _check_gradients(who, branch, [])


# BEV decoder
def check_bev_decoder(
    bev_decoder: Callable[[int, int, int, BEVGrid, BEVGrid], BEVDecoder],
    *,
    in_channels: int = 16,
    skip_channels: int = 8,
    num_outputs: int = 3,
    grid: BEVGrid = SMALL_GRID,
    margins: tuple[float, float, float] = (2.0, 2.0, 2.0),
    batch: int = 2,
    seed: int = 0,
    atol: float = 1e-5,
    rtol: float = 1e-5,
) -> None:
    """Check a :class:`~bevlab.models.BEVDecoder` factory.

    The network calls it as ``factory(in_channels, skip_channels, num_outputs, extended_grid, target_grid)``.

    The extended grid is ``grid.extended(*margins, multiple=8)`` (as :class:`~bevlab.models.BEVNet` builds
    it). Rules: ``forward(x, skip)`` with ``x`` ``b in_channels`` on the extended grid at stride 8 and
    ``skip`` ``b skip_channels`` at stride 4 gives ``b num_outputs gh gw`` finite float32 logits on the
    target grid; samples are independent in eval mode; every trainable parameter gets a finite gradient.
    """
    extended = grid.extended(*margins, multiple=8)
    dec = _build(
        bev_decoder, BEVDecoder, (in_channels, skip_channels, num_outputs, extended, grid), "BEV decoders"
    )
    who = type(dec).__name__
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(batch, in_channels, *extended.at_stride(8).shape, generator=g)
    skip = torch.randn(batch, skip_channels, *extended.at_stride(4).shape, generator=g)
    dec.eval()
    with torch.no_grad():
        out = check_tensor(who, "the output", dec(x, skip), (batch, num_outputs, *grid.shape), torch.float32)
        _close(
            who,
            "in eval mode the samples of a batch must be independent",
            dec(x[1:], skip[1:]),
            out[1:],
            atol,
            rtol,
        )
    dec.train()
    out = dec(x, skip)
    (out * _random_weights(out, g)).sum().backward()
    _check_gradients(who, dec, [])


__all__ = [
    "SMALL_GRID",
    "check_tensor",
    "check_aggregator",
    "check_backbone",
    "check_bev_decoder",
    "check_image_branch",
]

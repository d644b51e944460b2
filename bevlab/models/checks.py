"""Run-time checks of the injected components: built as the network builds them, first outputs in contract.

:class:`~bevlab.models.BEVNet` builds the image branch, the aggregators and the BEV decoder from factories
(:mod:`bevlab.models.base` says how each is called) and checks the first output of every component against
its contract (shape and dtype, the rules of :func:`check_tensor`), once: a
component that does not fit stops the run with one :class:`~bevlab.errors.ComponentError` line naming the
option, the class, the package it comes from and what was expected, instead of a torch traceback deep in the
network. The behavioural rules (symmetry in the frames, masked cells absent, independence, gradients) are
not checked at run time: only the contract checkers of :mod:`bevlab.testing` test them.
"""

from __future__ import annotations

import functools
import inspect
from collections.abc import Callable, Sequence
from importlib.metadata import packages_distributions
from typing import Any, NoReturn

import torch
from torch import nn

from bevlab.errors import ComponentError

FACTORY_CALLS: dict[str, str] = {
    "image_branch": "factory(in_channels, skip_channels, num_static, num_objects)",
    "aggregator": "factory(channels)",
    "bev_decoder": "factory(in_channels, skip_channels, num_outputs, extended_grid, target_grid)",
}
"""How :class:`~bevlab.models.BEVNet` calls each factory (the contracts of :mod:`bevlab.models.base`)."""

LABELS: dict[str, str] = {
    "backbone": "backbone",
    "image_branch": "image branch",
    "aggregator": "aggregator",
    "bev_decoder": "BEV decoder",
}
"""What messages call the component of each option of the task."""

CHECKERS: dict[str, str] = {
    "backbone": "check_backbone",
    "image_branch": "check_image_branch",
    "aggregator": "check_aggregator",
    "bev_decoder": "check_bev_decoder",
}
"""The :mod:`bevlab.testing` checker of each option's extension point."""


def origin(cls: type) -> str:
    """Where ``cls`` comes from, for messages: ``package X`` or ``module X``.

    ``package X``: the distribution that provides ``cls``, as ``bevlab plugins`` shows it; ``module X`` for a
    class no installed distribution provides.
    """
    from bevlab.plugins import components_of, extension_points

    path, top = f"{cls.__module__}.{cls.__qualname__}", cls.__module__.split(".", 1)[0]
    dists = packages_distributions().get(top)
    for base in extension_points().values():
        if isinstance(cls, type) and issubclass(cls, base):
            for info in components_of(base):
                if info.class_path == path and (info.origin != top or dists):
                    return f"package {info.origin}"  # as bevlab plugins says (the plugin's distribution)
    return f"package {dists[0]}" if dists else f"module {cls.__module__}"


def describe(component: Any, option: str) -> str:
    """``the aggregator AttentionAggregator (package bevlab-attention-aggregator)``: a component, for errors.

    A factory that is not a class is ``the aggregator factory make_it (module my.module)``.
    """
    label = LABELS.get(option, option)
    if not isinstance(component, (type, nn.Module)):
        name = getattr(component, "__qualname__", type(component).__name__)
        return f"the {label} factory {name} (module {getattr(component, '__module__', '?')})"
    cls = component if isinstance(component, type) else type(component)
    return f"the {label} {cls.__name__} ({origin(cls)})"


def _target(factory: Callable, base: type) -> tuple[Any, inspect.Signature | None]:
    """The class (or callable) a factory builds and the signature it is called with.

    jsonargparse's factories (``class_path`` + ``init_args`` of a ``Callable[..., Base]`` option) are
    ``partial(instantiator, cls, **init_args)``, whose own signature says nothing: their class's is used.
    """
    if isinstance(factory, functools.partial):
        classes = [a for a in factory.args if isinstance(a, type) and issubclass(a, base)]
        if classes and factory.func is not classes[-1]:
            target = functools.partial(classes[-1], **factory.keywords)
            return classes[-1], _signature(target)
    target = factory.func if isinstance(factory, functools.partial) else factory
    return target, _signature(factory)


def _signature(fn: Callable) -> inspect.Signature | None:
    try:
        return inspect.signature(fn)
    except (TypeError, ValueError):  # some builtins have none
        return None


def factory_mismatch(factory: Callable, args: Sequence[Any], base: type) -> str | None:
    """Why ``factory(*args)`` cannot be called (its parameters do not take ``args``), or None."""
    target, signature = _target(factory, base)
    if signature is None:
        return None
    try:
        signature.bind(*args)
    except TypeError as err:
        shown = signature.replace(return_annotation=inspect.Signature.empty)
        return f"its signature is {getattr(target, '__name__', 'factory')}{shown}: {err}"
    return None


def build(factory: Callable, args: Sequence[Any], base: type, option: str) -> nn.Module:
    """``factory(*args)``, as the network builds a component of the extension point ``base``.

    Args:
        factory: the component's class or factory.
        args: the contract's arguments (e.g. ``(channels,)`` for an aggregator).
        base: the extension point (:mod:`bevlab.models.base`).
        option: the option that chose the component (``aggregator``), for the error.

    Raises:
        ComponentError: the constructor does not take the contract's arguments, the class is abstract, or
            the factory builds something else than a ``base``.
    """
    target, _ = _target(factory, base)
    problem = factory_mismatch(factory, args, base)
    if isinstance(target, type) and inspect.isabstract(target):
        missing = ", ".join(sorted(getattr(target, "__abstractmethods__", ())))
        problem = f"it does not define the abstract method(s) {missing}"
    if problem is not None:
        raise ComponentError(
            f"{describe(target, option)} cannot be built: the network calls {FACTORY_CALLS[option]} "
            f"(bevlab.models.{base.__name__}), but {problem}",
            field=option,
            hint=f"test it with bevlab.testing.{CHECKERS[option]}",
        )
    module = factory(*args)
    if not isinstance(module, base):
        raise ComponentError(
            f"{describe(target, option)} built a {type(module).__name__}, which is not a "
            f"bevlab.models.{base.__name__}",
            field=option,
        )
    return module


def _autocast() -> bool:
    try:
        return any(torch.is_autocast_enabled(device) for device in ("cuda", "cpu"))
    except TypeError:  # torch < 2.4: no device argument
        return torch.is_autocast_enabled() or torch.is_autocast_cpu_enabled()


def _extension_point(component: nn.Module) -> str:
    return next(c.__name__ for c in type(component).__mro__ if c.__module__ == "bevlab.models.base")


def _contract_failure(who: str, rule: str, detail: str = "") -> NoReturn:
    raise AssertionError(f"{who}: {rule}" + (f" ({detail})" if detail else ""))


def check_tensor(
    who: str, what: str, out: Any, shape: Sequence[int], dtype: torch.dtype | None, *, finite: bool = True
) -> torch.Tensor:
    """Check the rules every output of a contract shares; returns ``out``.

    The network's check of each component's first output and the contract tests of :mod:`bevlab.testing`
    both use it.

    Args:
        who: the component, first in the message.
        what: the output (``the features``).
        out: the output.
        shape: its expected shape.
        dtype: its expected dtype (None: any floating dtype).
        finite: require finite values.

    Raises:
        AssertionError: ``"<who>: <what> must ... (got ...)"``, for the first rule ``out`` breaks.
    """
    if not isinstance(out, torch.Tensor):
        _contract_failure(who, f"{what} must be a tensor", f"got {type(out).__name__}")
    if tuple(out.shape) != tuple(shape):
        _contract_failure(who, f"{what} must have shape {tuple(shape)}", f"got {tuple(out.shape)}")
    if dtype is None and not out.is_floating_point():
        _contract_failure(who, f"{what} must be a floating-point tensor", f"got {out.dtype}")
    if dtype is not None and out.dtype != dtype:
        _contract_failure(who, f"{what} must keep the input dtype {dtype}", f"got {out.dtype}")
    if finite and not torch.isfinite(out).all():
        _contract_failure(who, f"{what} has NaN or infinite values")
    return out


def check_output(
    component: nn.Module, option: str, what: str, out: Any, shape: Sequence[int], like: torch.Tensor
) -> None:
    """Check that ``out`` of ``component`` is a tensor of ``shape`` and of the dtype of its input ``like``.

    Under autocast any floating dtype passes. Values are not checked (a NaN from the data is for the loss
    guard).

    Raises:
        ComponentError: for the option ``model.init_args.<option>``, when ``out`` breaks a rule.
    """
    dtype = None if _autocast() else like.dtype
    try:
        check_tensor("", what, out, shape, dtype, finite=False)
    except AssertionError as err:
        raise ComponentError(
            f"{describe(component, option)} broke its contract at the first forward pass: "
            f"{str(err).removeprefix(': ')}; the contract is bevlab.models.{_extension_point(component)}",
            field=f"model.init_args.{option}",
            hint=f"test it with bevlab.testing.{CHECKERS[option]}",
        ) from None


def check_once(
    checked: set[str],
    key: str,
    component: nn.Module,
    option: str,
    what: str,
    out: Any,
    shape: Sequence[int],
    like: torch.Tensor,
) -> None:
    """:func:`check_output`, the first time ``key`` is seen (then recorded in ``checked``).

    So the network checks each output once. Not while ``torch.compile`` traces (the check would add graph
    breaks).
    """
    if key in checked or _compiling():
        return
    check_output(component, option, what, out, shape, like)
    checked.add(key)


def _compiling() -> bool:
    compiling = getattr(getattr(torch, "compiler", None), "is_compiling", None)
    return bool(compiling is not None and compiling())


def check_backbone(backbone: nn.Module) -> tuple[int, int]:
    """``(out_channels, skip_channels)`` of a backbone: it must set them to positive ints in ``__init__``.

    Raises:
        ComponentError: they are not positive ints.
    """
    values = [getattr(backbone, attr, None) for attr in ("out_channels", "skip_channels")]
    if not all(isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in values):
        raise ComponentError(
            f"{describe(backbone, 'backbone')} must set out_channels and skip_channels to positive ints in "
            f"__init__ (got {values[0]!r}, {values[1]!r}); the contract is bevlab.models.Backbone",
            field="backbone",
            hint="test it with bevlab.testing.check_backbone",
        )
    return values[0], values[1]


def check_backbone_output(checked: set[str], backbone: nn.Module, out: Any, images: torch.Tensor) -> None:
    """Once: check that the backbone returned ``BackboneOutput(features, skip)`` of the contract's shapes.

    For ``images`` ``n 3 h w`` (a multiple of 8): features ``n out_channels h/8 w/8``, skip
    ``n skip_channels h/4 w/4``.

    Raises:
        ComponentError: ``out`` breaks the contract.
    """
    if "backbone" in checked or _compiling():
        return
    n, _, h, w = images.shape
    if not isinstance(out, tuple) or len(out) != 2:
        raise ComponentError(
            f"{describe(backbone, 'backbone')} broke its contract at the first forward pass: forward must "
            f"return BackboneOutput(features, skip) (got {type(out).__name__}); the contract is "
            "bevlab.models.Backbone",
            field="model.init_args.backbone",
            hint="test it with bevlab.testing.check_backbone",
        )
    check_output(
        backbone, "backbone", "the features", out[0], (n, backbone.out_channels, h // 8, w // 8), images
    )
    check_output(
        backbone, "backbone", "the skip", out[1], (n, backbone.skip_channels, h // 4, w // 4), images
    )
    checked.add("backbone")


def check_objects_output(
    checked: set[str], branch: nn.Module, objects: Any, num_objects: int, skip: torch.Tensor
) -> None:
    """Once: check that ``decode_objects`` gave ``b num_objects h/4 w/4`` logits, or None without objects.

    The size is that of the reference's ``skip`` ``b cs h/4 w/4``; None is right exactly when
    ``num_objects == 0``.

    Raises:
        ComponentError: ``objects`` breaks the contract.
    """
    if "objects" in checked or _compiling():
        return
    if num_objects == 0 and objects is not None:
        raise ComponentError(
            f"{describe(branch, 'image_branch')} broke its contract at the first forward pass: "
            "decode_objects must return None without object classes; the contract is "
            "bevlab.models.ImageBranch",
            field="model.init_args.image_branch",
            hint="test it with bevlab.testing.check_image_branch",
        )
    if num_objects:
        shape = (skip.shape[0], num_objects, *skip.shape[-2:])
        check_output(branch, "image_branch", "decode_objects", objects, shape, skip)
    checked.add("objects")


__all__ = [
    "build",
    "check_backbone",
    "check_backbone_output",
    "check_objects_output",
    "check_once",
    "check_output",
    "describe",
    "factory_mismatch",
    "origin",
]

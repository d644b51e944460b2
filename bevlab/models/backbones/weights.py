"""Pretrained weights and freezing for backbones.

``weights`` is either a path to a local file (a ``state_dict``, or a checkpoint with a ``state_dict`` or
``model`` entry) or a torchvision weight name such as ``"ResNet50_Weights.IMAGENET1K_V2"`` (downloaded by
torchvision on first use, then cached in ``$TORCH_HOME``; nothing downloads when ``weights`` is None).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Mapping
from pathlib import Path

import torch
from torch import nn

log = logging.getLogger("bevlab.models")

StateDict = Mapping[str, torch.Tensor]


NO_WEIGHTS = ("", "none", "null")
"""Strings that mean "no weights": jsonargparse 4.54 turns a command-line ``null`` for an init arg of a
component nested in the model (``--model.init_args.backbone.init_args.weights null``) into the string
'None'."""


def no_weights(weights: str | Path | None) -> bool:
    """True when ``weights`` asks for random initialisation."""
    return weights is None or (isinstance(weights, str) and weights.strip().lower() in NO_WEIGHTS)


def read_state_dict(weights: str | Path) -> tuple[dict[str, torch.Tensor], str]:
    """The state dict named by ``weights`` (local file or torchvision weight name) and a description."""
    path = Path(weights).expanduser()
    if path.is_file():
        obj = torch.load(path, map_location="cpu", weights_only=True)
        if isinstance(obj, Mapping):
            for key in ("state_dict", "model"):
                if key in obj and isinstance(obj[key], Mapping):
                    obj = obj[key]
                    break
        if not isinstance(obj, Mapping) or not all(isinstance(v, torch.Tensor) for v in obj.values()):
            raise ValueError(f"backbone weights: {path} does not hold a state_dict of tensors")
        return dict(obj), f"file {path}"
    if path.suffix in (".pt", ".pth", ".ckpt", ".bin", ".safetensors") or "/" in str(weights):
        raise FileNotFoundError(f"backbone weights: file {path} does not exist")
    from torchvision.models import get_weight

    try:
        enum = get_weight(str(weights))
    except (ValueError, KeyError, AttributeError) as err:
        raise ValueError(
            f"backbone weights: {weights!r} is neither an existing file nor a torchvision weight name "
            "(e.g. 'ResNet50_Weights.IMAGENET1K_V2', 'DeepLabV3_ResNet50_Weights.COCO_WITH_VOC_LABELS_V1')"
        ) from err
    return dict(enum.get_state_dict(progress=True)), f"torchvision {weights}"


def load_into(
    module: nn.Module,
    state: StateDict,
    source: str,
    translate: Callable[[str], str | None],
    required_prefixes: tuple[str, ...],
) -> None:
    """Load ``state`` into ``module`` after renaming each key with ``translate`` (None drops the key).

    A state dict saved from ``module`` itself loads unchanged. Every parameter or buffer of ``module`` whose
    name starts with one of ``required_prefixes`` must be provided; anything else the file holds is reported.
    """
    own = module.state_dict()
    if set(state) <= set(own) and any(k.startswith(required_prefixes) for k in state):
        mapped = dict(state)
    else:
        mapped = {}
        for key, value in state.items():
            new = translate(key)
            if new is not None and new in own:
                mapped[new] = value
    shapes = [k for k, v in mapped.items() if v.shape != own[k].shape]
    if shapes:
        k = shapes[0]
        raise ValueError(
            f"backbone weights from {source}: shape of {k} is {tuple(mapped[k].shape)}, "
            f"the model has {tuple(own[k].shape)} ({len(shapes)} mismatches)"
        )
    missing = [k for k in own if k.startswith(required_prefixes) and k not in mapped]
    if missing:
        raise ValueError(
            f"backbone weights from {source} do not match this backbone: {len(missing)} of its tensors are "
            f"missing, e.g. {missing[:3]} (is it the right architecture?)"
        )
    module.load_state_dict(mapped, strict=False)
    unused = len(state) - len(mapped)
    log.info("loaded backbone weights from %s (%d tensors, %d unused)", source, len(mapped), unused)


def freeze(module: nn.Module) -> None:
    """Stop gradients into ``module`` and keep its BatchNorm layers in eval mode (:func:`keep_frozen_bn`)."""
    for p in module.parameters():
        p.requires_grad_(False)
    for m in module.modules():
        if isinstance(m, nn.modules.batchnorm._BatchNorm):
            m._bevlab_frozen = True  # type: ignore[attr-defined]


def freeze_batchnorm(module: nn.Module) -> None:
    """Freeze every BatchNorm layer of ``module`` (statistics and affine parameters)."""
    for m in module.modules():
        if isinstance(m, nn.modules.batchnorm._BatchNorm):
            freeze(m)


def keep_frozen_bn(module: nn.Module) -> None:
    """Put frozen BatchNorm layers back into eval mode (call after ``module.train()``).

    Frozen: marked by :func:`freeze`, or affine parameters that take no gradient, which survive
    ``SyncBatchNorm.convert_sync_batchnorm`` (``--trainer.sync_batchnorm true`` replaces the layers and drops
    the mark, not the parameters).
    """
    for m in module.modules():
        if getattr(m, "_bevlab_frozen", False) or _frozen_affine(m):
            m.eval()


def _frozen_affine(m: nn.Module) -> bool:
    weight = getattr(m, "weight", None)
    return isinstance(m, nn.modules.batchnorm._BatchNorm) and weight is not None and not weight.requires_grad

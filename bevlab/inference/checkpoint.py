"""What a ``bevlab fit`` checkpoint holds for inference: the task (network) and its data module's options.

Under LightningCLI both the task's and the data module's hyperparameters are plain config values (with their
``_class_path``), so a checkpoint alone rebuilds the model and the data it was trained on; options can be
overridden (e.g. another ``dataroot`` or ``val_scenes``).
"""

from __future__ import annotations

import sys
from argparse import ArgumentError
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import torch

from bevlab.errors import ConfigError, DataError

if TYPE_CHECKING:
    from bevlab.tasks import BEVSegmentationTask

DATAMODULE_KEY = "datamodule_hyper_parameters"
NOT_ARCHITECTURE = frozenset({
    "_instantiator", "class_frequencies", "optimizer", "lr_scheduler", "monitor", "val_images", "thresholds",
    "eval_pose_noise_std", "loss_weights", "focal_gamma", "alpha_power", "occluded_weight",
})  # fmt: skip
"""Task options that do not shape the network's weights (left out when naming what differs)."""


@dataclass
class LoadedCheckpoint:
    """A ``bevlab fit`` checkpoint as :func:`load_checkpoint` returns it: the task and its data options."""

    path: Path
    task: BEVSegmentationTask
    """The task in eval mode (its ``net`` is the :class:`~bevlab.models.BEVNet`)."""
    data_hparams: dict[str, Any] = field(default_factory=dict)
    """The data module's init args (empty when the checkpoint has none)."""

    def clip_options(self) -> dict[str, Any]:
        """The evaluation clips of the data module: ``image_size``, ``num_frames``, ``ref_index`` and ``gap``.

        ``ref_index`` is normalised to ``[0, num_frames)``; ``gap`` is None where the data module does not
        say it or gives a range.
        """
        hp = self.data_hparams
        n = hp.get("eval_num_frames")
        ref = hp.get("eval_ref_index")
        gap = hp.get("eval_gap")
        size = hp.get("image_size")
        return {
            "image_size": tuple(int(v) for v in size) if size is not None else None,
            "num_frames": n,
            "ref_index": ref % n if (ref is not None and n) else ref,
            "gap": int(gap[0]) if gap is not None and gap[0] == gap[1] else None,
        }

    def datamodule(self, **overrides: Any):
        """Rebuild the checkpoint's data module with ``overrides`` of its init args.

        Its class must already be imported (bevlab's own, or a plugin's loaded by ``bevlab.cli``), as
        Lightning requires for classes named by a checkpoint.
        """
        from lightning.pytorch.cli import instantiate_module

        from bevlab.data.base import BEVDataModule
        from bevlab.plugins import load_builtins

        if not self.data_hparams:
            raise DataError(
                "holds no data module options (was it made by 'bevlab fit' with a data module that calls "
                "save_hyperparameters()?)", path=self.path,
            )  # fmt: skip
        load_builtins()
        hparams = {k: v for k, v in self.data_hparams.items() if k != "_instantiator"}
        class_path = hparams.get("_class_path")
        if class_path is not None:
            module, _, name = str(class_path).rpartition(".")
            cls = getattr(sys.modules.get(module), name, None)
            if not (isinstance(cls, type) and issubclass(cls, BEVDataModule)):
                raise DataError(
                    f"its data module {class_path} is not an imported BEVDataModule", path=self.path,
                    hint="install the plugin that provides it",
                )  # fmt: skip
        unknown = [k for k in overrides if k not in hparams]
        if unknown:
            known = ", ".join(k for k in hparams if not k.startswith("_"))
            raise ConfigError(f"{unknown} are not options of {class_path}; it has: {known}", field="data")
        return instantiate_module(BEVDataModule, {**hparams, **overrides})


def read_checkpoint(path: str | Path, option: str | None = None) -> dict[str, Any]:
    """The content of a Lightning checkpoint file (torch's ``weights_only`` loading, memory-mapped).

    A missing file, a folder, a truncated or foreign file (random bytes, another format) and a file without
    weights are :class:`~bevlab.errors.BEVLabError` naming the file and ``option``.
    """
    path = Path(path)
    todo = "pass the .ckpt file of a 'bevlab fit' run (e.g. <run>/checkpoints/last.ckpt)"
    if not path.exists():
        raise ConfigError("no such checkpoint file", path=path, field=option, hint=todo)
    if path.is_dir():
        found = sorted(str(p) for p in path.rglob("*.ckpt"))[:3]
        hint = f"pass one of the checkpoints in it, e.g. {', '.join(found)}" if found else todo
        raise ConfigError("is a folder, not a checkpoint file", path=path, field=option, hint=hint)
    try:
        content = torch.load(path, map_location="cpu", weights_only=True, mmap=True)
    except Exception as err:  # noqa: BLE001 - truncated, random bytes, a pickle of other objects: all say so
        reason = " ".join(str(err).split())[:160]
        raise DataError(
            f"cannot be read as a checkpoint: truncated or not a torch checkpoint ({type(err).__name__}: "
            f"{reason})", path=path, field=option,
            hint="copy the file again if a copy was cut short, or pass another checkpoint",
        ) from None  # fmt: skip
    if not isinstance(content, Mapping) or not isinstance(content.get("state_dict"), Mapping):
        raise DataError(
            "is not a Lightning checkpoint (it holds no state_dict)", path=path, field=option, hint=todo
        )
    return dict(content)


def _flatten(value: Any, prefix: str) -> dict[str, Any]:
    """Dotted leaves of nested mappings (``backbone.init_args.stages``)."""
    if isinstance(value, Mapping):
        out: dict[str, Any] = {}
        for key, sub in value.items():
            out.update(_flatten(sub, f"{prefix}.{key}" if prefix else str(key)))
        return out
    return {prefix: list(value) if isinstance(value, tuple) else value}


def option_differences(saved: Mapping[str, Any], current: Mapping[str, Any], prefix: str) -> list[str]:
    """``<prefix>.<option> (<saved> in the checkpoint, <current> in the config)`` per differing option.

    Only architecture options count (those not in :data:`NOT_ARCHITECTURE`); nested options are compared
    by their dotted leaves.
    """

    def plain(hp: Mapping[str, Any]) -> dict[str, Any]:
        kept = {k: v for k, v in hp.items() if k not in NOT_ARCHITECTURE}
        return _flatten({k: v.to_dict() if hasattr(v, "to_dict") else v for k, v in kept.items()}, "")

    a, b = plain(saved), plain(current)
    missing = object()
    return [
        f"{prefix}.{k} ({a.get(k, '(unset)')!r} in the checkpoint, {b.get(k, '(unset)')!r} in the config)"
        for k in sorted(set(a) | set(b))
        if a.get(k, missing) != b.get(k, missing) and not k.startswith("_")
    ]


def weights_mismatch(state_dict: Mapping[str, Any], model: torch.nn.Module) -> str | None:
    """A sentence naming the first weights of ``state_dict`` that do not fit ``model``; None when all fit.

    A weight does not fit when ``model`` has not got it, lacks it or holds it with another shape.
    """
    own = model.state_dict()
    shapes = [k for k in own if k in state_dict and tuple(own[k].shape) != tuple(state_dict[k].shape)]
    if shapes:
        k = shapes[0]
        return (f"{len(shapes)} weights have other shapes, e.g. {k}: {list(state_dict[k].shape)} in the "
                f"checkpoint, {list(own[k].shape)} in the configured network")  # fmt: skip
    missing = [k for k in own if k not in state_dict]
    extra = [k for k in state_dict if k not in own]
    if missing:
        return f"the checkpoint lacks {len(missing)} weights of the configured network, e.g. {missing[0]}"
    if extra:
        return f"the checkpoint holds {len(extra)} weights the configured network has not, e.g. {extra[0]}"
    return None


def check_weights_fit(
    checkpoint: Mapping[str, Any], model: torch.nn.Module, path: str | Path, option: str = "--ckpt_path"
) -> None:
    """Raise a :class:`~bevlab.errors.ConfigError` when ``checkpoint``'s weights do not fit ``model``.

    Args:
        checkpoint: the loaded checkpoint (its ``state_dict`` and ``hyper_parameters``).
        model: a LightningModule whose ``hparams`` are its options.
        path: the checkpoint's file, for the error.
        option: the command-line option that gave the checkpoint, for the error.

    Raises:
        ConfigError: a weight does not fit; the error names the checkpoint, the first such weight and the
            architecture options that differ (checkpoint vs config).
    """
    problem = weights_mismatch(checkpoint["state_dict"], model)
    if problem is None:
        return
    saved = checkpoint.get("hyper_parameters") or {}
    differ = option_differences(saved, dict(getattr(model, "hparams", {})), "model.init_args")
    which = (
        f"; options that differ: {', '.join(differ)}"
        if differ
        else ("; the options are the same, so the components' code changed since the checkpoint was written")
    )
    raise ConfigError(
        f"was trained with another network: {problem}{which}", path=path, field=option,
        hint="pass the options it was trained with (its run's config.yaml), or a checkpoint of this network",
    )  # fmt: skip


def load_checkpoint(
    path: str | Path, map_location: str | torch.device = "cpu", option: str | None = None
) -> LoadedCheckpoint:
    """Load a checkpoint of :class:`~bevlab.tasks.BEVSegmentationTask` (torch's ``weights_only`` loading).

    A file that is not such a checkpoint (missing, a folder, truncated, random bytes, weights that do not fit
    the network its options describe, a component class that is not installed) is a
    :class:`~bevlab.errors.BEVLabError` naming the file (and ``option``, the command-line option that gave
    it).
    """
    from bevlab.tasks import BEVSegmentationTask

    path = Path(path)
    raw = read_checkpoint(path, option)
    hint = "pass a checkpoint written by 'bevlab fit' with this bevlab and the plugins it used installed"
    try:
        task = BEVSegmentationTask.load_from_checkpoint(path, map_location=map_location).eval()
    except RuntimeError as err:  # load_state_dict: missing, unexpected or other-shaped weights
        first = " ".join(str(err).split())[:300]
        raise DataError(f"its weights do not fit the network its options describe ({first})", path=path,
                        field=option, hint=hint) from None  # fmt: skip
    except (ValueError, TypeError, ImportError, AttributeError, KeyError, ArgumentError) as err:
        if isinstance(err, DataError):
            raise
        first = " ".join(str(err).split())[:300]
        raise DataError(f"cannot rebuild the model from its options ({type(err).__name__}: {first})",
                        path=path, field=option, hint=hint) from None  # fmt: skip
    return LoadedCheckpoint(path, task, dict(raw.get(DATAMODULE_KEY) or {}))


__all__ = [
    "LoadedCheckpoint",
    "check_weights_fit",
    "load_checkpoint",
    "option_differences",
    "read_checkpoint",
    "weights_mismatch",
]

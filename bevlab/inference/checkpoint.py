"""What a ``bevlab fit`` checkpoint holds for inference: the task (network) and its data module's options.

Under LightningCLI both the task's and the data module's hyperparameters are plain config values (with their
``_class_path``), so a checkpoint alone rebuilds the model and the data it was trained on; options can be
overridden (e.g. another ``dataroot`` or ``val_scenes``).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from bevlab.tasks import BEVSegmentationTask

DATAMODULE_KEY = "datamodule_hyper_parameters"


@dataclass
class LoadedCheckpoint:
    path: Path
    task: BEVSegmentationTask
    """The task in eval mode (its ``net`` is the :class:`~bevlab.models.BEVNet`)."""
    data_hparams: dict[str, Any] = field(default_factory=dict)
    """The data module's init args (empty when the checkpoint has none)."""

    def clip_options(self) -> dict[str, Any]:
        """The evaluation clips of the data module: ``image_size``, ``num_frames``, ``ref_index`` (normalised
        to ``[0, num_frames)``) and ``gap`` (None where the data module does not say it or gives a range)."""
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
            raise ValueError(
                f"checkpoint {self.path} holds no data module hyperparameters (was it made by 'bevlab fit' "
                "with a data module that calls save_hyperparameters()?)"
            )
        load_builtins()
        hparams = {k: v for k, v in self.data_hparams.items() if k != "_instantiator"}
        class_path = hparams.get("_class_path")
        if class_path is not None:
            module, _, name = str(class_path).rpartition(".")
            cls = getattr(sys.modules.get(module), name, None)
            if not (isinstance(cls, type) and issubclass(cls, BEVDataModule)):
                raise ValueError(
                    f"checkpoint {self.path}: its data module {class_path} is not an imported BEVDataModule "
                    "(install the plugin that provides it)"
                )
        unknown = [k for k in overrides if k not in hparams]
        if unknown:
            known = ", ".join(k for k in hparams if not k.startswith("_"))
            raise ValueError(f"data options {unknown} are not options of {class_path}; it has: {known}")
        return instantiate_module(BEVDataModule, {**hparams, **overrides})


def load_checkpoint(path: str | Path, map_location: str | torch.device = "cpu") -> LoadedCheckpoint:
    """Load a checkpoint of :class:`~bevlab.tasks.BEVSegmentationTask` (torch's ``weights_only`` loading)."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"checkpoint {path} does not exist")
    raw = torch.load(path, map_location="cpu", weights_only=True)
    task = BEVSegmentationTask.load_from_checkpoint(path, map_location=map_location).eval()
    return LoadedCheckpoint(path, task, dict(raw.get(DATAMODULE_KEY) or {}))


__all__ = ["LoadedCheckpoint", "load_checkpoint"]

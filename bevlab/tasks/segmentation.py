"""``BEVSegmentationTask``: the one LightningModule of bevlab.

It is a thin wrapper around :class:`~bevlab.models.BEVNet`.

Components are injected (``class_path`` in YAML): a backbone instance and factories for the parts whose sizes
depend on others. Every ablation row (docs/protocol.md, "Ablation rows") is a YAML overlay of these arguments.
The class layout and the grid come from the data module (linked by the CLI, see :mod:`bevlab.cli.lightning`).
"""

from __future__ import annotations

import logging
import warnings
from collections.abc import Callable, Mapping, Sequence

import lightning as L
import torch
from lightning.pytorch.cli import LRSchedulerCallable, OptimizerCallable

from bevlab.data.protocol import OCCLUSION
from bevlab.errors import ConfigError, NonFiniteLossError
from bevlab.geometry import BEVGrid
from bevlab.losses import (
    BEVSegmentationLoss,
    ClassWeighting,
    LossWeights,
    class_weights_from_frequencies,
)
from bevlab.metrics import BEVIoU, class_thresholds, iou_results
from bevlab.models.aggregators import MaskedMax
from bevlab.models.backbones import ResNetBackbone
from bevlab.models.base import Backbone, BEVDecoder, ImageBranch, TemporalAggregator
from bevlab.models.bev_decoder import ResidualBEVDecoder
from bevlab.models.image_branch import StaticObjectImageBranch
from bevlab.models.network import BEVNet, BEVNetOutput

log = logging.getLogger("bevlab.tasks")
DEFAULT_LOSS_WEIGHTS = LossWeights()


class BEVSegmentationTask(L.LightningModule):
    """Train and evaluate BEV segmentation of static classes, objects and occlusion.

    The network is that of docs/protocol.md, "Network".

    The task trains and computes: losses, the IoU metrics (logged as ``val/iou/<class>``, ...) and
    ``evaluation_results``; the callbacks of :mod:`bevlab.callbacks` present them (the IoU table, validation
    pictures, skipped samples).

    Args:
        backbone: the shared image encoder (default: the light ``ResNetBackbone()``, resnet18 up to layer2).
        image_branch: factory of the image-level branch (default ``StaticObjectImageBranch``); None: none.
        aggregator: factory of the temporal aggregator: ``ReferenceOnly`` (no Temp), ``MaskedMax`` (default)
            or ``MaskedMean``.
        bev_decoder: factory of the BEV decoder (default ``ResidualBEVDecoder``); None: the warped image-level
            outputs are the prediction (the paper's "Img" rows, trained on image-level labels only).
        post_mean: the "Post" baseline (see :class:`~bevlab.models.BEVNet`).
        class_names: output channel order (static, objects, then ``occlusion`` when predicted); linked from
            the data module by the CLI, as are the next three.
        static_classes: the static classes, in order (linked from the data module).
        object_classes: the object classes, in order (linked from the data module).
        grid: the target BEV grid, a :class:`~bevlab.geometry.BEVGrid` or its fields (linked from the data
            module; None: the default grid).
        margins: extended-grid margins (metres): left/right, near, far.
        class_frequencies: positive fraction per class on the training split (for the class weights); None:
            no class weights.
        class_weighting: ``frequency`` (default, the paper: positives of rarer classes weigh more, negatives
            1), ``balance`` (bevlab 0.1: alpha-balanced within each class) or ``none``; see docs/model.md.
        class_weight_power: how strongly the weights follow the frequencies (None: the scheme's default, 0.6
            for ``frequency``, 0.5 for ``balance``).
        max_class_weight: the largest positive weight of the ``frequency`` scheme.
        supervise_warped_image: without a BEV decoder, also apply the BEV loss to the warped image-level
            logits. That is the "Img (BEV-supervised)" row, a stronger baseline than the paper's Img row
            (which trains on image-level labels only, the default); an error with a BEV decoder.
        focal_gamma: focal-loss gamma (the paper: 2).
        occluded_weight: loss weight of occluded cells (default 0.1; 1.0 = the FOV setting).
        loss_weights: weight of every loss term (default: the authors' 1 / 2 / 20 / 0.002).
        thresholds: probability threshold(s) for the IoU: one value, a list in class order or
            ``{class: value}``.
        eval_pose_noise_std: pose noise (metres) on the warps of non-reference frames at validation, test
            and predict.
        optimizer: injected by LightningCLI (an ``OptimizerCallable``; default Adam).
        lr_scheduler: injected by LightningCLI (an ``LRSchedulerCallable``; None: a constant rate); a
            scheduler with ``steps_per_batch`` (``bevlab.optim.CosineAnnealing``) is planned over the run's
            optimizer steps and stepped after each.
        monitor: the logged metric a scheduler such as ReduceLROnPlateau follows.
        val_images: deprecated and ignored (kept so that older configs and checkpoints load): validation
            pictures are the ``bevlab.callbacks.ValidationPictures`` callback's (its ``count``).
    """

    def __init__(
        self,
        backbone: Backbone | None = None,
        image_branch: Callable[[int, int, int, int], ImageBranch] | None = StaticObjectImageBranch,
        aggregator: Callable[[int], TemporalAggregator] = MaskedMax,
        bev_decoder: Callable[[int, int, int, BEVGrid, BEVGrid], BEVDecoder] | None = ResidualBEVDecoder,
        post_mean: bool = False,
        class_names: Sequence[str] = (),
        static_classes: Sequence[str] = (),
        object_classes: Sequence[str] = (),
        grid: BEVGrid | None = None,
        margins: tuple[float, float, float] = (12.0, 12.0, 12.0),
        class_frequencies: Mapping[str, float] | None = None,
        class_weighting: ClassWeighting = "frequency",
        class_weight_power: float | None = None,
        max_class_weight: float = 40.0,
        supervise_warped_image: bool = False,
        focal_gamma: float = 2.0,
        occluded_weight: float = 0.1,
        loss_weights: LossWeights = DEFAULT_LOSS_WEIGHTS,
        thresholds: float | Sequence[float] | Mapping[str, float] = 0.5,
        eval_pose_noise_std: float = 0.0,
        optimizer: OptimizerCallable = torch.optim.Adam,
        lr_scheduler: LRSchedulerCallable | None = None,
        monitor: str = "val/iou_mean",
        val_images: int | None = None,
    ) -> None:
        """Check the class layout and the options, and build the network, the loss and the metrics.

        Raises:
            ValueError: ``class_names`` is not ``static_classes`` + ``object_classes`` (+ occlusion), or a
                network or loss option is out of its range.
            ConfigError: bad margins, thresholds or class weighting, or ``supervise_warped_image`` with a BEV
                decoder; the error names the option.
            ComponentError: a component does not fit its extension point.
            TypeError: ``grid`` is neither a :class:`~bevlab.geometry.BEVGrid` nor a mapping of its fields.
        """
        super().__init__()
        with warnings.catch_warnings():
            # Lightning suggests ignore=['backbone']; that would break load_from_checkpoint under
            # LightningCLI, where the hyperparameters hold the backbone's class_path config
            warnings.filterwarnings("ignore", message=r"Attribute '\w+' is an instance of `nn.Module`")
            self.save_hyperparameters()
        self.class_names, self.static_classes, self.object_classes = _check_layout(
            class_names, static_classes, object_classes
        )
        self.predict_occlusion = OCCLUSION in self.class_names
        self.grid = _as_grid(grid)
        try:
            self.grid.extended(*margins)
        except (TypeError, ValueError) as err:
            raise ConfigError(
                f"{err} (the extended grid is the target grid {self.grid.to_dict()} plus these margins, "
                f"in whole cells)",
                field="margins",
            ) from err
        self.net = BEVNet(
            backbone if backbone is not None else ResNetBackbone(),
            self.grid,
            num_static=len(self.static_classes),
            num_objects=len(self.object_classes),
            predict_occlusion=self.predict_occlusion,
            image_branch=image_branch,
            aggregator=aggregator,
            bev_decoder=bev_decoder,
            margins=tuple(margins),
            post_mean=post_mean,
            pose_noise_std=eval_pose_noise_std,
        )
        if supervise_warped_image and bev_decoder is not None:
            raise ConfigError(
                "applies to networks without a BEV decoder (the warped image-level logits are their BEV "
                "prediction); set bev_decoder: null or leave it false",
                field="supervise_warped_image",
            )
        self.loss = BEVSegmentationLoss(
            len(self.static_classes),
            len(self.object_classes),
            self.predict_occlusion,
            _class_weights(
                class_weighting, self.class_names, class_frequencies, class_weight_power, max_class_weight
            ),
            focal_gamma,
            occluded_weight,
            loss_weights,
            supervise_bev=bev_decoder is not None or supervise_warped_image,
        )
        self.thresholds = class_thresholds(self.class_names, thresholds)
        self.metrics = torch.nn.ModuleDict(
            {
                f"{stage}_{setting}": BEVIoU(self.class_names, setting, thresholds)
                for stage in ("val", "test")
                for setting in ("visible", "fov")
            }
        )
        self.optimizer_factory = optimizer
        self.lr_scheduler_factory = lr_scheduler
        self.monitor = monitor
        if val_images is not None:
            log.warning(
                "model.init_args.val_images is ignored: validation pictures are drawn by the "
                "bevlab.callbacks.ValidationPictures callback (set its count under trainer.callbacks)"
            )
        self.evaluation_results: dict[str, dict] = {}
        """The last computed IoU results per stage (``val``/``test``), in the layout of
        :func:`bevlab.metrics.iou_results` (``bevlab validate/test --results FILE`` writes them)."""

    # ------------------------------------------------------------------------------------------------ steps
    def forward(self, batch: Mapping[str, torch.Tensor]) -> BEVNetOutput:
        """The network's output for a clip batch (:meth:`bevlab.models.BEVNet.forward`)."""
        return self.net(batch)

    def training_step(self, batch: Mapping[str, torch.Tensor], batch_idx: int) -> torch.Tensor:
        """Log the loss terms and return the total; a non-finite loss raises :class:`NonFiniteLossError`."""
        out = self.net(batch)
        terms = self.loss(out, batch)
        bs = batch["images"].shape[0]
        if not torch.isfinite(terms["loss"]):
            self._stop_on_nonfinite_loss(terms, batch)
        self.log_dict(
            {f"train/loss_{k}" if k != "loss" else "train/loss": v for k, v in terms.items()},
            batch_size=bs,
            prog_bar=False,
        )
        self.log("loss", terms["loss"], batch_size=bs, prog_bar=True, logger=False)
        return terms["loss"]

    def _stop_on_nonfinite_loss(self, terms: Mapping[str, torch.Tensor], batch: Mapping) -> None:
        """Raise :class:`NonFiniteLossError` before the bad loss reaches backward and the optimiser.

        The weights and every checkpoint written so far stay as they were (Lightning saves nothing on an
        exception).
        """
        values = ", ".join(f"{k}={float(v):.4g}" for k, v in terms.items())
        where = f"scenes {sorted(set(batch['scene']))}" if "scene" in batch else "this batch"
        raise NonFiniteLossError(
            f"the training loss is not finite at step {self.global_step} (epoch {self.current_epoch}; "
            f"{values}; {where}); the run stopped before this step changed the weights",
            field="train/loss",
            hint="the checkpoints written before (e.g. checkpoints/last.ckpt) hold the last good state: "
            "lower the learning rate or check those samples, then resume with --ckpt_path",
        )

    def _eval_step(self, stage: str, batch: Mapping[str, torch.Tensor], batch_idx: int) -> dict:
        out = self.net(batch)
        terms = self.loss(out, batch)
        self.log(f"{stage}/loss", terms["loss"], batch_size=batch["images"].shape[0], sync_dist=True)
        for setting in ("visible", "fov"):
            self.metrics[f"{stage}_{setting}"].update(
                out.bev, batch["labels"], batch["fov"], batch["visible"], batch["valid"]
            )
        return {"logits": out.bev}

    def validation_step(self, batch: Mapping[str, torch.Tensor], batch_idx: int) -> dict:
        """Update the val IoU metrics; ``{"logits": b K gh gw}`` for callbacks (``ValidationPictures``)."""
        return self._eval_step("val", batch, batch_idx)

    def test_step(self, batch: Mapping[str, torch.Tensor], batch_idx: int) -> dict:
        """Update the test IoU metrics; ``{"logits": b K gh gw}`` for callbacks."""
        return self._eval_step("test", batch, batch_idx)

    def predict_step(self, batch: Mapping[str, torch.Tensor], batch_idx: int) -> dict:
        """``{"token", "scene", "logits", "class_names"}`` of a batch, for the prediction writer.

        ``logits`` are ``b K gh gw`` (probabilities: ``logits.sigmoid()``);
        :class:`~bevlab.tasks.BEVPredictionWriter` writes them as files.
        """
        out = self.net(batch)
        return {
            "token": batch.get("token"),
            "scene": batch.get("scene"),
            "logits": out.bev,
            "class_names": self.class_names,
        }

    # ------------------------------------------------------------------------------------------------ epochs
    def on_validation_epoch_end(self) -> None:
        """Log the val IoU values, keep them in ``evaluation_results``, reset the metrics."""
        self._end_epoch("val")

    def on_test_epoch_end(self) -> None:
        """Log the test IoU values, keep them in ``evaluation_results``, reset the metrics."""
        self._end_epoch("test")

    def _end_epoch(self, stage: str) -> None:
        """Log the epoch's IoU values, keep them in ``evaluation_results[stage]``, reset the metrics."""
        metrics = [self.metrics[f"{stage}_visible"], self.metrics[f"{stage}_fov"]]
        if not metrics[0].update_called:  # e.g. limit_val_batches=0
            return
        values = {}
        for m in metrics:
            # val/iou/car, val/iou_fov/car, val/iou_mean, val/iou_fov_mean, val/4-Mean, val/4-Mean_fov
            s = "" if m.setting == "visible" else "_fov"
            for key, value in m.compute().items():
                if key == "mean":
                    name = f"{stage}/iou{s}_mean"
                elif key.startswith("iou/"):
                    name = f"{stage}/iou{s}/{key[4:]}"
                else:
                    name = f"{stage}/{key}{s}"
                values[name] = value.float()
        self.log_dict(values, sync_dist=True)  # the same synced values on every process: no warning
        self.evaluation_results[stage] = iou_results(metrics, stage, self._split_name(stage))
        for m in metrics:
            m.reset()

    def _split_name(self, stage: str) -> str:
        """What the data module says the stage's data is (``BEVDataModule.split_description``)."""
        from bevlab.data.base import BEVDataModule

        dm = getattr(self._trainer, "datamodule", None) if self._trainer is not None else None
        if isinstance(dm, BEVDataModule):
            return dm.split_description(stage)
        return stage if dm is None else f"{stage} ({type(dm).__name__})"

    # ------------------------------------------------------------------------------------------------ optim
    def configure_optimizers(self):
        """The optimizer of the trainable parameters and its scheduler, if any.

        A scheduler with ``steps_per_batch`` is planned over the run and stepped after every optimizer step;
        another one follows ``monitor``.
        """
        params = [p for p in self.parameters() if p.requires_grad]
        optimizer = self.optimizer_factory(params)
        if self.lr_scheduler_factory is None:
            return optimizer
        scheduler = self.lr_scheduler_factory(optimizer)
        if getattr(scheduler, "steps_per_batch", False):  # e.g. bevlab.optim.CosineAnnealing
            scheduler.plan(self.trainer.estimated_stepping_batches)
            return {"optimizer": optimizer, "lr_scheduler": {"scheduler": scheduler, "interval": "step"}}
        return {"optimizer": optimizer, "lr_scheduler": {"scheduler": scheduler, "monitor": self.monitor}}


def _class_weights(
    scheme: str,
    class_names: Sequence[str],
    frequencies: Mapping[str, float] | None,
    power: float | None,
    max_weight: float,
):
    """The loss's class weights; option errors name the task's option."""
    if scheme == "none":
        return None
    if frequencies is None:
        log.warning(
            "no class_frequencies (the data module has none): class_weighting=%s has nothing to weigh by, "
            "every class weighs the same",
            scheme,
        )
        return None
    try:
        return class_weights_from_frequencies(
            scheme, class_names, frequencies, power=power, max_weight=max_weight
        )
    except ValueError as err:
        raise ConfigError(str(err), field="class_weighting") from err


def _as_grid(grid: BEVGrid | Mapping | None) -> BEVGrid:
    if grid is None:
        return BEVGrid()
    if isinstance(grid, BEVGrid):
        return grid
    if isinstance(grid, Mapping):
        return BEVGrid(**{k: float(v) for k, v in grid.items()})
    raise TypeError(f"grid: expected a BEVGrid or its fields, got {type(grid).__name__}")


def _check_layout(
    class_names: Sequence[str], static_classes: Sequence[str], object_classes: Sequence[str]
) -> tuple[tuple[str, ...], tuple[str, ...], tuple[str, ...]]:
    names, static, objects = tuple(class_names), tuple(static_classes), tuple(object_classes)
    if not names:
        raise ValueError(
            "BEVSegmentationTask: class_names is empty; the CLI links it from the data module "
            "(data.class_names), in Python pass class_names, static_classes and object_classes"
        )
    expected = (*static, *objects)
    if names not in (expected, (*expected, OCCLUSION)):
        raise ValueError(
            f"BEVSegmentationTask: class_names {list(names)} must be static_classes {list(static)} "
            f"+ object_classes {list(objects)} (+ '{OCCLUSION}' last)"
        )
    return names, static, objects

"""Learning-rate schedules planned over a run's optimizer steps.

A schedule that anneals over "the planned steps" must know how many there are. :class:`CosineAnnealing`
gets them from the trainer (``trainer.estimated_stepping_batches``: ``max_epochs`` x batches per epoch, or
``max_steps``) when :class:`~bevlab.tasks.BEVSegmentationTask` configures its optimizers, and is stepped after
every optimizer step, so that the last model of a run is the one trained at the lowest rate, whatever the
batch size or dataset size. In a config::

    model:
      init_args:
        optimizer: {class_path: torch.optim.Adam, init_args: {lr: 1.0e-3}}
        lr_scheduler: {class_path: bevlab.optim.CosineAnnealing, init_args: {warmup_fraction: 0.0}}
"""

from __future__ import annotations

import math

import torch
from torch.optim.lr_scheduler import LRScheduler

from bevlab.errors import ConfigError


class CosineAnnealing(LRScheduler):
    """Linear warm-up, then a cosine down to ``final_fraction`` of the peak at the last planned step.

    The warm-up takes ``warmup_fraction`` of the steps; the peak is the optimizer's learning rate.

    Args:
        optimizer: the optimizer (its ``lr`` is the peak).
        total_steps: optimizer steps of the run; None: planned by the task from the trainer (:meth:`plan`).
        warmup_fraction: share of the steps with a linear warm-up from 0 (0 = start at the peak).
        final_fraction: the learning rate at the end, as a fraction of the peak.
        last_epoch: the index of the last step taken, as for torch's schedulers (-1: a new schedule).
    """

    steps_per_batch = True
    """Stepped after every optimizer step (Lightning's ``interval: step``), not every epoch."""

    def __init__(
        self,
        optimizer: torch.optim.Optimizer,
        total_steps: int | None = None,
        warmup_fraction: float = 0.0,
        final_fraction: float = 0.0,
        last_epoch: int = -1,
    ) -> None:
        """Check the arguments and set the optimizer's learning rates to the first step's.

        Raises:
            ConfigError: ``total_steps`` < 1, or a fraction out of its range.
        """
        if total_steps is not None and total_steps < 1:
            raise ConfigError(f"CosineAnnealing: total_steps must be >= 1, got {total_steps}")
        if not 0.0 <= warmup_fraction < 1.0:
            raise ConfigError(f"CosineAnnealing: warmup_fraction must be in [0, 1), got {warmup_fraction}")
        if not 0.0 <= final_fraction <= 1.0:
            raise ConfigError(f"CosineAnnealing: final_fraction must be in [0, 1], got {final_fraction}")
        self.total_steps = total_steps
        self.warmup_fraction = float(warmup_fraction)
        self.final_fraction = float(final_fraction)
        super().__init__(optimizer, last_epoch)

    def plan(self, total_steps: float) -> None:
        """Set the run's length in optimizer steps unless ``total_steps`` was given.

        Raises:
            ConfigError: the run has no finite planned length (and ``total_steps`` was not given).
        """
        if self.total_steps is not None:
            return
        if not math.isfinite(total_steps) or total_steps < 1:
            raise ConfigError(
                "CosineAnnealing: the run has no planned length (trainer.max_epochs and max_steps are "
                "unlimited); set one of them, or total_steps"
            )
        self.total_steps = int(total_steps)

    def factor(self, step: int) -> float:
        """The learning rate after ``step`` optimizer steps, as a fraction of the peak."""
        total = self.total_steps or 1
        warmup = int(round(self.warmup_fraction * total))
        if step < warmup:
            return (step + 1) / warmup
        progress = min(1.0, (step - warmup) / max(1, total - 1 - warmup))
        return self.final_fraction + (1.0 - self.final_fraction) * 0.5 * (1.0 + math.cos(math.pi * progress))

    def get_lr(self) -> list[float]:
        """The learning rate of every parameter group at the current step."""
        return [base * self.factor(self.last_epoch) for base in self.base_lrs]


__all__ = ["CosineAnnealing"]

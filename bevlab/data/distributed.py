"""Which clips each process loads when a Trainer runs several (DDP on N devices or nodes).

- **Evaluation** (val, test, predict): every clip exactly once over all processes, none repeated
  (:func:`eval_sampler`, Lightning's unpadded sampler: process ``r`` of ``N`` gets clips ``r, r + N,
  ...``), so the summed IoU counts equal those of one process. Lightning's default for evaluation pads the
  last batches with repeated clips, which makes the scored set depend on ``N``.
- **Training**: the data module's :class:`~bevlab.data.clip_dataset.EpochShuffle` order, of which Lightning
  gives each process every ``N``-th item (padded to equal lengths, as DDP needs); the order's seed is rank 0's
  (:func:`shared_seed`), so the processes' shares never overlap, and each clip's gaps and jitter depend on
  (seed, epoch, index) only, whatever ``N``.
"""

from __future__ import annotations

from collections.abc import Sized
from typing import Any

from torch.utils.data import Sampler

from bevlab.errors import ConfigError


def process_share(trainer: Any) -> tuple[int, int] | None:
    """``(rank, number of processes)`` of a trainer that runs several processes, else None."""
    kwargs = getattr(trainer, "distributed_sampler_kwargs", None) if trainer is not None else None
    if not kwargs or int(kwargs.get("num_replicas", 1)) <= 1:
        return None
    return int(kwargs["rank"]), int(kwargs["num_replicas"])


def eval_sampler(trainer: Any, dataset: Sized, stage: str) -> Sampler | None:
    """An unpadded distributed sampler over ``dataset`` for a trainer with several processes.

    Returns:
        None with one process (the DataLoader's sequential order).

    Raises:
        ConfigError: the stage has fewer clips than processes (a process without a batch would hang DDP).
    """
    share = process_share(trainer)
    if share is None:
        return None
    rank, world = share
    if len(dataset) < world:
        raise ConfigError(
            f"the {stage} stage has {len(dataset)} clip(s), fewer than the {world} processes: evaluate it on "
            f"at most {len(dataset)} devices",
            field="trainer.devices",
        )
    from lightning.pytorch.overrides.distributed import UnrepeatedDistributedSampler

    return UnrepeatedDistributedSampler(dataset, num_replicas=world, rank=rank, shuffle=False)


def shared_seed(trainer: Any, seed: int) -> int:
    """Rank 0's ``seed`` on every process (a collective call with several processes; ``seed`` with one)."""
    if process_share(trainer) is None:
        return int(seed)
    return int(trainer.strategy.broadcast(int(seed), src=0))


__all__ = ["eval_sampler", "process_share", "shared_seed"]

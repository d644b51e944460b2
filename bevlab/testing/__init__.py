"""Test helpers for bevlab and for plugin authors.

- Contract checkers (:mod:`bevlab.testing.contracts`, :mod:`bevlab.testing.data_contracts`):
  :func:`check_aggregator`, :func:`check_backbone`, :func:`check_image_branch`, :func:`check_bev_decoder`,
  :func:`check_datamodule` and :func:`check_batch` test a component against its extension point, exactly as
  bevlab tests its own components.
- :func:`fit_steps` (:mod:`bevlab.testing.cli`): ``bevlab fit`` in process for a few steps on a tiny warped
  world, to check that configs (and the plugin classes they name) train.
- Test data (:mod:`bevlab.testing.data`): :func:`random_clip`, a batch that follows :mod:`bevlab.data.batch`
  exactly, and :class:`WarpedWorldDataModule`, a tiny learnable data module of random flat worlds.
"""

from bevlab.testing.cli import TINY_WORLD, fit_steps
from bevlab.testing.contracts import check_aggregator, check_backbone, check_bev_decoder, check_image_branch
from bevlab.testing.data import (
    WarpedWorldDataModule,
    WarpedWorldDataset,
    forward_camera,
    front_intrinsics,
    label_hw,
    random_clip,
    warped_world_clip,
)
from bevlab.testing.data_contracts import check_batch, check_datamodule

__all__ = [
    "TINY_WORLD",
    "WarpedWorldDataModule",
    "WarpedWorldDataset",
    "check_aggregator",
    "check_backbone",
    "check_batch",
    "check_bev_decoder",
    "check_datamodule",
    "check_image_branch",
    "fit_steps",
    "forward_camera",
    "front_intrinsics",
    "label_hw",
    "random_clip",
    "warped_world_clip",
]

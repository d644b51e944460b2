"""Datasets, label protocol and data modules."""

from bevlab.data.base import BEVDataModule
from bevlab.data.nuscenes import NuScenesDataModule

__all__ = ["BEVDataModule", "NuScenesDataModule"]

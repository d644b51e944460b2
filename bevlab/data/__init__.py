"""Datasets, label protocol and data modules."""

from bevlab.data.base import BEVDataModule

__all__ = ["BEVDataModule"]

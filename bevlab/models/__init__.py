"""Plain ``nn.Module`` components (no Lightning) and the networks that compose them."""

from bevlab.models.base import (
    Backbone,
    BackboneOutput,
    BEVDecoder,
    ImageBranch,
    ImageBranchOutput,
    TemporalAggregator,
)

__all__ = ["Backbone", "BackboneOutput", "BEVDecoder", "ImageBranch", "ImageBranchOutput", "TemporalAggregator"]

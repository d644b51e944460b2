"""Temporal aggregators (:class:`~bevlab.models.TemporalAggregator`): symmetric in the frames of a clip."""

from bevlab.models.aggregators.masked import MaskedMax, MaskedMean, ReferenceOnly

__all__ = ["MaskedMax", "MaskedMean", "ReferenceOnly"]

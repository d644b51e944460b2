"""Evaluation without training: oracle predictions and the ceilings they reach.

The ``bevlab ceiling`` command; docs/ceiling.md.
"""

from bevlab.evaluation.ceiling import (
    CEILING_FORMAT,
    CeilingMetrics,
    ceiling_csv,
    ceiling_markdown,
    ceiling_tables,
    compute_ceilings,
    write_ceiling_results,
)
from bevlab.evaluation.oracle import ORACLES, OracleNet
from bevlab.evaluation.task import OracleTask

__all__ = [
    "CEILING_FORMAT",
    "CeilingMetrics",
    "ORACLES",
    "OracleNet",
    "OracleTask",
    "ceiling_csv",
    "ceiling_markdown",
    "ceiling_tables",
    "compute_ceilings",
    "write_ceiling_results",
]

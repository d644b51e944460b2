"""The attention aggregator as one more row of a `bevlab ablate` grid, next to the paper's full method."""

from __future__ import annotations

import subprocess
import sys

import pytest
import yaml

pytest.importorskip(
    "bevlab_attention_aggregator", reason="not installed: pip install -e plugins/bevlab-attention-aggregator"
)

from bevlab.ablation import components, load_grid, plan_runs  # noqa: E402
from bevlab.config_files import find_config  # noqa: E402


def test_the_shipped_grid_puts_the_aggregator_next_to_the_masked_max(tmp_path):
    """The package's grid (bevlab_attention_aggregator:ablation) names bevlab's quickstart and this package's
    overlay by name; its attention row resolves as `bevlab fit` runs it; the table shows the aggregator.
    """
    grid = load_grid(find_config("bevlab_attention_aggregator:ablation"))
    assert "Aggregator" in grid.columns and grid.column_options["Hidden"] == "model.aggregator.hidden"
    runs = plan_runs(grid, tmp_path / "out", seeds=[0])
    assert [r.row.name for r in runs] == ["MaskedMax", "Attention"]
    for run in runs[1:]:  # the plugin's row: its configs resolve as `bevlab fit` would run them
        configs = [str(p) for p in run.configs if p not in run.inline]  # run.yaml is the runner's own
        cmd = [sys.executable, "-m", "bevlab", "fit"]
        for path in configs:
            cmd += ["--config", path]
        printed = subprocess.run(
            [*cmd, "--print_config"], capture_output=True, text=True, timeout=300, cwd=tmp_path
        )
        assert printed.returncode == 0, printed.stderr[-2000:]
        resolved = components(yaml.safe_load(printed.stdout))  # as the results table reads a saved config
        assert resolved["Temp"] and resolved["Image"] and resolved["BEV"], (run.row.name, resolved)
        assert resolved["aggregator"] == "AttentionAggregator"
        assert "bevlab_attention_aggregator" in printed.stdout  # the full class path is what gets saved

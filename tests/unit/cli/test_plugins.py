"""Plugin discovery through a fake installed distribution (a dist-info folder on sys.path, no pip)."""

from __future__ import annotations

import logging
import sys
import textwrap

import pytest
from jsonargparse import ArgumentParser

from bevlab import plugins
from bevlab.models.base import TemporalAggregator


@pytest.fixture()
def fake_dist(tmp_path, monkeypatch):
    dist = tmp_path / "bevlab_fake_plugin-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: bevlab-fake-plugin\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text(
        "[bevlab.plugins]\n"
        "good = fake_good_aggregators\n"
        "twin = fake_twin_aggregators\n"
        "broken = fake_broken_plugin\n"
    )
    agg = """
        import torch
        from bevlab.models.base import TemporalAggregator

        class {name}(TemporalAggregator):
            def __init__(self, channels: int = 0, scale: float = 1.0):
                super().__init__()
                self.scale = scale

            def forward(self, x, mask):
                return (x * mask).sum(1) * self.scale
    """
    (tmp_path / "fake_good_aggregators.py").write_text(
        textwrap.dedent(agg.format(name="FakeUniqueAggregator"))
        + textwrap.dedent(agg.format(name="FakeTwinAggregator"))
    )
    (tmp_path / "fake_twin_aggregators.py").write_text(textwrap.dedent(agg.format(name="FakeTwinAggregator")))
    (tmp_path / "fake_broken_plugin.py").write_text(
        "raise RuntimeError('boom: missing optional dependency')\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delenv(plugins.DISABLE_ENV, raising=False)
    yield tmp_path
    for mod in ("fake_good_aggregators", "fake_twin_aggregators", "fake_broken_plugin"):
        sys.modules.pop(mod, None)
    plugins._loaded = None


def test_plugins_load_and_a_broken_one_fails_soft(fake_dist, caplog):
    with caplog.at_level(logging.WARNING, logger="bevlab.plugins"):
        loaded = plugins.load_plugins(reload=True)
    assert loaded["good"].error is None and loaded["good"].distribution == "bevlab-fake-plugin"
    assert loaded["broken"].error == "RuntimeError: boom: missing optional dependency"
    warnings = [r.getMessage() for r in caplog.records]
    assert len(warnings) == 1 and "\n" not in warnings[0]
    assert "'broken'" in warnings[0] and "bevlab-fake-plugin" in warnings[0] and "boom" in warnings[0]


def test_disable_env_loads_nothing(fake_dist, monkeypatch):
    monkeypatch.setenv(plugins.DISABLE_ENV, "1")
    assert plugins.load_plugins(reload=True) == {}
    assert "fake_good_aggregators" not in sys.modules


def test_listing_shows_origin_and_flags_twins(fake_dist):
    plugins.load_plugins(reload=True)
    aggs = {i.class_path: i for i in plugins.resolvable_classes()["aggregators"]}
    unique = aggs["fake_good_aggregators.FakeUniqueAggregator"]
    assert unique.origin == "bevlab-fake-plugin" and not unique.ambiguous
    assert aggs["fake_good_aggregators.FakeTwinAggregator"].ambiguous
    assert aggs["fake_twin_aggregators.FakeTwinAggregator"].ambiguous


def test_short_names_resolve_in_configs(fake_dist):
    plugins.load_plugins(reload=True)
    parser = ArgumentParser(exit_on_error=False)
    parser.add_argument("--aggregator", type=TemporalAggregator)
    cfg = parser.parse_args(
        ['--aggregator={"class_path": "FakeUniqueAggregator", "init_args": {"scale": 2.0}}']
    )
    agg = parser.instantiate(cfg).aggregator
    assert type(agg).__module__ == "fake_good_aggregators" and agg.scale == 2.0
    with pytest.raises(Exception, match="Multiple subclasses with name FakeTwinAggregator"):
        parser.parse_args(['--aggregator={"class_path": "FakeTwinAggregator"}'])
